"""The compiled reflex kernel: batched numpy, a sensor ring buffer, phase masks and residual slots.

    kernel = reflexdsl.compile(topo, dt=0.005, n_envs=1)
    u = kernel.step(sensors, phase, residual=None)        # (n_envs, n_muscles), clamped to the output range

Per step, with no Python loop over pathways: the sensors are written once into a ring buffer of
`history` samples per env; one `take` through a per-head index table gathers every delayed value;
thresholds are subtracted, the clipped terms are cut at 0, windows gate their terms, residual slots scale
their gains or thresholds, and a `dot` (one env: a gain·incidence matrix per phase pair) or one `matmul`
per leg (a batch: rows scaled by their group's phase activity) sums the terms onto the muscles.  See
codegen.py for the two layouts.

The returned array is a buffer owned by the kernel and overwritten by the next `step`: copy it to keep it.
For n_envs > 1 it is the transposed view of a (muscles, n_envs) buffer, not C-contiguous.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from reflexdsl.lang.codegen import BlockCode, step_source
from reflexdsl.lang.lower import N_PHASES, KernelPlan


class Kernel:
    def __init__(self, plan: KernelPlan, n_envs: int = 1):
        if int(n_envs) != n_envs or n_envs < 1:
            raise ValueError(f"n_envs must be a positive integer, not {n_envs!r}")
        self.plan = plan
        self.n_envs = int(n_envs)
        self.dt = plan.dt
        self.muscles = plan.muscles
        self.dofs = plan.dofs
        self.legs = plan.legs
        self.param_names = plan.table.names
        specs = plan.table.specs
        self.param_lower = np.array([s.lower for s in specs], dtype=float)
        self.param_upper = np.array([s.upper for s in specs], dtype=float)
        self.param_std = np.array([s.std for s in specs], dtype=float)
        self.residual_names = plan.residual_names
        self.residual_params = plan.residual_params
        self.residual_scale = plan.residual_scale
        self.sensor_keys = tuple(k for k in plan.channels if k != "one")
        self.diagnostics = list(plan.diagnostics)
        self._slot_index = np.array([plan.table.index[p] for p in plan.residual_params], dtype=np.intp)
        self._params = np.array([s.value for s in specs], dtype=float)
        self._build_namespace()
        self.params = self._params.copy()

    # ---- construction -------------------------------------------------------------------------------
    def _common(self):
        plan = self.plan
        k = len(self._slot_index)
        slot_of = {int(p): i for i, p in enumerate(self._slot_index)}
        wmin_slots = [(wi, slot_of[w.pos_min]) for wi, w in enumerate(plan.windows) if w.pos_min in slot_of]
        wmax_slots = [(wi, slot_of[w.pos_max]) for wi, w in enumerate(plan.windows) if w.pos_max in slot_of]
        self._wmin_idx = np.array([w.pos_min for w in plan.windows], dtype=np.intp)
        self._wmax_idx = np.array([w.pos_max for w in plan.windows], dtype=np.intp)
        W = len(plan.windows)
        single = self.n_envs == 1
        self._wmin_list: list[float] = [0.0] * W  # the same as Python floats (one env's window test)
        self._wmax_list: list[float] = [0.0] * W
        self._wmin = np.zeros(W) if single else np.zeros((W, 1))
        self._wmax = np.zeros(W) if single else np.zeros((W, 1))
        residual_shape = (1, k) if single else (self.n_envs, k)
        self._fresh = np.ones(self.n_envs, dtype=bool)
        self._state = [plan.history - 1, 1]  # [head, any env reset since the last step]

        def fix_residual_shape(residual):
            """One env also takes a flat (k,) action; anything else of the wrong shape is an error."""
            if single and residual.shape == (k,):
                return residual.reshape(1, k)
            raise ValueError(f"residual must have shape {residual_shape} (slots {', '.join(self.residual_names)}), "
                             f"not {np.shape(residual)}")

        def window_bounds(lam_a: np.ndarray):
            """Per-env window bounds when slots modulate them (λ·a given per slot)."""
            shape = (W,) if single else (W, self.n_envs)
            wmin_now = np.array(np.broadcast_to(self._wmin, shape))
            wmax_now = np.array(np.broadcast_to(self._wmax, shape))
            for wi, s in wmin_slots:
                wmin_now[wi] = self._wmin[wi] * (1.0 + lam_a[s])
            for wi, s in wmax_slots:
                wmax_now[wi] = self._wmax[wi] * (1.0 + lam_a[s])
            return wmin_now, wmax_now

        bshape = (W,) if single else (W, self.n_envs)
        ns = {
            "concatenate": np.concatenate, "take": np.take, "subtract": np.subtract, "maximum": np.maximum,
            "minimum": np.minimum, "multiply": np.multiply, "add": np.add, "matmul": np.matmul, "dot": np.dot,
            "greater": np.greater, "less": np.less, "logical_and": np.logical_and, "copyto": np.copyto,
            "logical_or": np.logical_or, "logical_not": np.logical_not, "ndarray": np.ndarray,
            "asarray": np.asarray,
            "n_envs": self.n_envs, "history": plan.history, "state": self._state,
            "out_lo": plan.output[0], "out_hi": plan.output[1], "wmin": self._wmin, "wmax": self._wmax,
            "b_out": np.zeros(bshape, dtype=bool), "b_dir": np.zeros(bshape, dtype=bool),
            "b_low": np.zeros(bshape, dtype=bool), "window_bounds": window_bounds,
            "w_slots": bool(wmin_slots or wmax_slots), "residual_shape": residual_shape,
            "fix_residual_shape": fix_residual_shape, "residual_scale": self.residual_scale,
        }
        return ns, slot_of, k

    def _index_tables(self, reads: list[tuple[int, int]]) -> list[np.ndarray]:
        """index[h]: positions, in one env's history flattened as (L, C), of each read (delay, channel)
        when the newest sample sits at head h."""
        L, C = self.plan.history, self.plan.n_channels
        index = np.zeros((L, len(reads)), dtype=np.intp)
        for h in range(L):
            for j, (d, c) in enumerate(reads):
                index[h, j] = ((h - d) % L) * C + c
        return [index[h] for h in range(L)]

    def _build_namespace(self) -> None:
        if self.n_envs == 1:
            self._build_single()
        else:
            self._build_batch()
        code = compile(self.source, f"<reflexdsl kernel {self.plan.name}>", "exec")
        exec(code, self._ns)
        self.step = self._ns["step"]

    def _build_single(self) -> None:
        plan = self.plan
        ns, slot_of, k = self._common()
        order = sorted(range(len(plan.terms)), key=lambda i: (not plan.terms[i].clip, i))
        terms = [plan.terms[i] for i in order]
        self._terms = terms
        T, W, M, L, C = len(terms), len(plan.windows), len(plan.muscles), plan.history, plan.n_channels
        self._gain_idx = np.array([t.gain for t in terms], dtype=np.intp)
        self._thr_idx = np.array([t.threshold for t in terms], dtype=np.intp)
        incidence = np.zeros((T, M))
        for i, t in enumerate(terms):
            incidence[i, t.target] = 1.0
        # phase_mask[pr * 5 + pl, term]: the term's group is active in its leg's phase
        phase_mask = np.zeros((N_PHASES * N_PHASES, T))
        for pr in range(N_PHASES):
            for pl in range(N_PHASES):
                for i, t in enumerate(terms):
                    phase_mask[pr * N_PHASES + pl, i] = float(plan.group_phases[t.group, pr if t.leg == 0 else pl])
        self._incidence_by_phase = incidence[None, :, :] * phase_mask[:, :, None]
        reads = [(t.delay_steps, t.channel) for t in terms]
        reads += [(w.delay_steps, w.pos_channel) for w in plan.windows]
        reads += [(w.delay_steps, w.vel_channel) for w in plan.windows]
        buf = np.zeros((L, C))
        buf[:, plan.channels["one"][0]] = 1.0
        self._buf = buf
        gathered = np.zeros(len(reads))
        x = gathered[:T]
        self._thr = np.zeros(T)
        self._gain_incidence_by_phase = np.zeros((N_PHASES * N_PHASES, T, M))
        self._t_cols = [i for i, t in enumerate(terms) if t.threshold in slot_of]
        self._g_cols = [i for i, t in enumerate(terms) if t.gain in slot_of]
        self._thr_slots = np.zeros((T, k + 1))  # thr_now = thr_slots @ [λa, 1]
        self._gain_slots = np.zeros((T, k + 1))  # gain factor = gain_slots @ [λa, 1]
        res_aug = np.zeros(k + 1)
        res_aug[k] = 1.0
        u = np.zeros((1, M))
        state = self._state

        def fill_fresh(h: int) -> None:
            buf[:] = buf[h]
            self._fresh[:] = False
            state[1] = 0

        n_clip = sum(t.clip for t in terms)
        ns.update({
            "fill_fresh": fill_fresh, "flat": buf.reshape(L * C), "index": self._index_tables(reads),
            "gathered": gathered, "x": x, "x_clip": x[:n_clip], "thr": self._thr, "u": u, "u_row": u[0],
            "wq": gathered[T:T + W], "wv": gathered[T + W:T + 2 * W],
            "wcols": np.array([i for i, t in enumerate(terms) if t.window >= 0], dtype=np.intp),
            "wmap": np.array([t.window for t in terms if t.window >= 0], dtype=np.intp),
            "gain_incidence_by_phase": list(self._gain_incidence_by_phase),
            "wmin_list": self._wmin_list, "wmax_list": self._wmax_list,
            "res_aug": res_aug, "res_2d": res_aug[:k].reshape(1, k), "res": res_aug,
            "thr_slots": self._thr_slots, "gain_slots": self._gain_slots,
            "thr_now": np.zeros(T), "gain_now": np.zeros(T),
        })
        for key in self.sensor_keys:
            off, width = plan.channels[key]
            ns[f"push_{key}"] = [buf[h, off:off + width] for h in range(L)]
        for wi in range(W):
            ns[f"wcols_{wi}"] = np.array([i for i, t in enumerate(terms) if t.window == wi], dtype=np.intp)
        self._ns = ns
        self.source = step_source(
            name=plan.name, n_envs=1, n_terms=T, n_windows=W, n_slots=k, history=L, dt=plan.dt,
            sensor_keys=list(self.sensor_keys), n_clip=n_clip, has_thr_slots=bool(self._t_cols),
            has_gain_slots=bool(self._g_cols))

    def _build_batch(self) -> None:
        """Rows, not terms: a block is one (leg, group).  Terms that need their threshold at run time
        (clipped, windowed, named by a slot) get a row each; the other terms of a block that read the same
        (channel, delay) share one row, their thresholds folded with the constants into the block's bias
        row (a row of ones).  Each block's rows are scaled by the block's phase activity, then one matmul
        per leg sums them onto its muscles."""
        plan, E = self.plan, self.n_envs
        ns, slot_of, k = self._common()
        legs = len(plan.legs)
        P = len(plan.muscles) // legs  # muscles per leg; muscles are leg-major
        one = plan.channels["one"][0]

        def category(t) -> int:  # 0 clipped, 1 threshold at run time, 2 shared row
            if t.clip:
                return 0
            if t.window >= 0 or t.gain in slot_of or t.threshold in slot_of:
                return 1
            return 2

        # rows: (delay, channel, [terms], explicit); blocks: leg-major so each leg's rows are contiguous
        rows: list[tuple[int, int, list, bool]] = []
        blocks: list[dict] = []
        for li in range(legs):
            for gi in range(len(plan.groups)):
                terms = sorted((t for t in plan.terms if t.leg == li and t.group == gi),
                               key=lambda t: (category(t), plan.terms.index(t)))
                if not terms:
                    continue
                start = len(rows)
                shared: dict[tuple[int, int], int] = {}
                for t in terms:
                    if category(t) < 2:
                        rows.append((t.delay_steps, t.channel, [t], True))
                    elif t.channel == one:
                        continue  # constants go on the bias row
                    elif (t.delay_steps, t.channel) in shared:
                        rows[shared[(t.delay_steps, t.channel)]][2].append(t)
                    else:
                        shared[(t.delay_steps, t.channel)] = len(rows)
                        rows.append((t.delay_steps, t.channel, [t], False))
                bias = len(rows)
                rows.append((0, one, [t for t in terms if category(t) == 2 and t.channel == one], False))
                blocks.append({"leg": li, "group": gi, "start": start, "stop": bias + 1,
                               "n_explicit": sum(category(t) < 2 for t in terms),
                               "n_clip": sum(category(t) == 0 for t in terms)})
        R, W = len(rows), len(plan.windows)
        self._rows = rows
        self._bias_rows = {b["stop"] - 1 for b in blocks}
        reads = [(d, c) for d, c, _terms, _e in rows]
        reads += [(w.delay_steps, w.pos_channel) for w in plan.windows]
        reads += [(w.delay_steps, w.vel_channel) for w in plan.windows]
        if not reads:  # a topology without pathways: keep the arrays non-empty (numpy's take needs a row)
            reads = [(0, one)]
        L, C, M = plan.history, plan.n_channels, len(plan.muscles)
        buf = np.zeros((L, C, E))  # env innermost: every gather and update is a row operation
        buf[:, one, :] = 1.0
        self._buf = buf
        gathered = np.zeros((len(reads), E))
        explicit_rows = [r for r, row in enumerate(rows) if row[3]]
        self._thr_rows = np.zeros(R)  # thresholds of explicit rows (0 elsewhere)
        self._thr_idx = np.array([rows[r][2][0].threshold if rows[r][3] else -1 for r in range(R)], dtype=np.intp)
        u_t = np.zeros((M, E))  # muscles × envs; step returns its transpose, a view
        state = self._state

        def fill_fresh(h: int) -> None:
            fresh = self._fresh
            buf[:, :, fresh] = buf[h][:, fresh][None, :, :]
            fresh[:] = False
            state[1] = 0

        active_by_code = np.zeros((len(blocks), N_PHASES * N_PHASES))
        active = np.zeros((len(blocks), E))
        codes: list[BlockCode] = []
        for bi, b in enumerate(blocks):
            for pr in range(N_PHASES):
                for pl in range(N_PHASES):
                    active_by_code[bi, pr * N_PHASES + pl] = float(
                        plan.group_phases[b["group"], pr if b["leg"] == 0 else pl])
            a = b["start"]
            codes.append(BlockCode(rows=(a, b["stop"]), n_explicit=b["n_explicit"], n_clip=b["n_clip"],
                                   always_active=bool(plan.group_phases[b["group"]].all())))
            ns.update({f"xa_{bi}": gathered[a:b["stop"]], f"xe_{bi}": gathered[a:a + b["n_explicit"]],
                       f"thr_{bi}": self._thr_rows[a:a + b["n_explicit"], None],
                       f"xc_{bi}": gathered[a:a + b["n_clip"]], f"active_{bi}": active[bi]})
        # one gain matrix per leg over that leg's rows; u[:, leg] = rows.T @ gains.T
        self._leg_gains = []
        leg_code = []
        for li in range(legs):
            mine = [b for b in blocks if b["leg"] == li]
            if not mine:
                continue
            lo, hi = mine[0]["start"], mine[-1]["stop"]
            gains = np.zeros((P, hi - lo))  # (muscles, rows): matmul(gains, rows) → (muscles, n_envs)
            self._leg_gains.append((gains, lo, hi, li))
            ns[f"leg_rows_{li}"] = gathered[lo:hi]
            ns[f"leg_gains_{li}"] = gains
            ns[f"u_leg_{li}"] = u_t[li * P:(li + 1) * P]
            leg_code.append(li)
        slot_rows_t = [r for r in explicit_rows if rows[r][2][0].threshold in slot_of]
        slot_rows_g = [r for r in explicit_rows if rows[r][2][0].gain in slot_of]
        windowed = [r for r in explicit_rows if rows[r][2][0].window >= 0]
        ns.update({
            "fill_fresh": fill_fresh, "flat": buf.reshape(L * C, E), "index": self._index_tables(reads),
            "rows": [buf[h] for h in range(L)], "one": np.ones((1, E)), "gathered": gathered,
            "codes": np.zeros(E, dtype=np.intp), "block_active_by_code": active_by_code, "active": active,
            "u_t": u_t, "u": u_t.T, "res": np.zeros((k, E)), "thr_rows": self._thr_rows[:, None],
            "t_rows": np.array(slot_rows_t, dtype=np.intp),
            "t_slot": np.array([slot_of[rows[r][2][0].threshold] for r in slot_rows_t], dtype=np.intp),
            "g_rows": np.array(slot_rows_g, dtype=np.intp),
            "g_slot": np.array([slot_of[rows[r][2][0].gain] for r in slot_rows_g], dtype=np.intp),
            "wq": gathered[R:R + W], "wv": gathered[R + W:R + 2 * W],
            "wcols": np.array(windowed, dtype=np.intp),
            "wmap": np.array([rows[r][2][0].window for r in windowed], dtype=np.intp),
        })
        self._ns = ns
        self.source = step_source(
            name=plan.name, n_envs=E, n_terms=len(plan.terms), n_windows=W, n_slots=k, history=L, dt=plan.dt,
            sensor_keys=list(self.sensor_keys), blocks=codes, legs=leg_code, n_rows=R,
            has_thr_slots=bool(slot_rows_t), has_gain_slots=bool(slot_rows_g))

    # ---- parameters ---------------------------------------------------------------------------------
    @property
    def params(self) -> np.ndarray:
        """The parameter vector (read-only view; assign a whole new vector to change it)."""
        view = self._params.view()
        view.flags.writeable = False
        return view

    @params.setter
    def params(self, values) -> None:
        v = np.asarray(values, dtype=float)
        if v.shape != self._params.shape:
            raise ValueError(f"params must have shape {self._params.shape}, not {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError("params must be finite numbers")
        self._params[:] = v
        ext = self.plan.extended(self._params)
        self._wmin[:] = ext[self._wmin_idx].reshape(self._wmin.shape)
        self._wmax[:] = ext[self._wmax_idx].reshape(self._wmax.shape)
        self._wmin_list[:] = [float(v) for v in ext[self._wmin_idx]]
        self._wmax_list[:] = [float(v) for v in ext[self._wmax_idx]]
        if self.n_envs == 1:
            self._set_single(ext)
        else:
            self._set_batch(ext)

    def _set_single(self, ext: np.ndarray) -> None:
        self._thr[:] = ext[self._thr_idx]
        gain = ext[self._gain_idx]
        self._gain_incidence_by_phase[:] = self._incidence_by_phase * gain[None, :, None]
        k = len(self._slot_index)
        slot_of = {int(p): i for i, p in enumerate(self._slot_index)}
        self._thr_slots[:] = 0.0
        self._thr_slots[:, k] = self._thr
        for col in self._t_cols:
            self._thr_slots[col, slot_of[self._terms[col].threshold]] = self._thr[col]
        self._gain_slots[:] = 0.0
        self._gain_slots[:, k] = 1.0
        for col in self._g_cols:
            self._gain_slots[col, slot_of[self._terms[col].gain]] = 1.0

    def _set_batch(self, ext: np.ndarray) -> None:
        explicit = self._thr_idx >= 0
        self._thr_rows[explicit] = ext[self._thr_idx[explicit]]
        for gains, lo, hi, li in self._leg_gains:
            per_leg = gains.shape[0]
            gains[:] = 0.0
            for r in range(lo, hi):
                _d, _c, terms, is_explicit = self._rows[r]
                for t in terms:
                    local = t.target - li * per_leg
                    g = ext[t.gain]
                    gains[local, r - lo] += g  # on the bias row: the constants
                    if not is_explicit and t.kind != "const":
                        # a shared row carries the raw sensor value: its threshold goes on the bias row
                        gains[local, self._bias_row_of(r) - lo] -= g * ext[t.threshold]

    def _bias_row_of(self, r: int) -> int:
        return min(b for b in self._bias_rows if b >= r)

    def param_index(self, name: str) -> int:
        """Index in `params` of a parameter named canonically, readably or by its SCONE label."""
        return self.plan.table.resolve(name)

    def set_param(self, name: str, value: float) -> None:
        p = self._params.copy()
        p[self.param_index(name)] = value
        self.params = p

    @property
    def residual_nominal(self) -> np.ndarray:
        return self._params[self._slot_index].copy()

    @property
    def gait(self) -> dict[str, float]:
        """Gait state machine settings, current values (tunable ones follow `params`)."""
        out: dict[str, float] = {}
        for name, (kind, v) in self.plan.gait.items():
            if kind == "param":
                out[name] = float(self._params[int(v)])
            elif kind == "value":
                out[name] = float(v)
        for name, (kind, v) in self.plan.gait.items():
            if kind == "follows":
                out[name] = out[str(v)]
        return out

    # ---- state --------------------------------------------------------------------------------------
    def reset(self, mask=None) -> None:
        """Forget the sensor history of every env, or of those where the bool `mask` (n_envs,) is True.
        The next step fills a reset env's whole history with its first sample."""
        if mask is None:
            self._fresh[:] = True
        else:
            m = np.asarray(mask, dtype=bool).reshape(-1)
            if m.shape != (self.n_envs,):
                raise ValueError(f"mask must have shape ({self.n_envs},), not {m.shape}")
            self._fresh |= m
        self._state[1] = int(self._fresh.any())

    def step(self, sensors: Mapping[str, np.ndarray], phase: np.ndarray, residual=None) -> np.ndarray:  # noqa: D401
        """Replaced per instance by the generated step function (see `source`)."""
        raise NotImplementedError  # pragma: no cover

    def __repr__(self) -> str:
        return (f"Kernel({self.plan.name!r}, n_envs={self.n_envs}, dt={self.dt}, muscles={len(self.muscles)}, "
                f"params={len(self.param_names)}, terms={len(self.plan.terms)}, slots={self.residual_names})")
