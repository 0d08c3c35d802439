"""Pass `fill_defaults`: phases, dofs, clipping, output range, rest values and the std of tunable literals,
where the file leaves them out (SCONE's defaults where SCONE has one)."""

from __future__ import annotations

from reflexdsl.lang.model.bodies import DEFAULT_DOFS, known_body
from reflexdsl.lang.model.topology import (
    DEFAULT_REST,
    GAIT_PHASES,
    PAPER_CLIP,
    Declared,
    Param,
    Topology,
    Value,
)

DEFAULT_STD_FACTOR = 0.1  # SCONE's auto_std_factor default
DEFAULT_STD_FLOOR = 0.01
DEFAULT_OUTPUT = (0.01, 1.0)
DEFAULT_RESIDUAL_SCALE = 0.5


def fill_defaults(topo: Topology) -> Topology:
    topo = topo.model_copy(deep=True)
    if topo.phases is None:
        topo.phases = Declared(names=list(GAIT_PHASES))
    if topo.dofs is None:
        model = known_body(topo)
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
