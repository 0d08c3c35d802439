"""Pass `resolve_constants`: every `$name` reference gets its value (the reference stays recorded for `fmt`)."""

from __future__ import annotations

from reflexdsl.lang.model.topology import Param, Topology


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
