"""Resolved `Topology` → `KernelPlan`: the flat tables a kernel runs on, computed once.

Every pathway literal becomes part of a *term*: one sensor channel read `delay_steps` back, minus a
threshold, optionally clipped at 0, times a gain, added to one target muscle while its group is active
for the target's leg.  PD is two terms (kp on the pitch with threshold ref, kd on the pitch rate); a
constant is a term on a channel that is always 1.  Gains and thresholds are indices into an extended
value vector `[params..., fixed values...]`, so assigning a new parameter vector needs no recompile.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from reflexdsl.lang.diagnostics import Diagnostic, make
from reflexdsl.lang.model import GAIT_DEFAULTS, GAIT_PHASES, SENSE_FIELDS, SENSES, TRUNK, Param, Topology
from reflexdsl.lang.names import ParameterTable, field_names, parameter_table

N_PHASES = len(GAIT_PHASES)
SENSOR_KEYS = ("length", "velocity", "force", "trunk_pitch", "trunk_pitch_rate", "dof_pos", "dof_vel")


@dataclass
class Term:
    target: int  # muscle index in `muscles`
    channel: int  # index in the per-env sensor row
    delay_steps: int
    leg: int
    group: int
    gain: int  # index into the extended value vector
    threshold: int
    clip: bool
    window: int  # window index gating this term, or -1
    kind: str  # "length" | "velocity" | "force" | "kp" | "kd" | "const"
    pathway: int
    gain_name: str
    threshold_name: str | None


@dataclass
class WindowPlan:
    pos_channel: int
    vel_channel: int
    delay_steps: int
    pos_min: int  # extended-vector indices
    pos_max: int
    pathway: int


@dataclass
class PathwayInfo:
    group: str
    phases: list[str]
    leg: str
    target: str
    source: str
    delay_s: float
    delay_steps: int


@dataclass
class KernelPlan:
    name: str
    dt: float
    muscles: tuple[str, ...]
    dofs: tuple[str, ...]
    legs: tuple[str, ...]
    groups: tuple[str, ...]
    group_phases: np.ndarray  # (n_groups, 5) bool
    channels: dict[str, tuple[int, int]]  # sensor key → (offset, width) in the per-env row; "one" included
    n_channels: int
    history: int  # ring length L = max delay steps + 1
    terms: list[Term]
    n_clipped: int  # terms[:n_clipped] are the clipped ones
    windows: list[WindowPlan]
    table: ParameterTable
    fixed_values: np.ndarray  # extended vector = concat(params, fixed_values)
    output: tuple[float, float]
    residual_names: tuple[str, ...]
    residual_params: tuple[str, ...]
    residual_scale: float
    gait: dict[str, tuple[str, int | float]]  # setting → ("param", index) | ("value", v) | ("follows", other)
    pathways: list[PathwayInfo]
    structure_hash: str = ""
    diagnostics: list[Diagnostic] = field(default_factory=list)

    @property
    def n_params(self) -> int:
        return len(self.table.specs)

    def extended(self, params: np.ndarray) -> np.ndarray:
        return np.concatenate([params, self.fixed_values])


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


def delay_steps(seconds: float, dt: float) -> int:
    return int(round(seconds / dt))


def lower(topo: Topology, dt: float = 0.005, residual: list[str] | None = None) -> KernelPlan:
    """Lower a resolved topology.  `residual` (canonical or alias names) overrides the file's slots;
    the caller has checked them (checks.check_slots)."""
    if not topo.resolved:
        raise ValueError("lower() needs a resolved topology (transforms.resolve)")
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt must be a positive number of seconds, not {dt!r}")
    table = parameter_table(topo)
    fixed = _Fixed(len(table.specs))
    diagnostics: list[Diagnostic] = []

    legs = tuple(topo.leg_names)
    per_leg = topo.muscle_names
    muscles = tuple(f"{m}_{leg}" for leg in legs for m in per_leg)
    dofs = tuple(f"{d}_{leg}" for leg in legs for d in topo.dof_names)
    groups = tuple(g.name for g in topo.groups)
    group_phases = np.zeros((len(groups), N_PHASES), dtype=bool)
    for gi, g in enumerate(topo.groups):
        for ph in g.phases:
            group_phases[gi, GAIT_PHASES.index(ph)] = True

    # which sensor groups the topology reads decide the row layout
    used: set[str] = set()
    for _block, p in topo.pathways():
        used.update(t.sense for t in p.senses)
        if p.pd is not None:
            used.update(("trunk_pitch", "trunk_pitch_rate"))
        if p.window is not None:
            used.update(("dof_pos", "dof_vel"))
    widths = {"length": len(muscles), "velocity": len(muscles), "force": len(muscles), "trunk_pitch": 1,
              "trunk_pitch_rate": 1, "dof_pos": len(dofs), "dof_vel": len(dofs)}
    channels: dict[str, tuple[int, int]] = {}
    offset = 0
    for key in SENSOR_KEYS:
        if key in used:
            channels[key] = (offset, widths[key])
            offset += widths[key]
    channels["one"] = (offset, 1)
    n_channels = offset + 1

    def ref(canonical: str, lit: Param) -> int:
        if lit.tunable:
            return table.index[canonical]
        return fixed(lit.value.value)

    terms: list[Term] = []
    windows: list[WindowPlan] = []
    pathways: list[PathwayInfo] = []
    warned_delays: set[float] = set()
    for block, p in topo.pathways():
        gi = groups.index(block.group)
        li = legs.index(p.leg)
        target = muscles.index(f"{p.target}_{p.leg}")
        seconds = p.delay.seconds if p.delay is not None else 0.0
        steps = delay_steps(seconds, dt)
        if abs(steps * dt - seconds) > 1e-9 * max(1.0, seconds) and seconds not in warned_delays:
            warned_delays.add(seconds)
            diagnostics.append(make(
                "W601", topo.file, p.delay.span if p.delay else None,
                f"delay {seconds * 1e3:g} ms is not a multiple of the control step {dt * 1e3:g} ms; "
                f"it runs as {steps} step{'s' if steps != 1 else ''} ({steps * dt * 1e3:g} ms)",
                f"use a multiple of {dt * 1e3:g} ms"))
        pi = len(pathways)
        src = p.source_name
        pathways.append(PathwayInfo(block.group, list(topo.group(block.group).phases), p.leg, p.target, src,
                                    seconds, steps))

        def name_of(fld: str, group: str = block.group, pathway=p) -> str:
            return field_names(topo, group, pathway, fld)[0]

        wi = -1
        if p.window is not None:
            wi = len(windows)
            d = topo.dof_names.index(p.window.dof)
            dof_index = li * len(topo.dof_names) + d
            lo = p.window.pos_min
            hi = p.window.pos_max
            windows.append(WindowPlan(
                pos_channel=channels["dof_pos"][0] + dof_index, vel_channel=channels["dof_vel"][0] + dof_index,
                delay_steps=steps,
                pos_min=ref(name_of("pos_min"), lo) if lo is not None else fixed(-math.inf),
                pos_max=ref(name_of("pos_max"), hi) if hi is not None else fixed(math.inf), pathway=pi))
        for term in p.senses:
            gain_f, rest_f = SENSE_FIELDS[term.sense]
            source = muscles.index(f"{src}_{p.leg}")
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
    # clipped terms first, so clipping is one slice
    terms.sort(key=lambda t: not t.clip)
    n_clipped = sum(t.clip for t in terms)
    history = 1 + max([t.delay_steps for t in terms] + [w.delay_steps for w in windows] + [0])

    slot_refs: list[tuple[str, str]]
    if residual is not None:
        slot_refs = [(f"a{i + 1}", r) for i, r in enumerate(residual)]
    elif topo.residual is not None:
        slot_refs = [(s.name, s.ref) for s in topo.residual.slots]
    else:
        slot_refs = []
    slot_params = []
    for _name, r in slot_refs:
        c = table.canonical(r)
        if c is None:
            raise KeyError(f"residual slot names unknown parameter {r!r}")
        slot_params.append(c)
    scale = topo.residual.scale.value if topo.residual is not None and topo.residual.scale is not None else 0.5

    gait: dict[str, tuple[str, int | float]] = {}
    written = {g.name: g for g in topo.gait}
    for name in ("stance_load_threshold", "swing_load_threshold", "late_stance_threshold",
                 "liftoff_threshold", "landing_threshold"):
        g = written.get(name)
        if g is not None:
            gait[name] = ("param", table.index[f"gait.{name}"]) if g.value.tunable else ("value", g.value.value.value)
        elif name == "swing_load_threshold":
            gait[name] = ("follows", "stance_load_threshold")
        else:
            gait[name] = ("value", GAIT_DEFAULTS[name])

    lo, hi = (float(v.value) for v in topo.output)
    return KernelPlan(
        name=topo.name or "", dt=dt, muscles=muscles, dofs=dofs, legs=legs, groups=groups,
        group_phases=group_phases, channels=channels, n_channels=n_channels, history=history, terms=terms,
        n_clipped=n_clipped, windows=windows, table=table, fixed_values=np.array(fixed.values, dtype=float),
        output=(lo, hi), residual_names=tuple(n for n, _ in slot_refs), residual_params=tuple(slot_params),
        residual_scale=float(scale), gait=gait, pathways=pathways, structure_hash=topo.structure_hash,
        diagnostics=diagnostics)


assert set(SENSES) <= set(SENSOR_KEYS)
