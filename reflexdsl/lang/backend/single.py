"""The single-environment kernel layout: its namespace and the source of its step function, together.

Flat arrays; the sensors are copied into the ring row through precomputed views; one `take` gathers
every delayed value; the phase pair selects a precomputed gain·incidence·mask matrix, so summing onto
the muscles is one `dot`.  Residual slots enter through two small `dot`s with slot matrices (thresholds,
then gains), never by rebuilding a matrix.  Terms are ordered clipped first, so clipping is one slice.
"""

from __future__ import annotations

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


def push_name(key: str) -> str:
    """The namespace name of the ring-row views a sensor is copied into."""
    return f"push_{key}"


def window_columns_name(wi: int) -> str:
    """The namespace name of the term columns window `wi` gates."""
    return f"wcols_{wi}"


def ordered_terms(plan: KernelPlan) -> list[Term]:
    """The plan's terms, clipped ones first (so clipping is one slice), otherwise in plan order."""
    order = sorted(range(len(plan.terms)), key=lambda i: (not plan.terms[i].clip, i))
    return [plan.terms[i] for i in order]


def incidence_by_phase(plan: KernelPlan, terms: list[Term]) -> np.ndarray:
    """[pr * 5 + pl, term, muscle]: 1 where the term adds onto the muscle and its group is active in
    its leg's phase (pr right, pl left)."""
    T, M = len(terms), len(plan.muscles)
    incidence = np.zeros((T, M))
    for i, t in enumerate(terms):
        incidence[i, t.target] = 1.0
    phase_mask = np.zeros((N_PHASES * N_PHASES, T))
    for pr in range(N_PHASES):
        for pl in range(N_PHASES):
            for i, t in enumerate(terms):
                phase_mask[pr * N_PHASES + pl, i] = float(plan.group_phases[t.group, pr if t.leg == 0 else pl])
    return incidence[None, :, :] * phase_mask[:, :, None]


class SingleEnv:
    def __init__(self, plan: KernelPlan, shared: Shared, sensor_keys: tuple[str, ...]):
        self.plan = plan
        self.shared = shared
        k, slot_of = shared.k, shared.slot_of
        terms = ordered_terms(plan)
        self.terms = terms
        T, W, M, L, C = len(terms), len(plan.windows), len(plan.muscles), plan.history, plan.n_channels
        self.gain_idx = np.array([t.gain for t in terms], dtype=np.intp)
        self.thr_idx = np.array([t.threshold for t in terms], dtype=np.intp)
        self.incidence_by_phase = incidence_by_phase(plan, terms)
        reads = [(t.delay_steps, t.channel) for t in terms]
        reads += [(w.delay_steps, w.pos_channel) for w in plan.windows]
        reads += [(w.delay_steps, w.vel_channel) for w in plan.windows]
        buf = np.zeros((L, C))
        buf[:, plan.channels["one"][0]] = 1.0
        self.buf = buf
        gathered = np.zeros(len(reads))
        x = gathered[:T]
        self.thr = np.zeros(T)
        self.gain_incidence_by_phase = np.zeros((N_PHASES * N_PHASES, T, M))
        self.t_cols = [i for i, t in enumerate(terms) if t.threshold in slot_of]
        self.g_cols = [i for i, t in enumerate(terms) if t.gain in slot_of]
        self.thr_slots = np.zeros((T, k + 1))  # thr_now = thr_slots @ [λa, 1]
        self.gain_slots = np.zeros((T, k + 1))  # gain factor = gain_slots @ [λa, 1]
        res_aug = np.zeros(k + 1)
        res_aug[k] = 1.0
        u = np.zeros((1, M))
        state = shared.state

        def fill_fresh(h: int) -> None:
            buf[:] = buf[h]
            shared.fresh[:] = False
            state[1] = 0

        n_clip = sum(t.clip for t in terms)
        ns = dict(shared.namespace)
        ns.update({
            "fill_fresh": fill_fresh, "flat": buf.reshape(L * C), "index": index_tables(plan, reads),
            "gathered": gathered, "x": x, "x_clip": x[:n_clip], "thr": self.thr, "u": u, "u_row": u[0],
            "wq": gathered[T:T + W], "wv": gathered[T + W:T + 2 * W],
            "wcols": np.array([i for i, t in enumerate(terms) if t.window >= 0], dtype=np.intp),
            "wmap": np.array([t.window for t in terms if t.window >= 0], dtype=np.intp),
            "gain_incidence_by_phase": list(self.gain_incidence_by_phase),
            "wmin_list": shared.wmin_list, "wmax_list": shared.wmax_list,
            "res_aug": res_aug, "res_2d": res_aug[:k].reshape(1, k), "res": res_aug,
            "thr_slots": self.thr_slots, "gain_slots": self.gain_slots,
            "thr_now": np.zeros(T), "gain_now": np.zeros(T),
        })
        for key in sensor_keys:
            off, width = plan.channels[key]
            ns[push_name(key)] = [buf[h, off:off + width] for h in range(L)]
        for wi in range(W):
            ns[window_columns_name(wi)] = np.array([i for i, t in enumerate(terms) if t.window == wi], dtype=np.intp)
        self.namespace = ns
        self.source = header(plan, 1, k) + step_function(self._body(
            sensor_keys, n_terms=T, n_windows=W, n_slots=k, n_clip=n_clip, has_thr_slots=bool(self.t_cols),
            has_gain_slots=bool(self.g_cols)))

    @staticmethod
    def _body(sensor_keys, *, n_terms: int, n_windows: int, n_slots: int, n_clip: int, has_thr_slots: bool,
              has_gain_slots: bool) -> list[str]:
        body: list[str] = [
            "h = state[0] + 1",
            "if h == history:",
            "    h = 0",
            "state[0] = h",
        ]
        body += [f'{push_name(key)}[h][...] = sensors["{key}"]' for key in sensor_keys]
        body += [
            "if state[1]:  # the env was reset since the last step: fill its history with this sample",
            "    fill_fresh(h)",
            "flat.take(index[h], out=gathered, mode='clip')  # mode clip: out= is not buffered",
        ]
        if n_slots:
            body += residual_prologue("multiply(residual, residual_scale, out=res_2d)  # res_aug = [λ·a..., 1]")
            if has_thr_slots:
                body += [
                    "    dot(thr_slots, res_aug, out=thr_now)  # thr0·(1 + λa) on slot thresholds",
                    "    subtract(x, thr_now, out=x)",
                    "else:",
                    "    subtract(x, thr, out=x)",
                ]
            else:
                body += ["subtract(x, thr, out=x)"]
        else:
            body += ["subtract(x, thr, out=x)"]
        if n_clip:
            body += [f"maximum(x_clip, 0.0, out=x_clip)  # the first {n_clip} terms are clipped"]
        if n_windows:
            # a few windows: plain Python comparisons beat ten tiny numpy calls
            body += window_prologue("wmin_list", "wmax_list")
            for i in range(n_windows):
                body += [
                    f"q = gathered.item({n_terms + i})",
                    f"v = gathered.item({n_terms + n_windows + i})",
                    f"if (q > wmax_now[{i}] and v > 0.0) or (q < wmin_now[{i}] and v < 0.0):",
                    f"    x[{window_columns_name(i)}] = 0.0",
                ]
        if n_slots and has_gain_slots:
            body += [
                "if residual is not None:  # gain0·(1 + λa) on slot gains",
                "    dot(gain_slots, res_aug, out=gain_now)",
                "    multiply(x, gain_now, out=x)",
            ]
        body += [
            "p_right = phase.item(0)",
            "p_left = phase.item(1)",
            "if not (0 <= p_right <= 4 and 0 <= p_left <= 4):",
            "    raise ValueError('phase values must be 0..4 (EarlyStance..Landing)')",
            "dot(x, gain_incidence_by_phase[p_right * 5 + p_left], out=u_row)",
            "maximum(u, out_lo, out=u)",
            "minimum(u, out_hi, out=u)",
            "return u",
        ]
        return body

    def set_params(self, ext: np.ndarray) -> None:
        """Thresholds, gain·incidence matrices and slot matrices from the extended value vector."""
        k, slot_of = self.shared.k, self.shared.slot_of
        self.thr[:] = ext[self.thr_idx]
        gain = ext[self.gain_idx]
        self.gain_incidence_by_phase[:] = self.incidence_by_phase * gain[None, :, None]
        self.thr_slots[:] = 0.0
        self.thr_slots[:, k] = self.thr
        for col in self.t_cols:
            self.thr_slots[col, slot_of[self.terms[col].threshold]] = self.thr[col]
        self.gain_slots[:] = 0.0
        self.gain_slots[:, k] = 1.0
        for col in self.g_cols:
            self.gain_slots[col, slot_of[self.terms[col].gain]] = 1.0
