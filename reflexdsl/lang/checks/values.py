"""Rules on numbers (the second stage): `$constants`, bounds, std, delays, the output range and the scales.
One function per diagnostic code; the walks below visit the values in file order."""

from __future__ import annotations

from collections.abc import Iterator

from reflexdsl.lang.checks.common import constants, label, number, report
from reflexdsl.lang.diagnostics import Diagnostic, did_you_mean
from reflexdsl.lang.model.topology import Param, Pathway, Topology, Value


def _pathway_literals(p: Pathway) -> Iterator[tuple[Param, str]]:
    """(literal, how messages name it) for each literal of a pathway that is written."""
    name = label(p)
    candidates: list[tuple[Param | None, str]] = []
    for term in p.senses:
        candidates += [(term.gain, f"the {term.sense} gain of `{name}`"),
                       (term.rest, f"the {term.sense} rest value of `{name}`")]
    if p.pd is not None:
        candidates += [(getattr(p.pd, key), f"`{key}` of `{name}`") for key in ("kp", "kd", "ref")]
    candidates.append((p.const, f"the constant of `{name}`"))
    if p.window is not None:
        candidates += [(p.window.pos_min, f"the window min of `{name}`"),
                       (p.window.pos_max, f"the window max of `{name}`")]
    for lit, what in candidates:
        if lit is not None:
            yield lit, what


def _gait_literals(topo: Topology) -> Iterator[tuple[Param, str]]:
    for g in topo.gait:
        yield g.value, f"`{g.name}`"


def _literals(topo: Topology) -> Iterator[tuple[Param, str]]:
    yield from _gait_literals(topo)
    for _block, p in topo.pathways():
        yield from _pathway_literals(p)


def _numbers(topo: Topology) -> Iterator[tuple[Value, str, bool]]:
    """(value, what it is, whether it is a duration) for every number that may be a `$constant`."""
    def of(lit: Param, what: str):
        for v in (lit.value, lit.std, lit.lower, lit.upper):
            if v is not None:
                yield v, what, False

    for lit, what in _gait_literals(topo):
        yield from of(lit, what)
    for _block, p in topo.pathways():
        for lit, what in _pathway_literals(p):
            yield from of(lit, what)
        if p.delay is not None:
            yield p.delay.value, "a delay", True
    if topo.output is not None:
        for v in topo.output:
            yield v, "an output bound", False
    for v, what in ((topo.std_factor, "the std factor"), (topo.std_floor, "the std floor")):
        if v is not None:
            yield v, what, False
    if topo.residual is not None and topo.residual.scale is not None:
        yield topo.residual.scale, "the residual scale", False


def undefined_constant(topo: Topology) -> Iterator[Diagnostic]:
    """E303: a `$name` is defined by `let`."""
    table = constants(topo)
    for v, _what, _duration in _numbers(topo):
        if v.const is not None and v.const not in table:
            yield report(topo, "E303", v.span, f"`{v.const}` is not defined",
                         did_you_mean(v.const, table) or f"define it first: `let {v.const} = ...`")


def constant_of_wrong_kind(topo: Topology) -> Iterator[Diagnostic]:
    """E306: a `$name` defined with a unit stands only where a duration does."""
    table = constants(topo)
    for v, what, duration in _numbers(topo):
        c = table.get(v.const) if v.const is not None else None
        if c is not None and c.unit is not None and not duration:
            yield report(topo, "E306", v.span,
                         f"`{v.const}` is a duration ({c.value:g} {c.unit}) but {what} is a number",
                         f"use a plain number here, or define `let {v.const} = {c.value:g}` without a unit")


def std_without_bounds(topo: Topology) -> Iterator[Diagnostic]:
    """E404: `~ std` belongs to a tunable literal, one with bounds."""
    for p, what in _literals(topo):
        if p.std is not None and p.lower is None:
            yield report(topo, "E404", p.std.span, f"{what} has a std but no bounds",
                         "a tunable value needs bounds: write `value ~ std in [lo, hi]`, or drop `~ std` to fix it")


def std_not_positive(topo: Topology) -> Iterator[Diagnostic]:
    """E403: a written std is positive."""
    for p, what in _literals(topo):
        std = number(topo, p.std)
        if std is not None and std <= 0:
            yield report(topo, "E403", p.std.span, f"the std of {what} must be positive, not {std:g}",
                         "drop `~ std` for the default, or fix the value by removing the bounds")


def _bounds_in_order(topo: Topology, p: Param, what: str) -> Iterator[Diagnostic]:
    lo, hi = number(topo, p.lower), number(topo, p.upper)
    if lo is not None and hi is not None and lo >= hi:
        yield report(topo, "E401", p.lower.span,
                     f"the bounds of {what} are [{lo:g}, {hi:g}]: lower must be below upper",
                     f"write `in [{min(lo, hi):g}, {max(lo, hi):g}]`" if lo != hi else
                     "to fix the value, write the number alone without bounds")


def bounds_in_wrong_order(topo: Topology) -> Iterator[Diagnostic]:
    """E401: a literal's bounds, and a window's min and max, are in increasing order."""
    for p, what in _gait_literals(topo):
        yield from _bounds_in_order(topo, p, what)
    for _block, pathway in topo.pathways():
        for p, what in _pathway_literals(pathway):
            yield from _bounds_in_order(topo, p, what)
        w = pathway.window
        if w is not None:
            lo = number(topo, w.pos_min.value) if w.pos_min else None
            hi = number(topo, w.pos_max.value) if w.pos_max else None
            if lo is not None and hi is not None and lo >= hi:
                yield report(topo, "E401", w.span, f"the window of `{label(pathway)}` is [{lo:g}, {hi:g}]",
                             "min must be below max")


def value_outside_bounds(topo: Topology) -> Iterator[Diagnostic]:
    """E402: a tunable literal's nominal value lies within its bounds."""
    for p, what in _literals(topo):
        value, lo, hi = number(topo, p.value), number(topo, p.lower), number(topo, p.upper)
        if lo is not None and hi is not None and lo < hi and value is not None and not lo <= value <= hi:
            yield report(topo, "E402", p.value.span, f"{what} = {value:g} lies outside its bounds [{lo:g}, {hi:g}]",
                         "move the value inside the bounds or widen them")


def _delays(topo: Topology) -> Iterator[tuple]:
    """(pathway, delay value, its `$constant` or None, unit or None) of each pathway with a delay; a
    `$constant` may carry the unit."""
    table = constants(topo)
    for _block, p in topo.pathways():
        if p.delay is None:
            continue
        v = p.delay.value
        c = table.get(v.const) if v.const else None
        yield p, v, c, p.delay.unit or (c.unit if c else None)


def delay_without_unit(topo: Topology) -> Iterator[Diagnostic]:
    """E311: a delay says ms or s (a `$constant` may carry the unit)."""
    for p, v, c, unit in _delays(topo):
        seconds = number(topo, v)
        if unit is None and (v.const is None or c is not None):
            yield report(topo, "E311", p.delay.span, f"the delay of `{label(p)}` has no unit",
                         f"write `delay {seconds:g} ms` or `delay {seconds:g} s`" if seconds is not None
                         else "write e.g. `delay 20 ms`")


def negative_delay(topo: Topology) -> Iterator[Diagnostic]:
    """E405: delays are ≥ 0."""
    for _block, p in topo.pathways():
        if p.delay is None:
            continue
        seconds = number(topo, p.delay.value)
        if seconds is not None and seconds < 0:
            yield report(topo, "E405", p.delay.span, f"the delay of `{label(p)}` is negative", "delays are ≥ 0")


MAX_DELAY_S = 1.0  # a longer delay is E409 (nerve delays are tens of ms); with dt ≥ 0.1 ms ≤ 10 001 history rows


def delay_too_long(topo: Topology) -> Iterator[Diagnostic]:
    """E409: a delay is at most MAX_DELAY_S (the kernel keeps that much sensor history in memory)."""
    for p, v, _c, unit in _delays(topo):
        raw = number(topo, v)
        if raw is None or unit is None:
            continue
        seconds = raw * (1e-3 if unit == "ms" else 1.0)
        if seconds > MAX_DELAY_S:
            yield report(topo, "E409", p.delay.span, f"the delay of `{label(p)}` is {seconds:g} s, over the "
                         f"maximum of {MAX_DELAY_S:g} s", "nerve delays are tens of milliseconds, e.g. `delay 35 ms`")


def pathway_without_delay(topo: Topology) -> Iterator[Diagnostic]:
    """W602: a sensory pathway without `delay` reads the current sensors, which no nerve does."""
    for _block, p in topo.pathways():
        if p.delay is None and (p.senses or p.pd is not None):
            yield report(topo, "W602", p.target_span,
                         f"pathway `{label(p)}` has no delay; it reads the current sensors",
                         "add e.g. `delay 20 ms` (write `delay 0 ms` to silence this)")


def empty_output_range(topo: Topology) -> Iterator[Diagnostic]:
    """E406: `output in [lo, hi]` has lo < hi."""
    if topo.output is None:
        return
    lo, hi = (number(topo, v) for v in topo.output)
    if lo is not None and hi is not None and lo >= hi:
        yield report(topo, "E406", topo.decl_spans.get("output"), f"the output range [{lo:g}, {hi:g}] is empty",
                     "write `output in [0.01, 1]`")


def std_default_not_positive(topo: Topology) -> Iterator[Diagnostic]:
    """E408: `std factor F floor G` are positive."""
    for v, what in ((topo.std_factor, "the std factor"), (topo.std_floor, "the std floor")):
        x = number(topo, v)
        if x is not None and x <= 0:
            yield report(topo, "E408", v.span, f"{what} must be positive, not {x:g}",
                         "SCONE's default is `std factor 0.1 floor 0.01`")


def residual_scale_not_positive(topo: Topology) -> Iterator[Diagnostic]:
    """E407: the residual scale λ is positive."""
    if topo.residual is None or topo.residual.scale is None:
        return
    x = number(topo, topo.residual.scale)
    if x is not None and x <= 0:
        yield report(topo, "E407", topo.residual.scale.span, f"the residual scale must be positive, not {x:g}",
                     "the paper uses `residual scale 0.5`")
