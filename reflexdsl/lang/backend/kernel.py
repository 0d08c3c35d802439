"""The compiled reflex kernel: batched numpy, a sensor ring buffer, phase masks and residual slots.

    kernel = reflexdsl.compile(topo, dt=0.005, n_envs=1)
    u = kernel.step(sensors, phase, residual=None)        # (n_envs, n_muscles), clamped to the output range

Per step, with no Python loop over pathways: the sensors are written once into a ring buffer of
`history` samples per env; one `take` through a per-head index table gathers every delayed value;
thresholds are subtracted, the clipped terms are cut at 0, windows gate their terms, residual slots scale
their gains or thresholds, and a `dot` (one env: a gain·incidence matrix per phase pair) or one `matmul`
per leg (a batch: rows scaled by their group's phase activity) sums the terms onto the muscles.  Each
layout is one module holding its namespace and its generated source: single.py and batch.py.

The returned array is a buffer owned by the kernel and overwritten by the next `step`: copy it to keep it.
For n_envs > 1 it is the transposed view of a (muscles, n_envs) buffer, not C-contiguous.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from reflexdsl.lang.backend.batch import Batch
from reflexdsl.lang.backend.layout import Shared
from reflexdsl.lang.backend.plan import KernelPlan
from reflexdsl.lang.backend.single import SingleEnv


class NonFiniteInput(ValueError):
    """`Kernel.step` was given a non-finite residual action, or a non-finite sensor reading reached the output."""


def _checked(raw):
    """The NaN policy around a generated step function: reject, never pass through.

    - a residual action with a NaN or ±inf entry raises NonFiniteInput before anything is computed (the kernel's
      state is untouched);
    - a NaN in the excitations (from a NaN sensor reading, or ±inf meeting a zero or an opposite ±inf) raises
      NonFiniteInput; the bad reading is then in the sensor history, so `reset()` before stepping again.
      A ±inf reading that stays ±inf is clamped to the output range like any large value (the excitations are
      always finite); the walker never produces one (its health check ends the episode first).
    The checks are one `.sum()` of the output (and one of the action, when one is given): ≈1 µs each a step;
    valid outputs are unchanged.  An array-like action is converted here once, as the step function would.
    """
    isfinite, isnan, ndarray, asarray = math.isfinite, math.isnan, np.ndarray, np.asarray

    def step(sensors, phase, residual=None):
        if residual is not None:
            if type(residual) is not ndarray:
                residual = asarray(residual, dtype=float)
            if not isfinite(residual.sum()):
                raise NonFiniteInput("the residual action is not finite (NaN or ±inf)")
        u = raw(sensors, phase, residual)
        if isnan(u.sum()):
            raise NonFiniteInput("a non-finite sensor reading reached the excitations (NaN)")
        return u

    step.__doc__ = raw.__doc__
    step.__wrapped__ = raw
    return step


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
        self._build()
        self.params = self._params.copy()

    def _build(self) -> None:
        """The layout's namespace and step source; the source is exec'd once, with the namespace as globals."""
        plan = self.plan
        self._shared = Shared(plan, self.n_envs, self._slot_index, self.residual_names, self.residual_scale)
        self._fresh = self._shared.fresh
        self._state = self._shared.state
        if self.n_envs == 1:
            self._layout = SingleEnv(plan, self._shared, self.sensor_keys)
        else:
            self._layout = Batch(plan, self._shared, self.sensor_keys, self.n_envs)
        self.source = self._layout.source
        self._ns = self._layout.namespace
        code = compile(self.source, f"<reflexdsl kernel {plan.name}>", "exec")
        exec(code, self._ns)
        self.step = _checked(self._ns["step"])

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
        self._shared.set_windows(ext)
        self._layout.set_params(ext)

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
        """Replaced per instance by the generated step function (see `source`), wrapped in the NaN policy
        (`_checked`): a non-finite residual action, or a NaN reaching the excitations, raises NonFiniteInput."""
        raise NotImplementedError  # pragma: no cover

    def __repr__(self) -> str:
        return (f"Kernel({self.plan.name!r}, n_envs={self.n_envs}, dt={self.dt}, muscles={len(self.muscles)}, "
                f"params={len(self.param_names)}, terms={len(self.plan.terms)}, slots={self.residual_names})")
