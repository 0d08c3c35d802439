"""The batched kernel layout (n_envs > 1): its namespace and the source of its step function, together.

Arrays are (rows, n_envs), so every gather and slot update is a row operation.  Rows, not terms: a block
is one (leg, group).  Terms that need their threshold at run time (clipped, windowed, or named by a
residual slot) get a row each and come first in their block; the other terms of a block that read the same
(channel, delay) share one row, their thresholds folded with the constants into the block's bias row (a
row of ones), so they cost nothing per step.  Each block's rows are scaled by the block's phase activity
(0/1 per env), then one `matmul` per leg sums them onto its muscles.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from reflexdsl.lang.backend.layout import (
    Shared,
    header,
    index_tables,
    residual_prologue,
    step_function,
    window_prologue,
)
from reflexdsl.lang.backend.plan import N_PHASES, KernelPlan, Term

CLIPPED, AT_RUN_TIME, SHARED = 0, 1, 2  # how a term gets its row, in the order rows come in a block


@dataclass
class Row:
    """One row of `gathered`: a (delay, channel) read and the terms it carries."""

    delay_steps: int
    channel: int
    terms: list[Term]
    explicit: bool  # one term that subtracts its threshold at run time (else: a shared or bias row)
    bias: int = -1  # the bias row of the row's block

    @property
    def term(self) -> Term:
        """The term of an explicit row."""
        return self.terms[0]


@dataclass
class Block:
    """The rows of one (leg, group): explicit rows first (clipped ones leading), shared rows, the bias row."""

    index: int
    leg: int
    group: int
    start: int
    stop: int  # the bias row is stop - 1
    n_explicit: int
    n_clip: int
    always_active: bool  # its group has every phase: no phase mask

    # names of this block's views in the namespace, as the generated source spells them
    @property
    def rows_name(self) -> str:
        return f"xa_{self.index}"

    @property
    def explicit_name(self) -> str:
        return f"xe_{self.index}"

    @property
    def thresholds_name(self) -> str:
        return f"thr_{self.index}"

    @property
    def clipped_name(self) -> str:
        return f"xc_{self.index}"

    @property
    def active_name(self) -> str:
        return f"active_{self.index}"


@dataclass
class Leg:
    """One leg's matmul: its muscles' gains over the leg's rows."""

    leg: int
    start: int
    stop: int
    gains: np.ndarray = field(repr=False)  # (muscles per leg, rows)

    @property
    def rows_name(self) -> str:
        return f"leg_rows_{self.leg}"

    @property
    def gains_name(self) -> str:
        return f"leg_gains_{self.leg}"

    @property
    def out_name(self) -> str:
        return f"u_leg_{self.leg}"


def category(t: Term, slot_of: dict[int, int]) -> int:
    if t.clip:
        return CLIPPED
    if t.window >= 0 or t.gain in slot_of or t.threshold in slot_of:
        return AT_RUN_TIME
    return SHARED


def _block_rows(terms: list[Term], one: int, slot_of: dict[int, int]) -> list[Row]:
    """The rows of one block, bias row last."""
    rows: list[Row] = []
    shared: dict[tuple[int, int], Row] = {}
    for t in terms:
        if category(t, slot_of) != SHARED:
            rows.append(Row(t.delay_steps, t.channel, [t], True))
        elif t.channel == one:
            continue  # constants go on the bias row
        elif (t.delay_steps, t.channel) in shared:
            shared[(t.delay_steps, t.channel)].terms.append(t)
        else:
            shared[(t.delay_steps, t.channel)] = row = Row(t.delay_steps, t.channel, [t], False)
            rows.append(row)
    rows.append(Row(0, one, [t for t in terms if category(t, slot_of) == SHARED and t.channel == one], False))
    return rows


def plan_rows(plan: KernelPlan, slot_of: dict[int, int]) -> tuple[list[Row], list[Block]]:
    """Rows and blocks, leg-major so each leg's rows are contiguous."""
    one = plan.channels["one"][0]
    rows: list[Row] = []
    blocks: list[Block] = []
    for li in range(len(plan.legs)):
        for gi in range(len(plan.groups)):
            terms = sorted((t for t in plan.terms if t.leg == li and t.group == gi),
                           key=lambda t: (category(t, slot_of), plan.terms.index(t)))
            if not terms:
                continue
            start = len(rows)
            rows += _block_rows(terms, one, slot_of)
            for row in rows[start:]:
                row.bias = len(rows) - 1
            blocks.append(Block(index=len(blocks), leg=li, group=gi, start=start, stop=len(rows),
                                n_explicit=sum(category(t, slot_of) != SHARED for t in terms),
                                n_clip=sum(category(t, slot_of) == CLIPPED for t in terms),
                                always_active=bool(plan.group_phases[gi].all())))
    return rows, blocks


class Batch:
    def __init__(self, plan: KernelPlan, shared: Shared, sensor_keys: tuple[str, ...], n_envs: int):
        self.plan = plan
        E, k, slot_of = n_envs, shared.k, shared.slot_of
        one = plan.channels["one"][0]
        rows, blocks = plan_rows(plan, slot_of)
        self.rows = rows
        R, W, L, C, M = len(rows), len(plan.windows), plan.history, plan.n_channels, len(plan.muscles)
        reads = [(row.delay_steps, row.channel) for row in rows]
        reads += [(w.delay_steps, w.pos_channel) for w in plan.windows]
        reads += [(w.delay_steps, w.vel_channel) for w in plan.windows]
        if not reads:  # a topology without pathways: keep the arrays non-empty (numpy's take needs a row)
            reads = [(0, one)]
        buf = np.zeros((L, C, E))  # env innermost: every gather and update is a row operation
        buf[:, one, :] = 1.0
        gathered = np.zeros((len(reads), E))
        explicit = [r for r, row in enumerate(rows) if row.explicit]
        self.thr_rows = np.zeros(R)  # thresholds of explicit rows (0 elsewhere)
        self.thr_idx = np.array([row.term.threshold if row.explicit else -1 for row in rows], dtype=np.intp)
        u_t = np.zeros((M, E))  # muscles × envs; step returns its transpose, a view
        state = shared.state

        def fill_fresh(h: int) -> None:
            fresh = shared.fresh
            buf[:, :, fresh] = buf[h][:, fresh][None, :, :]
            fresh[:] = False
            state[1] = 0

        ns = dict(shared.namespace)
        bshape = (W, E)
        ns.update({"b_out": np.zeros(bshape, dtype=bool), "b_dir": np.zeros(bshape, dtype=bool),
                   "b_low": np.zeros(bshape, dtype=bool)})
        active = np.zeros((len(blocks), E))
        for b in blocks:
            a = b.start
            ns.update({b.rows_name: gathered[a:b.stop], b.explicit_name: gathered[a:a + b.n_explicit],
                       b.thresholds_name: self.thr_rows[a:a + b.n_explicit, None],
                       b.clipped_name: gathered[a:a + b.n_clip], b.active_name: active[b.index]})
        self.legs = self._legs(blocks, gathered, u_t, ns)
        slot_rows_t = [r for r in explicit if rows[r].term.threshold in slot_of]
        slot_rows_g = [r for r in explicit if rows[r].term.gain in slot_of]
        windowed = [r for r in explicit if rows[r].term.window >= 0]
        ns.update({
            "fill_fresh": fill_fresh, "flat": buf.reshape(L * C, E), "index": index_tables(plan, reads),
            "rows": [buf[h] for h in range(L)], "one": np.ones((1, E)), "gathered": gathered,
            "codes": np.zeros(E, dtype=np.intp), "block_active_by_code": self._active_by_code(blocks),
            "active": active, "u_t": u_t, "u": u_t.T, "res": np.zeros((k, E)), "thr_rows": self.thr_rows[:, None],
            "t_rows": np.array(slot_rows_t, dtype=np.intp),
            "t_slot": np.array([slot_of[rows[r].term.threshold] for r in slot_rows_t], dtype=np.intp),
            "g_rows": np.array(slot_rows_g, dtype=np.intp),
            "g_slot": np.array([slot_of[rows[r].term.gain] for r in slot_rows_g], dtype=np.intp),
            "wq": gathered[R:R + W], "wv": gathered[R + W:R + 2 * W],
            "wcols": np.array(windowed, dtype=np.intp),
            "wmap": np.array([rows[r].term.window for r in windowed], dtype=np.intp),
        })
        self.namespace = ns
        self.source = header(plan, E, k) + step_function(self._body(
            sensor_keys, blocks, n_windows=W, n_slots=k, has_thr_slots=bool(slot_rows_t),
            has_gain_slots=bool(slot_rows_g)))

    def _active_by_code(self, blocks: list[Block]) -> np.ndarray:
        """[block, pr * 5 + pl]: 1 where the block's group is active in its leg's phase."""
        group_phases = self.plan.group_phases
        active_by_code = np.zeros((len(blocks), N_PHASES * N_PHASES))
        for b in blocks:
            for pr in range(N_PHASES):
                for pl in range(N_PHASES):
                    active_by_code[b.index, pr * N_PHASES + pl] = float(group_phases[b.group, pr if b.leg == 0 else pl])
        return active_by_code

    def _legs(self, blocks: list[Block], gathered: np.ndarray, u_t: np.ndarray, ns: dict) -> list[Leg]:
        """One gain matrix per leg over that leg's rows: u[:, leg] = gains @ rows."""
        per_leg = len(self.plan.muscles) // len(self.plan.legs)  # muscles are leg-major
        legs = []
        for li in range(len(self.plan.legs)):
            mine = [b for b in blocks if b.leg == li]
            if not mine:
                continue
            lo, hi = mine[0].start, mine[-1].stop
            leg = Leg(li, lo, hi, np.zeros((per_leg, hi - lo)))  # matmul(gains, rows) → (muscles, n_envs)
            ns[leg.rows_name] = gathered[lo:hi]
            ns[leg.gains_name] = leg.gains
            ns[leg.out_name] = u_t[li * per_leg:(li + 1) * per_leg]
            legs.append(leg)
        return legs

    def _body(self, sensor_keys, blocks: list[Block], *, n_windows: int, n_slots: int, has_thr_slots: bool,
              has_gain_slots: bool) -> list[str]:
        parts = []
        for key in sensor_keys:
            if key in ("trunk_pitch", "trunk_pitch_rate"):
                parts.append(f'sensors["{key}"].reshape(1, n_envs)')
            else:
                parts.append(f'sensors["{key}"].T')
        parts.append("one")
        body = [
            "h = state[0] + 1",
            "if h == history:",
            "    h = 0",
            "state[0] = h",
            f"concatenate(({', '.join(parts)},), axis=0, out=rows[h])",
            "if state[1]:  # envs reset since the last step: fill their history with this sample",
            "    fill_fresh(h)",
            "take(flat, index[h], axis=0, out=gathered, mode='clip')  # every row's delayed value, (rows, n_envs)",
        ]
        if n_slots:
            body += residual_prologue("multiply(residual.T, residual_scale, out=res)  # λ·a as (slots, n_envs)")
        for b in blocks:
            if b.n_explicit:
                body += [f"subtract({b.explicit_name}, {b.thresholds_name}, out={b.explicit_name})  "
                         f"# block {b.index}: rows {b.start}:{b.start + b.n_explicit}"]
        if n_slots and has_thr_slots:
            body += [
                "if residual is not None:  # thr0·(1 + λa) on slot thresholds",
                "    gathered[t_rows] -= thr_rows[t_rows] * res[t_slot]",
            ]
        for b in blocks:
            if b.n_clip:
                body += [f"maximum({b.clipped_name}, 0.0, out={b.clipped_name})"]
        if n_windows:
            body += window_prologue("wmin", "wmax")
            body += [
                "greater(wq, wmax_now, out=b_out)",
                "greater(wv, 0.0, out=b_dir)",
                "logical_and(b_out, b_dir, out=b_out)",
                "less(wq, wmin_now, out=b_low)",
                "less(wv, 0.0, out=b_dir)",
                "logical_and(b_low, b_dir, out=b_low)",
                "logical_or(b_out, b_low, out=b_out)",
                "logical_not(b_out, out=b_out)",
                "gathered[wcols] *= b_out[wmap]",
            ]
        if n_slots and has_gain_slots:
            body += [
                "if residual is not None:  # gain0·(1 + λa) on slot gains",
                "    gathered[g_rows] *= 1.0 + res[g_slot]",
            ]
        body += [
            "if phase.min() < 0 or phase.max() > 4:",
            "    raise ValueError('phase values must be 0..4 (EarlyStance..Landing)')",
        ]
        if any(not b.always_active for b in blocks):
            body += [
                "multiply(phase[:, 0], 5, out=codes)",
                "add(codes, phase[:, 1], out=codes)",
                "take(block_active_by_code, codes, axis=1, out=active, mode='clip')  # (blocks, n_envs): 0/1",
            ]
        for b in blocks:
            if b.always_active:
                body += [f"# block {b.index}: rows {b.start}:{b.stop} are active in every phase"]
            else:
                body += [f"multiply({b.rows_name}, {b.active_name}, out={b.rows_name})  "
                         f"# block {b.index}: rows {b.start}:{b.stop} (bias last)"]
        for leg in self.legs:
            body += [f"matmul({leg.gains_name}, {leg.rows_name}, out={leg.out_name})  "
                     f"# leg {leg.leg}: (muscles, rows) @ (rows, n_envs)"]
        body += [
            "maximum(u_t, out_lo, out=u_t)",
            "minimum(u_t, out_hi, out=u_t)",
            "return u  # = u_t.T, a (n_envs, muscles) view of the (muscles, n_envs) buffer",
        ]
        return body

    def set_params(self, ext: np.ndarray) -> None:
        """Thresholds of explicit rows and each leg's gain matrix from the extended value vector."""
        explicit = self.thr_idx >= 0
        self.thr_rows[explicit] = ext[self.thr_idx[explicit]]
        for leg in self.legs:
            gains, lo = leg.gains, leg.start
            per_leg = gains.shape[0]
            gains[:] = 0.0
            for r in range(lo, leg.stop):
                row = self.rows[r]
                for t in row.terms:
                    local = t.target - leg.leg * per_leg
                    g = ext[t.gain]
                    gains[local, r - lo] += g  # on the bias row: the constants
                    if not row.explicit and t.kind != "const":
                        # a shared row carries the raw sensor value: its threshold goes on the bias row
                        gains[local, row.bias - lo] -= g * ext[t.threshold]
