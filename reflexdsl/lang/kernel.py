"""The compiled reflex kernel: batched numpy, a sensor ring buffer, phase masks and residual slots.

    kernel = reflexdsl.compile(topo, dt=0.005, n_envs=1)
    u = kernel.step(sensors, phase, residual=None)        # (n_envs, n_muscles), clamped to the output range

Per step, with no Python loop over pathways: the sensors are written once into a ring buffer of
`history` samples per env; one `take` through a per-head index table gathers every term's delayed value;
thresholds are subtracted, the clipped terms (a prefix) are cut at 0, windows gate their terms, residual
slots scale their gains or thresholds, and one `dot`/`matmul` with the gain·incidence matrix (per phase
pair for one env, times a gathered phase mask for a batch) sums the terms onto the muscles.

The returned array is a buffer owned by the kernel and overwritten by the next `step`: copy it to keep it.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from reflexdsl.lang.codegen import step_source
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
    def _build_namespace(self) -> None:
        plan, E = self.plan, self.n_envs
        T, W, M, L, C = len(plan.terms), len(plan.windows), len(plan.muscles), plan.history, plan.n_channels
        batch = E > 1
        terms = plan.terms
        self._gain_idx = np.array([t.gain for t in terms], dtype=np.intp)
        self._thr_idx = np.array([t.threshold for t in terms], dtype=np.intp)
        self._wmin_idx = np.array([w.pos_min for w in plan.windows], dtype=np.intp)
        self._wmax_idx = np.array([w.pos_max for w in plan.windows], dtype=np.intp)
        incidence = np.zeros((T, M))
        for i, t in enumerate(terms):
            incidence[i, t.target] = 1.0
        self._incidence = incidence
        # phase_mask[pr * 5 + pl, term]: the term's group is active in its leg's phase
        phase_mask = np.zeros((N_PHASES * N_PHASES, T))
        for pr in range(N_PHASES):
            for pl in range(N_PHASES):
                for i, t in enumerate(terms):
                    leg_phase = pr if t.leg == 0 else pl
                    phase_mask[pr * N_PHASES + pl, i] = float(plan.group_phases[t.group, leg_phase])
        self._phase_mask = phase_mask
        # index[h]: flat positions (within one env's L×C history) of every term's, then every window's
        # position and velocity, delayed value when the newest sample sits at head h
        reads = [(t.delay_steps, t.channel) for t in terms]
        reads += [(w.delay_steps, w.pos_channel) for w in plan.windows]
        reads += [(w.delay_steps, w.vel_channel) for w in plan.windows]
        index = np.zeros((L, len(reads)), dtype=np.intp)
        for h in range(L):
            for j, (d, c) in enumerate(reads):
                index[h, j] = ((h - d) % L) * C + c
        buf = np.zeros((E, L, C))
        buf[:, :, plan.channels["one"][0]] = 1.0
        gathered = np.zeros((E, len(reads))) if batch else np.zeros(len(reads))
        x = gathered[..., :T]
        self._thr = np.zeros(T)
        self._gain_incidence = np.zeros((T, M))
        self._gain_incidence_by_phase = np.zeros((N_PHASES * N_PHASES, T, M))
        self._wmin = np.zeros(W)
        self._wmax = np.zeros(W)
        u = np.zeros((E, M))
        self._fresh = np.ones(E, dtype=bool)
        state = [L - 1, 1]  # [head, any env reset since the last step]
        self._state = state
        self._buf = buf

        def fill_fresh(h: int) -> None:
            fresh = self._fresh
            buf[fresh] = buf[fresh, h][:, None, :]
            fresh[:] = False
            state[1] = 0

        wcols = np.array([i for i, t in enumerate(terms) if t.window >= 0], dtype=np.intp)
        wmap = np.array([t.window for t in terms if t.window >= 0], dtype=np.intp)
        slot_of = {int(p): k for k, p in enumerate(self._slot_index)}
        g_cols = [i for i, t in enumerate(terms) if t.gain in slot_of]
        t_cols = [i for i, t in enumerate(terms) if t.threshold in slot_of]
        g_slot = np.array([slot_of[terms[i].gain] for i in g_cols], dtype=np.intp)
        t_slot = np.array([slot_of[terms[i].threshold] for i in t_cols], dtype=np.intp)
        wmin_slots = [(wi, slot_of[w.pos_min]) for wi, w in enumerate(plan.windows) if w.pos_min in slot_of]
        wmax_slots = [(wi, slot_of[w.pos_max]) for wi, w in enumerate(plan.windows) if w.pos_max in slot_of]
        k = len(self._slot_index)
        lam = self.residual_scale
        res_shape = (E, k) if batch else (k,)

        def residual_factors(residual) -> np.ndarray:
            a = np.asarray(residual, dtype=float)
            if a.size != E * k:
                raise ValueError(f"residual must have shape ({E}, {k}) (slots {', '.join(self.residual_names)}), "
                                 f"not {a.shape}")
            a = np.clip(a.reshape(res_shape), -1.0, 1.0)
            a *= lam
            return a

        def window_bounds(res: np.ndarray):
            wmin_now = np.broadcast_to(self._wmin, (E, W) if batch else (W,)).copy()
            wmax_now = np.broadcast_to(self._wmax, (E, W) if batch else (W,)).copy()
            for wi, s in wmin_slots:
                wmin_now[..., wi] = self._wmin[wi] * (1.0 + res[..., s])
            for wi, s in wmax_slots:
                wmax_now[..., wi] = self._wmax[wi] * (1.0 + res[..., s])
            return wmin_now, wmax_now

        bshape = (E, W) if batch else (W,)
        ns = {
            "concatenate": np.concatenate, "take": np.take, "subtract": np.subtract, "maximum": np.maximum,
            "minimum": np.minimum, "multiply": np.multiply, "add": np.add, "matmul": np.matmul, "dot": np.dot,
            "greater": np.greater, "less": np.less, "logical_and": np.logical_and,
            "logical_or": np.logical_or, "logical_not": np.logical_not,
            "n_envs": E, "history": L, "state": state, "fill_fresh": fill_fresh,
            "one": np.ones((E, 1)) if batch else np.ones(1),
            "buf": buf, "flat": buf.reshape(E, L * C) if batch else buf.reshape(L * C),
            "rows": [buf[0, h] for h in range(L)], "index": [index[h] for h in range(L)],
            "gathered": gathered, "x": x, "x_clipped": x[..., :plan.n_clipped], "thr": self._thr,
            "gain_incidence": self._gain_incidence, "gain_incidence_by_phase": list(self._gain_incidence_by_phase),
            "phase_mask": phase_mask, "codes": np.zeros(E, dtype=np.intp), "mask": np.zeros((E, T)),
            "u": u, "u_row": u[0], "out_lo": plan.output[0], "out_hi": plan.output[1],
            "wq": gathered[..., T:T + W], "wv": gathered[..., T + W:T + 2 * W], "wmin": self._wmin,
            "wmax": self._wmax, "b_out": np.zeros(bshape, dtype=bool), "b_dir": np.zeros(bshape, dtype=bool),
            "b_low": np.zeros(bshape, dtype=bool), "wcols": wcols, "wmap": wmap,
            "residual_factors": residual_factors, "window_bounds": window_bounds,
            "w_slots": bool(wmin_slots or wmax_slots),
            "g_cols": np.array(g_cols, dtype=np.intp), "g_slot": g_slot, "g_cols_n": len(g_cols),
            "t_cols": np.array(t_cols, dtype=np.intp), "t_slot": t_slot, "t_cols_n": len(t_cols),
        }
        self.source = step_source(plan, batch)
        code = compile(self.source, f"<reflexdsl kernel {plan.name}>", "exec")
        exec(code, ns)
        self._ns = ns
        self.step = ns["step"]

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
        with np.errstate(invalid="ignore"):
            self._thr[:] = ext[self._thr_idx]
            gain = ext[self._gain_idx]
            self._gain_incidence[:] = self._incidence * gain[:, None]
            self._gain_incidence_by_phase[:] = self._gain_incidence[None, :, :] * self._phase_mask[:, :, None]
        self._wmin[:] = ext[self._wmin_idx]
        self._wmax[:] = ext[self._wmax_idx]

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
