"""The replica layout (per-env parameters): n_envs copies of the single-env kernel, stepped together.

Each env has its own parameter vector (gains, thresholds, window bounds: a CMA-ES population differs in all of
them), and each env's excitations are bit-identical to those of a one-env kernel (single.py) given that env's
parameters and inputs.  That fixes the arithmetic: every elementwise operation of single.py is done here on
(n_envs, ·) arrays, which numpy rounds element by element exactly as on one row; the sums whose rounding BLAS
decides (the gain·incidence `dot`, the slot-threshold `dot`) are the same BLAS call per env, on the same
(terms, muscles) matrices, in one Python loop.  The slot gains 1·λa + 1·1 need no loop: each product is exact,
so any summation gives round(1 + λa).  The batch layout (batch.py) folds thresholds into bias rows and sums by
matmul, faster for many envs but only equal to single.py within round-off.
"""

from __future__ import annotations

import numpy as np

from reflexdsl.lang.backend.layout import Shared, header, index_tables, residual_prologue, step_function
from reflexdsl.lang.backend.plan import N_PHASES, KernelPlan
from reflexdsl.lang.backend.single import incidence_by_phase, ordered_terms

SCALAR_KEYS = ("trunk_pitch", "trunk_pitch_rate")  # sensors given as (n_envs,), one channel each


class Replicas:
    def __init__(self, plan: KernelPlan, shared: Shared, sensor_keys: tuple[str, ...], n_envs: int):
        self.plan = plan
        self.shared = shared
        E, k, slot_of = n_envs, shared.k, shared.slot_of
        terms = ordered_terms(plan)
        self.terms = terms
        T, W, M, L, C = len(terms), len(plan.windows), len(plan.muscles), plan.history, plan.n_channels
        self.gain_idx = np.array([t.gain for t in terms], dtype=np.intp)
        self.thr_idx = np.array([t.threshold for t in terms], dtype=np.intp)
        self.wmin_idx, self.wmax_idx = shared.wmin_idx, shared.wmax_idx
        self.incidence_by_phase = incidence_by_phase(plan, terms)
        reads = [(t.delay_steps, t.channel) for t in terms]
        reads += [(w.delay_steps, w.pos_channel) for w in plan.windows]
        reads += [(w.delay_steps, w.vel_channel) for w in plan.windows]
        buf = np.zeros((E, L, C))  # buf[e] is env e's single-env ring buffer
        buf[:, :, plan.channels["one"][0]] = 1.0
        gathered = np.zeros((E, len(reads)))
        x = gathered[:, :T]
        self.thr = np.zeros((E, T))
        self.gain_incidence_by_phase = np.zeros((E, N_PHASES * N_PHASES, T, M))
        self.t_cols = [i for i, t in enumerate(terms) if t.threshold in slot_of]
        g_cols = [i for i, t in enumerate(terms) if t.gain in slot_of]
        self.thr_slots = np.zeros((E, T, k + 1))  # per env as in single.py: thr_now = thr_slots @ [λa, 1]
        res_aug = np.zeros((E, k + 1))
        res_aug[:, k] = 1.0
        self.wmin = np.zeros((E, W))
        self.wmax = np.zeros((E, W))
        u = np.zeros((E, M))
        state = shared.state
        fresh = shared.fresh

        def fill_fresh(h: int) -> None:
            buf[fresh] = buf[fresh, h][:, None, :]
            fresh[:] = False
            state[1] = 0

        def window_bounds(lam_a: np.ndarray):
            """Per-env window bounds with the slots' λ·a, each product as single.py's `window_bounds` takes it."""
            wmin_now, wmax_now = self.wmin.copy(), self.wmax.copy()
            for wi, w in enumerate(plan.windows):
                if w.pos_min in slot_of:
                    wmin_now[:, wi] = self.wmin[:, wi] * (1.0 + lam_a[:, slot_of[w.pos_min]])
                if w.pos_max in slot_of:
                    wmax_now[:, wi] = self.wmax[:, wi] * (1.0 + lam_a[:, slot_of[w.pos_max]])
            return wmin_now, wmax_now

        n_clip = sum(t.clip for t in terms)
        windowed = [i for i, t in enumerate(terms) if t.window >= 0]
        ns = dict(shared.namespace)
        ns.update({
            "fill_fresh": fill_fresh, "flat": buf.reshape(E, L * C), "index": index_tables(plan, reads),
            "gathered": gathered, "x": x, "x_clip": x[:, :n_clip], "thr": self.thr, "u": u,
            "wq": gathered[:, T:T + W], "wv": gathered[:, T + W:T + 2 * W], "wmin": self.wmin, "wmax": self.wmax,
            "window_bounds": window_bounds,
            "wcols": np.array(windowed, dtype=np.intp),
            "wmap": np.array([terms[i].window for i in windowed], dtype=np.intp),
            "res_aug": res_aug, "res_2d": res_aug[:, :k], "res": res_aug, "thr_now": np.zeros((E, T)),
            "g_cols": np.array(g_cols, dtype=np.intp),
            "g_slot": np.array([slot_of[terms[i].gain] for i in g_cols], dtype=np.intp),
            "codes": np.zeros(E, dtype=np.intp),
            # one env's operands of the per-env BLAS calls, as rows of the arrays above
            "env_rows": [(x[e], list(self.gain_incidence_by_phase[e]), u[e]) for e in range(E)],
            "where": np.where, "ring_rows": [buf[:, h, :] for h in range(L)], "one": np.ones((E, 1)),
        })
        ns["env_thr_rows"] = [(self.thr_slots[e], res_aug[e], ns["thr_now"][e]) for e in range(E)]
        self.namespace = ns
        self.source = header(plan, E, k) + step_function(self._body(
            sensor_keys, n_windows=W, n_slots=k, n_clip=n_clip, has_thr_slots=bool(self.t_cols),
            has_gain_slots=bool(g_cols)))

    @staticmethod
    def _body(sensor_keys, *, n_windows: int, n_slots: int, n_clip: int, has_thr_slots: bool,
              has_gain_slots: bool) -> list[str]:
        body: list[str] = [
            "h = state[0] + 1",
            "if h == history:",
            "    h = 0",
            "state[0] = h",
        ]
        # the channels are the sensor keys in order, then `one` (lower.py): one concatenate writes the ring row
        parts = [f'sensors["{key}"].reshape(n_envs, 1)' if key in SCALAR_KEYS else f'sensors["{key}"]'
                 for key in sensor_keys]
        body += [
            f"concatenate(({', '.join(parts + ['one'])},), axis=1, out=ring_rows[h])",
            "if state[1]:  # envs reset since the last step: fill their history with this sample",
            "    fill_fresh(h)",
            "take(flat, index[h], axis=1, out=gathered, mode='clip')  # every env's delayed values, (n_envs, reads)",
        ]
        if n_slots:
            body += residual_prologue("multiply(residual, residual_scale, out=res_2d)  # res_aug = [λ·a..., 1]")
            if has_thr_slots:
                body += [
                    "    for slots_e, res_e, thr_e in env_thr_rows:  # thr0·(1 + λa): single.py's dot, env by env",
                    "        dot(slots_e, res_e, out=thr_e)",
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
            body += [
                "# windows (ConditionalMuscleReflex): outside [min, max] and moving further out -> only the constant",
                "if residual is not None and w_slots:",
                "    wmin_now, wmax_now = window_bounds(res)",
                "else:",
                "    wmin_now, wmax_now = wmin, wmax",
                "closed = ((wq > wmax_now) & (wv > 0.0)) | ((wq < wmin_now) & (wv < 0.0))  # (n_envs, windows)",
                "x[:, wcols] = where(closed[:, wmap], 0.0, x[:, wcols])",
            ]
        if n_slots and has_gain_slots:
            body += [
                "if residual is not None:  # gain0·(1 + λa) on slot gains",
                "    x[:, g_cols] *= 1.0 + res_2d[:, g_slot]",
            ]
        body += [
            "if minimum.reduce(phase, axis=None) < 0 or maximum.reduce(phase, axis=None) > 4:",
            "    raise ValueError('phase values must be 0..4 (EarlyStance..Landing)')",
            "multiply(phase[:, 0], 5, out=codes)",
            "add(codes, phase[:, 1], out=codes)",
            "for (x_e, gains_e, u_e), code in zip(env_rows, codes.tolist()):  # single.py's dot, env by env",
            "    dot(x_e, gains_e[code], out=u_e)",
            "maximum(u, out_lo, out=u)",
            "minimum(u, out_hi, out=u)",
            "return u",
        ]
        return body

    def set_params(self, ext: np.ndarray, env: int) -> None:
        """One env's thresholds, gain·incidence matrices, slot matrix and window bounds from its extended
        value vector, computed as single.py's `set_params` and `Shared.set_windows` compute them."""
        k, slot_of = self.shared.k, self.shared.slot_of
        thr = self.thr[env]
        thr[:] = ext[self.thr_idx]
        gain = ext[self.gain_idx]
        self.gain_incidence_by_phase[env] = self.incidence_by_phase * gain[None, :, None]
        slots = self.thr_slots[env]
        slots[:] = 0.0
        slots[:, k] = thr
        for col in self.t_cols:
            slots[col, slot_of[self.terms[col].threshold]] = thr[col]
        self.wmin[env] = ext[self.wmin_idx]
        self.wmax[env] = ext[self.wmax_idx]
