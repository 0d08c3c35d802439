"""What each pathway term contributed over a recorded run: the kernel's terms evaluated over time at once.

Given the kernel's inputs recorded step by step (sensor readings, gait phases, residual actions), this
re-evaluates every term of a `KernelPlan` for the whole record in a few numpy operations over the time
axis — the same equation as the kernel and the reference interpreter (§3.3–3.4 of the paper):

    contribution_k(t) = gain_k(t) · g(x_k(t − d_k) − threshold_k(t))     while k's group is active for k's leg

with g the clip at 0 for clipped terms, gain and threshold scaled by p0·(1 + λ·a(t)) where a residual slot
names them, and a window leaving the term out while its DOF is outside the window and moving further out.
Summed per target muscle and clamped to the output range it reproduces the kernel's stimulation (tested).

Used by `reflexdsl inspect` (which pathways carry stimulation, and how far each residual slot can move it) and by
the optimizer's slot-activity term.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from reflexdsl.lang.backend.plan import KernelPlan

AUTHORITY_AMPLITUDE = 0.5  # the slot action of `slot_authority` by default (the readiness probes' "live" amplitude)


@dataclass
class TermTrace:
    """Per step and per term (arrays shaped (steps, terms), terms in `plan.terms` order)."""

    contribution: np.ndarray  # what the term added to its target (0 outside its group or while gated)
    in_group: np.ndarray  # bool: the term's group is active for its leg
    active: np.ndarray  # bool: in its group, not gated, and (for clipped terms) above its threshold
    reaches: np.ndarray  # bool: active, and its target's sum lies inside the output range (not clamped), so a
    # small change of the term changes the stimulation

    def stimulation(self, plan: KernelPlan) -> np.ndarray:
        """(steps, muscles): Σ of the terms onto their targets, clamped to the output range."""
        return np.clip(_target_sums(plan, self.contribution), plan.output[0], plan.output[1])


def _target_sums(plan: KernelPlan, contribution: np.ndarray) -> np.ndarray:
    """(steps, muscles): Σ of the terms onto their targets, before the output clamp."""
    targets = np.array([t.target for t in plan.terms], dtype=np.intp)
    u = np.zeros((contribution.shape[0], len(plan.muscles)))
    np.add.at(u.T, targets, contribution.T)
    return u


def sensor_rows(plan: KernelPlan, sensors: Mapping[str, np.ndarray]) -> np.ndarray:
    """(steps, channels): recorded sensor arrays (each (steps, width)) laid out as the kernel's sensor row."""
    steps = None
    rows = None
    for key, (offset, width) in plan.channels.items():
        if key == "one":
            continue
        if key not in sensors:
            raise KeyError(f"the recording has no {key!r} sensor, which this topology reads")
        value = np.asarray(sensors[key], dtype=float).reshape(len(sensors[key]), -1)
        if value.shape[1] != width:
            raise ValueError(f"recorded {key!r} has {value.shape[1]} columns, the topology reads {width}")
        if rows is None:
            steps = value.shape[0]
            rows = np.zeros((steps, plan.n_channels))
            rows[:, plan.channels["one"][0]] = 1.0
        if value.shape[0] != steps:
            raise ValueError("recorded sensor arrays differ in length")
        rows[:, offset:offset + width] = value
    if rows is None:
        steps = len(next(iter(sensors.values()))) if sensors else 0
        rows = np.ones((steps, plan.n_channels))
    return rows


def trace_terms(plan: KernelPlan, params: np.ndarray, rows: np.ndarray, phases: np.ndarray,
                residual: np.ndarray | None = None) -> TermTrace:
    """Every term over a record: `rows` (steps, channels) from `sensor_rows`, `phases` (steps, legs) the gait
    phase index of each leg at each step, `residual` (steps, slots) the actions (None: a = 0)."""
    steps = rows.shape[0]
    terms = plan.terms
    phases = np.asarray(phases, dtype=np.intp).reshape(steps, len(plan.legs))
    ext = plan.extended(np.asarray(params, dtype=float))
    slot_of = {plan.table.index[p]: s for s, p in enumerate(plan.residual_params)}
    lam_a = None
    if residual is not None and slot_of:
        lam_a = plan.residual_scale * np.asarray(residual, dtype=float).reshape(steps, len(slot_of))

    def values(indices: list[int]) -> np.ndarray:
        """(steps, n) values of extended-vector entries, scaled by their slot's 1 + λa where one names them."""
        out = np.broadcast_to(ext[np.asarray(indices, dtype=np.intp)], (steps, len(indices))).copy()
        if lam_a is not None:
            for col, index in enumerate(indices):
                if index in slot_of:
                    out[:, col] *= 1.0 + lam_a[:, slot_of[index]]
        return out

    t = np.arange(steps)

    def delayed(channel: list[int], delay: list[int]) -> np.ndarray:
        rows_at = np.maximum(t[:, None] - np.asarray(delay, dtype=np.intp)[None, :], 0)
        return rows[rows_at, np.asarray(channel, dtype=np.intp)[None, :]]

    x = delayed([k.channel for k in terms], [k.delay_steps for k in terms])
    delta = x - values([k.threshold for k in terms])
    clip = np.array([k.clip for k in terms], dtype=bool)
    delta = np.where(clip[None, :], np.maximum(delta, 0.0), delta)
    contribution = values([k.gain for k in terms]) * delta

    legs = np.array([k.leg for k in terms], dtype=np.intp)
    groups = np.array([k.group for k in terms], dtype=np.intp)
    in_group = plan.group_phases[groups[None, :], phases[:, legs]]

    passed = np.ones_like(in_group)
    if plan.windows:
        w = plan.windows
        q = delayed([v.pos_channel for v in w], [v.delay_steps for v in w])
        qd = delayed([v.vel_channel for v in w], [v.delay_steps for v in w])
        q_min, q_max = values([v.pos_min for v in w]), values([v.pos_max for v in w])
        gated = ((q > q_max) & (qd > 0)) | ((q < q_min) & (qd < 0))
        for k, term in enumerate(terms):
            if term.window >= 0:
                passed[:, k] = ~gated[:, term.window]
    live = in_group & passed
    contribution = np.where(live, contribution, 0.0)
    above = np.where(clip[None, :], delta > 0, contribution != 0)
    active = live & above
    u = _target_sums(plan, contribution)[:, [k.target for k in terms]]
    inside = (u > plan.output[0]) & (u < plan.output[1])
    return TermTrace(contribution=contribution, in_group=in_group, active=active, reaches=active & inside)


def slot_terms(plan: KernelPlan) -> list[list[int]]:
    """For each residual slot, the indices of the terms whose gain or threshold it scales."""
    out = []
    for name in plan.residual_params:
        index = plan.table.index[name]
        out.append([k for k, t in enumerate(plan.terms) if index in (t.gain, t.threshold)])
    return out


def active_share(trace: TermTrace, columns: list[int], *, reaching: bool = False) -> float:
    """The share of the terms' group time in which they are active (pooled over the given terms); with
    `reaching`, active while their target's stimulation is not clamped at an output bound."""
    if not columns:
        return 0.0
    in_group = trace.in_group[:, columns].sum()
    mask = trace.reaches if reaching else trace.active
    return float(mask[:, columns].sum() / in_group) if in_group else 0.0


def slot_authority(plan: KernelPlan, params: np.ndarray, rows: np.ndarray, phases: np.ndarray,
                   residual: np.ndarray | None = None, amplitude: float = AUTHORITY_AMPLITUDE,
                   base: TermTrace | None = None) -> list[float]:
    """For each residual slot, how far `amplitude` on it moves its muscles' stimulation, open loop.

    The record is replayed with the slot's action shifted by +amplitude and by −amplitude (the other slots as
    recorded); the result is the mean |Δ stimulation| of the slot's target muscles over its terms' group time,
    the two signs averaged. Output clamping counts: a slot whose muscle sits at a bound moves it little.
    `base`: `trace_terms` of this same record and residual, when the caller has it already (it is not traced
    again).
    """
    n_slots = len(plan.residual_names)
    steps = rows.shape[0]
    if not n_slots:
        return []
    recorded = np.zeros((steps, n_slots)) if residual is None else np.asarray(residual, dtype=float).reshape(
        steps, n_slots)
    if base is None:
        base = trace_terms(plan, params, rows, phases, recorded)
    u0 = base.stimulation(plan)
    out = []
    for s, cols in enumerate(slot_terms(plan)):
        in_group = base.in_group[:, cols]
        if not in_group.any():  # no terms, or never in their group
            out.append(0.0)
            continue
        targets = np.array([plan.terms[k].target for k in cols], dtype=np.intp)
        moved = []
        for sign in (1.0, -1.0):
            shifted = recorded.copy()
            shifted[:, s] += sign * amplitude
            du = np.abs(trace_terms(plan, params, rows, phases, shifted).stimulation(plan) - u0)
            moved.append(float(du[:, targets][in_group].mean()))
        out.append(float(np.mean(moved)))
    return out
