"""Resolved `Topology` → `KernelPlan` (plan.py), in stages: the layout (muscles, dofs, groups), the sensor
row, the terms and windows of every pathway, the residual slots, the gait settings.

PD is two terms (kp on the pitch with threshold ref, kd on the pitch rate); a constant is a term on a
channel that is always 1.  Clipped terms come first, so clipping is one slice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from reflexdsl.lang.backend.plan import (
    N_PHASES,
    SENSOR_KEYS,
    KernelPlan,
    PathwayInfo,
    Term,
    WindowPlan,
    delay_steps,
)
from reflexdsl.lang.diagnostics import Diagnostic, ReflexError, make
from reflexdsl.lang.model.fingerprint import structure_hash
from reflexdsl.lang.model.names import ParameterTable, field_names, parameter_table
from reflexdsl.lang.model.topology import (
    GAIT_DEFAULTS,
    GAIT_PHASES,
    GAIT_SETTINGS,
    SENSE_FIELDS,
    TRUNK,
    Block,
    Param,
    Pathway,
    Topology,
)
from reflexdsl.lang.passes.defaults import DEFAULT_RESIDUAL_SCALE


class _Fixed:
    """Interning of fixed values into the tail of the extended vector."""

    def __init__(self, n_params: int):
        self.n_params = n_params
        self.values: list[float] = []
        self.index: dict[float, int] = {}

    def __call__(self, value: float) -> int:
        key = float(value)
        if key not in self.index:
            self.index[key] = self.n_params + len(self.values)
            self.values.append(key)
        return self.index[key]


MAX_HISTORY_STEPS = 100_001  # sensor history rows a kernel may keep (E409 beyond)

@dataclass
class _Layout:
    """Names in kernel order: muscles and dofs leg-major with their side suffix."""

    legs: tuple[str, ...]
    muscles: tuple[str, ...]
    dofs: tuple[str, ...]
    groups: tuple[str, ...]
    group_phases: np.ndarray  # (n_groups, 5) bool


@dataclass
class _Lowered:
    """What the pathways lower to."""

    terms: list[Term] = field(default_factory=list)
    windows: list[WindowPlan] = field(default_factory=list)
    pathways: list[PathwayInfo] = field(default_factory=list)
    diagnostics: list[Diagnostic] = field(default_factory=list)
    warned_delays: set[float] = field(default_factory=set)


def layout(topo: Topology) -> _Layout:
    legs = tuple(topo.leg_names)
    groups = tuple(g.name for g in topo.groups)
    group_phases = np.zeros((len(groups), N_PHASES), dtype=bool)
    for gi, g in enumerate(topo.groups):
        for ph in g.phases:
            group_phases[gi, GAIT_PHASES.index(ph)] = True
    return _Layout(legs=legs, muscles=tuple(f"{m}_{leg}" for leg in legs for m in topo.muscle_names),
                   dofs=tuple(f"{d}_{leg}" for leg in legs for d in topo.dof_names), groups=groups,
                   group_phases=group_phases)


def sensor_row(topo: Topology, lay: _Layout) -> tuple[dict[str, tuple[int, int]], int]:
    """(channels, n_channels): the sensor groups the topology reads, in SENSOR_KEYS order, then `one`."""
    used: set[str] = set()
    for _block, p in topo.pathways():
        used.update(t.sense for t in p.senses)
        if p.pd is not None:
            used.update(("trunk_pitch", "trunk_pitch_rate"))
        if p.window is not None:
            used.update(("dof_pos", "dof_vel"))
    widths = {"length": len(lay.muscles), "velocity": len(lay.muscles), "force": len(lay.muscles),
              "trunk_pitch": 1, "trunk_pitch_rate": 1, "dof_pos": len(lay.dofs), "dof_vel": len(lay.dofs)}
    channels: dict[str, tuple[int, int]] = {}
    offset = 0
    for key in SENSOR_KEYS:
        if key in used:
            channels[key] = (offset, widths[key])
            offset += widths[key]
    channels["one"] = (offset, 1)
    return channels, offset + 1


class _Values:
    """Where a literal lives in the extended vector: its parameter index, or an interned fixed value."""

    def __init__(self, table: ParameterTable):
        self.table = table
        self.fixed = _Fixed(len(table.specs))

    def __call__(self, canonical: str, lit: Param) -> int:
        if lit.tunable:
            return self.table.index[canonical]
        return self.fixed(lit.value.value)


def _delay_warning(topo: Topology, p: Pathway, seconds: float, steps: int, dt: float, out: _Lowered) -> None:
    """W601, once per distinct delay that is not a multiple of dt."""
    if abs(steps * dt - seconds) > 1e-9 * max(1.0, seconds) and seconds not in out.warned_delays:
        out.warned_delays.add(seconds)
        out.diagnostics.append(make(
            "W601", topo.file, p.delay.span if p.delay else None,
            f"delay {seconds * 1e3:g} ms is not a multiple of the control step {dt * 1e3:g} ms; "
            f"it runs as {steps} step{'s' if steps != 1 else ''} ({steps * dt * 1e3:g} ms)",
            f"use a multiple of {dt * 1e3:g} ms"))


def lower_pathway(topo: Topology, block: Block, p: Pathway, lay: _Layout, channels: dict[str, tuple[int, int]],
                  ref: _Values, dt: float, out: _Lowered) -> None:
    """Append one pathway's terms (and its window) to `out`."""
    fixed = ref.fixed
    gi = lay.groups.index(block.group)
    li = lay.legs.index(p.leg)
    target = lay.muscles.index(f"{p.target}_{p.leg}")
    seconds = p.delay.seconds if p.delay is not None else 0.0
    steps = delay_steps(seconds, dt)
    _delay_warning(topo, p, seconds, steps, dt, out)
    pi = len(out.pathways)
    src = p.source_name
    out.pathways.append(PathwayInfo(block.group, list(topo.group(block.group).phases), p.leg, p.target, src,
                                    seconds, steps))

    def name_of(fld: str) -> str:
        return field_names(topo, block.group, p, fld)[0]

    wi = -1
    if p.window is not None:
        wi = len(out.windows)
        dof_index = li * len(topo.dof_names) + topo.dof_names.index(p.window.dof)
        lo, hi = p.window.pos_min, p.window.pos_max
        out.windows.append(WindowPlan(
            pos_channel=channels["dof_pos"][0] + dof_index, vel_channel=channels["dof_vel"][0] + dof_index,
            delay_steps=steps,
            pos_min=ref(name_of("pos_min"), lo) if lo is not None else fixed(-math.inf),
            pos_max=ref(name_of("pos_max"), hi) if hi is not None else fixed(math.inf), pathway=pi))
    terms = out.terms
    for term in p.senses:
        gain_f, rest_f = SENSE_FIELDS[term.sense]
        source = lay.muscles.index(f"{src}_{p.leg}")
        terms.append(Term(target, channels[term.sense][0] + source, steps, li, gi,
                          ref(name_of(gain_f), term.gain), ref(name_of(rest_f), term.rest), bool(term.clip), wi,
                          term.sense, pi, name_of(gain_f), name_of(rest_f)))
    if p.pd is not None:
        assert src == TRUNK
        terms.append(Term(target, channels["trunk_pitch"][0], steps, li, gi, ref(name_of("KP"), p.pd.kp),
                          ref(name_of("P0"), p.pd.ref), False, wi, "kp", pi, name_of("KP"), name_of("P0")))
        if p.pd.kd.tunable or p.pd.kd.value.value != 0:
            terms.append(Term(target, channels["trunk_pitch_rate"][0], steps, li, gi,
                              ref(name_of("KD"), p.pd.kd), fixed(0.0), False, wi, "kd", pi, name_of("KD"), None))
    if p.const is not None:
        # the constant is what a window lets through, so it is never gated (window = -1)
        terms.append(Term(target, channels["one"][0], 0, li, gi, ref(name_of("C"), p.const), fixed(0.0),
                          False, -1, "const", pi, name_of("C"), None))


def residual_slots(topo: Topology, table: ParameterTable,
                   residual: list[str] | None) -> tuple[tuple[str, ...], tuple[str, ...], float]:
    """(slot names, canonical parameters, λ): `residual` overrides the file's slots."""
    if residual is not None:
        slot_refs = [(f"a{i + 1}", r) for i, r in enumerate(residual)]
    elif topo.residual is not None:
        slot_refs = [(s.name, s.ref) for s in topo.residual.slots]
    else:
        slot_refs = []
    params = []
    for _name, r in slot_refs:
        c = table.canonical(r)
        if c is None:
            raise KeyError(f"residual slot names unknown parameter {r!r}")
        params.append(c)
    if topo.residual is not None and topo.residual.scale is not None:
        scale = topo.residual.scale.value
    else:
        scale = DEFAULT_RESIDUAL_SCALE
    return tuple(n for n, _ in slot_refs), tuple(params), float(scale)


def gait_settings(topo: Topology, table: ParameterTable) -> dict[str, tuple[str, int | float]]:
    """setting → ("param", index) | ("value", v) | ("follows", other): the swing threshold follows the
    stance one unless written."""
    gait: dict[str, tuple[str, int | float]] = {}
    written = {g.name: g for g in topo.gait}
    for name in GAIT_SETTINGS:
        g = written.get(name)
        if g is not None:
            gait[name] = ("param", table.index[f"gait.{name}"]) if g.value.tunable else ("value", g.value.value.value)
        elif name == "swing_load_threshold":
            gait[name] = ("follows", "stance_load_threshold")
        else:
            gait[name] = ("value", GAIT_DEFAULTS[name])
    return gait


def lower(topo: Topology, dt: float = 0.005, residual: list[str] | None = None) -> KernelPlan:
    """Lower a resolved topology.  `residual` (canonical or alias names) overrides the file's slots;
    the caller has checked them (checks.registry.check_slots)."""
    if not topo.resolved:
        raise ValueError("lower() needs a resolved topology (passes.pipeline.resolve)")
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt must be a positive number of seconds, not {dt!r}")
    table = parameter_table(topo)
    ref = _Values(table)
    lay = layout(topo)
    channels, n_channels = sensor_row(topo, lay)
    out = _Lowered()
    for block, p in topo.pathways():
        lower_pathway(topo, block, p, lay, channels, ref, dt, out)
    terms = sorted(out.terms, key=lambda t: not t.clip)  # clipped terms first, so clipping is one slice
    history = 1 + max([t.delay_steps for t in terms] + [w.delay_steps for w in out.windows] + [0])
    if history > MAX_HISTORY_STEPS:  # the ring buffer would be history × envs × channels floats: refuse first
        raise ReflexError([make("E409", topo.file, None,
                                f"the longest delay is {history - 1} control steps of {dt:g} s, over the maximum of "
                                f"{MAX_HISTORY_STEPS - 1}", "use a larger control step or shorter delays")])
    slot_names, slot_params, scale = residual_slots(topo, table, residual)
    lo, hi = (float(v.value) for v in topo.output)
    return KernelPlan(
        name=topo.name or "", dt=dt, muscles=lay.muscles, dofs=lay.dofs, legs=lay.legs, groups=lay.groups,
        group_phases=lay.group_phases, channels=channels, n_channels=n_channels, history=history, terms=terms,
        n_clipped=sum(t.clip for t in terms), windows=out.windows, table=table,
        fixed_values=np.array(ref.fixed.values, dtype=float), output=(lo, hi), residual_names=slot_names,
        residual_params=slot_params, residual_scale=scale, gait=gait_settings(topo, table),
        pathways=out.pathways, structure_hash=structure_hash(topo), diagnostics=out.diagnostics)
