"""Passes `Topology -> Topology` that run after the checks, in the order of `PASSES`.

- resolve_constants: `$name` references get their values (the reference stays recorded for `fmt`).
- fill_defaults: phases, dofs, clipping, output range, rest values, std of tunable literals.
- expand_sides: every pathway is written once per leg; `leg` is set on each copy.
- bind_slots: residual slots get the canonical name of the parameter they modulate.

`resolve(topo)` runs them all; `reflexdsl compile --dump-after PASS` prints the model after one.
"""

from __future__ import annotations

from collections.abc import Callable

from reflexdsl.lang.model import (
    DEFAULT_REST,
    GAIT_PHASES,
    PAPER_CLIP,
    Declared,
    Param,
    Topology,
    Value,
)
from reflexdsl.lang.models import DEFAULT_DOFS, MODELS

DEFAULT_STD_FACTOR = 0.1  # SCONE's auto_std_factor default
DEFAULT_STD_FLOOR = 0.01
DEFAULT_OUTPUT = (0.01, 1.0)
DEFAULT_RESIDUAL_SCALE = 0.5


def _values(topo: Topology):
    """Every `Value` in the model (to resolve constants in one sweep)."""
    def of_param(p: Param | None):
        if p is None:
            return
        yield p.value
        for v in (p.std, p.lower, p.upper):
            if v is not None:
                yield v

    for g in topo.gait:
        yield from of_param(g.value)
    if topo.output:
        yield from topo.output
    for v in (topo.std_factor, topo.std_floor):
        if v is not None:
            yield v
    for _block, p in topo.pathways():
        for term in p.senses:
            yield from of_param(term.gain)
            yield from of_param(term.rest)
        if p.pd:
            for q in (p.pd.kp, p.pd.kd, p.pd.ref):
                yield from of_param(q)
        yield from of_param(p.const)
        if p.window:
            yield from of_param(p.window.pos_min)
            yield from of_param(p.window.pos_max)
        if p.delay:
            yield p.delay.value
    if topo.residual and topo.residual.scale is not None:
        yield topo.residual.scale


def resolve_constants(topo: Topology) -> Topology:
    topo = topo.model_copy(deep=True)
    table = {c.name: c for c in topo.constants}
    for v in _values(topo):
        if v.const is not None and v.const in table:
            v.value = table[v.const].value
    for _block, p in topo.pathways():
        if p.delay is not None and p.delay.unit is None and p.delay.value.const in table:
            p.delay.unit = table[p.delay.value.const].unit
    return topo


def fill_defaults(topo: Topology) -> Topology:
    topo = topo.model_copy(deep=True)
    if topo.phases is None:
        topo.phases = Declared(names=list(GAIT_PHASES))
    if topo.dofs is None:
        model = MODELS.get(topo.model or "")
        topo.dofs = Declared(names=list(model.dofs if model else DEFAULT_DOFS))
    if topo.clip is None:
        topo.clip = list(PAPER_CLIP)
    if topo.output is None:
        topo.output = (Value(value=DEFAULT_OUTPUT[0]), Value(value=DEFAULT_OUTPUT[1]))
    if topo.std_factor is None:
        topo.std_factor = Value(value=DEFAULT_STD_FACTOR)
    if topo.std_floor is None:
        topo.std_floor = Value(value=DEFAULT_STD_FLOOR)
    factor, floor = topo.std_factor.value, topo.std_floor.value

    def fill_std(p: Param | None) -> None:
        if p is not None and p.tunable and p.std is None:
            p.std = Value(value=max(factor * abs(p.value.value), floor))

    for g in topo.gait:
        fill_std(g.value)
    for _block, p in topo.pathways():
        for term in p.senses:
            if term.clip is None:
                term.clip = term.sense in topo.clip
            if term.rest is None:
                term.rest = Param(value=Value(value=DEFAULT_REST[term.sense]))
            fill_std(term.gain)
            fill_std(term.rest)
        if p.pd is not None:
            for key in ("kp", "kd", "ref"):
                if getattr(p.pd, key) is None:
                    setattr(p.pd, key, Param(value=Value(value=0.0)))
                fill_std(getattr(p.pd, key))
        if p.const is not None:
            fill_std(p.const)
        if p.window is not None:
            fill_std(p.window.pos_min)
            fill_std(p.window.pos_max)
    if topo.residual is not None and topo.residual.scale is None:
        topo.residual.scale = Value(value=DEFAULT_RESIDUAL_SCALE)
    return topo


def expand_sides(topo: Topology) -> Topology:
    topo = topo.model_copy(deep=True)
    legs = topo.leg_names
    for block in topo.blocks:
        expanded = []
        for p in block.pathways:
            if p.leg is not None:
                expanded.append(p)
                continue
            for leg in legs:
                copy = p.model_copy(deep=True)
                copy.leg = leg
                expanded.append(copy)
        block.pathways = expanded
    return topo


def bind_slots(topo: Topology) -> Topology:
    from reflexdsl.lang.names import parameter_table

    topo = topo.model_copy(deep=True)
    if topo.residual is None:
        return topo
    table = parameter_table(topo)
    for slot in topo.residual.slots:
        spec = table.lookup(slot.ref)
        slot.param = spec.name if spec is not None else None
    return topo


PASSES: tuple[tuple[str, Callable[[Topology], Topology]], ...] = (
    ("resolve_constants", resolve_constants),
    ("fill_defaults", fill_defaults),
    ("expand_sides", expand_sides),
    ("bind_slots", bind_slots),
)


def resolve(topo: Topology, stop_after: str | None = None) -> Topology:
    """Run the passes in order (all of them, or up to and including `stop_after`)."""
    if topo.resolved:
        return topo
    for name, fn in PASSES:
        topo = fn(topo)
        if name == stop_after:
            return topo
    topo.resolved = True
    return topo
