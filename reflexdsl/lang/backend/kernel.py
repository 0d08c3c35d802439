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

    kernel = reflexdsl.compile(topo, dt=0.005, n_envs=16, per_env_params=True)
    kernel.set_params(vectors)                             # (n_envs, n_params): one parameter vector per env

With `per_env_params` every env has its own parameters (replicas.py): each env's excitations are then
bit-identical to a one-env kernel's with that env's parameters, which the batched walker relies on.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from reflexdsl.lang.backend.batch import Batch
from reflexdsl.lang.backend.layout import Shared
from reflexdsl.lang.backend.plan import KernelPlan
from reflexdsl.lang.backend.replicas import Replicas
from reflexdsl.lang.backend.single import SingleEnv


class NonFiniteInput(ValueError):
    """`Kernel.step` was given a non-finite residual action, or a non-finite sensor reading reached the output."""


NONFINITE_RESIDUAL = "the residual action is not finite (NaN or ±inf)"
NONFINITE_OUTPUT = "a non-finite sensor reading reached the excitations (NaN)"


def _checked(raw, explain=None):
    """The NaN policy around a generated step function: reject, never pass through.

    - a residual action with a NaN or ±inf entry raises NonFiniteInput before anything is computed (the kernel's
      state is untouched);
    - a NaN in the excitations (from a NaN sensor reading, or ±inf meeting a zero or an opposite ±inf) raises
      NonFiniteInput; the bad reading is then in the sensor history, so `reset()` before stepping again.
      A ±inf reading that stays ±inf is clamped to the output range like any large value (the excitations are
      always finite); the walker never produces one (its health check ends the episode first).
    The checks are one `.sum()` of the output (and one of the action, when one is given): ≈1 µs each a step;
    valid outputs are unchanged.  An array-like action is converted here once, as the step function would.
    Inputs of the wrong kind (a list for `phase`, a sensor missing) fail inside the generated code; `explain`
    (sensors, phase) then names the mistake, raised as a TypeError instead of the AttributeError or KeyError
    the generated code met (checked only on that failure: a valid step costs nothing more).
    """
    isfinite, isnan, ndarray, asarray = math.isfinite, math.isnan, np.ndarray, np.asarray

    def step(sensors, phase, residual=None):
        if residual is not None:
            if type(residual) is not ndarray:
                residual = asarray(residual, dtype=float)
            if not isfinite(residual.sum()):
                raise NonFiniteInput(NONFINITE_RESIDUAL)
        try:
            u = raw(sensors, phase, residual)
        except (AttributeError, KeyError, TypeError, IndexError):
            problem = explain(sensors, phase) if explain is not None else None
            if problem is None:
                raise
            raise TypeError(problem) from None
        if isnan(u.sum()):
            raise NonFiniteInput(NONFINITE_OUTPUT)
        return u

    step.__doc__ = raw.__doc__
    step.__wrapped__ = raw
    return step


class Kernel:
    def __init__(self, plan: KernelPlan, n_envs: int = 1, per_env_params: bool = False):
        self.model: str | None = None  # the topology's body (`model NAME` or a body file), set by compile
        if int(n_envs) != n_envs or n_envs < 1:
            raise ValueError(f"n_envs must be a positive integer, not {n_envs!r}")
        self.plan = plan
        self.n_envs = int(n_envs)
        self.per_env_params = bool(per_env_params)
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
        nominal = np.array([s.value for s in specs], dtype=float)
        self._params = np.tile(nominal, (self.n_envs, 1)) if self.per_env_params else nominal
        self._build()
        self.set_params(nominal)

    def _build(self) -> None:
        """The layout's namespace and step source; the source is exec'd once, with the namespace as globals."""
        plan = self.plan
        self._shared = Shared(plan, self.n_envs, self._slot_index, self.residual_names, self.residual_scale)
        self._fresh = self._shared.fresh
        self._state = self._shared.state
        if self.per_env_params:
            self._layout = Replicas(plan, self._shared, self.sensor_keys, self.n_envs)
        elif self.n_envs == 1:
            self._layout = SingleEnv(plan, self._shared, self.sensor_keys)
        else:
            self._layout = Batch(plan, self._shared, self.sensor_keys, self.n_envs)
        self.source = self._layout.source
        self._ns = self._layout.namespace
        code = compile(self.source, f"<reflexdsl kernel {plan.name}>", "exec")
        exec(code, self._ns)
        self.step = _checked(self._ns["step"], self.input_problem)
        self._raw_step = self._ns["step"]

    # ---- parameters ---------------------------------------------------------------------------------
    @property
    def params(self) -> np.ndarray:
        """The parameter vector, (n_params,), or one per env, (n_envs, n_params), with `per_env_params`
        (a read-only view; assign a whole new array, or use `set_params`, to change it)."""
        view = self._params.view()
        view.flags.writeable = False
        return view

    @params.setter
    def params(self, values) -> None:
        self.set_params(values)

    def set_params(self, values, envs=None) -> None:
        """Assign parameters. Without `per_env_params`: one vector (n_params,) for every env. With it: one
        vector for all selected envs or one row per selected env, (len(envs), n_params); `envs` is None
        (every env), an env index, an index array or a bool mask (n_envs,)."""
        n = self._params.shape[-1]
        v = np.asarray(values, dtype=float)
        if not self.per_env_params:
            if envs is not None:
                raise ValueError("this kernel shares one parameter vector between its envs; compile it with "
                                 "per_env_params=True to give each env its own")
            if v.shape != (n,):
                raise ValueError(f"params must have shape {(n,)}, not {v.shape}")
            if not np.all(np.isfinite(v)):
                raise ValueError("params must be finite numbers")
            self._params[:] = v
            ext = self.plan.extended(self._params)
            self._shared.set_windows(ext)
            self._layout.set_params(ext)
            return
        index = self.env_index(envs)
        if v.shape == (n,):
            v = np.broadcast_to(v, (len(index), n))
        if v.shape != (len(index), n):
            raise ValueError(f"params must have shape {(n,)} or {(len(index), n)} (one row per selected env), "
                             f"not {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError("params must be finite numbers")
        for e, row in zip(index.tolist(), v, strict=True):
            self._params[e] = row
            self._layout.set_params(self.plan.extended(self._params[e]), e)

    def env_index(self, envs=None) -> np.ndarray:
        """The env indices that `envs` selects: None (all), an index, an index array or a bool mask (n_envs,);
        ValueError for anything else."""
        if envs is None:
            return np.arange(self.n_envs)
        return select_envs(envs, self.n_envs)

    def param_index(self, name: str) -> int:
        """Index in `params` of a parameter named canonically, readably or by its SCONE label."""
        return self.plan.table.resolve(name)

    def set_param(self, name: str, value: float) -> None:
        """One parameter, in every env."""
        p = self._params.copy()
        p[..., self.param_index(name)] = value
        self.params = p

    @property
    def residual_nominal(self) -> np.ndarray:
        return self._params[..., self._slot_index].copy()

    @property
    def gait(self) -> dict:
        """Gait state machine settings, current values (tunable ones follow `params`): floats, or with
        `per_env_params` one value per env, (n_envs,) arrays."""
        out: dict = {}
        for name, (kind, v) in self.plan.gait.items():
            if kind == "param":
                out[name] = self._params[:, int(v)].copy() if self.per_env_params else float(self._params[int(v)])
            elif kind == "value":
                out[name] = np.full(self.n_envs, float(v)) if self.per_env_params else float(v)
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
            if not isinstance(mask, np.ndarray | list | tuple):
                raise TypeError(f"mask must be a bool array of shape ({self.n_envs},), not {type(mask).__name__}")
            m = np.asarray(mask, dtype=bool).reshape(-1)
            if m.shape != (self.n_envs,):
                raise ValueError(f"mask must have shape ({self.n_envs},), not {m.shape}")
            self._fresh |= m
        self._state[1] = int(self._fresh.any())

    def step_envs(self, sensors: Mapping[str, np.ndarray], phase: np.ndarray, residual=None
                  ) -> tuple[np.ndarray, dict[int, str]]:
        """`step` with the NaN policy applied env by env, for callers that end one env's episode and go on
        with the others (the batched walker): returns the excitations and {env: why} for the envs whose step
        was rejected, with the messages NonFiniteInput would carry.  A non-finite residual row is replaced by
        zeros (its env's step is rejected, the others run as usual); a NaN output row rejects its env.  The
        rejected envs' rows are meaningless.  Shapes and phases are checked as by `step`."""
        rejected: dict[int, str] = {}
        if residual is not None:
            if type(residual) is not np.ndarray:
                residual = np.asarray(residual, dtype=float)
            if not math.isfinite(residual.sum()) and residual.ndim == 2 and len(residual) == self.n_envs:
                bad = ~np.isfinite(residual).all(axis=1)
                rejected = dict.fromkeys(np.flatnonzero(bad).tolist(), NONFINITE_RESIDUAL)
                residual = np.where(bad[:, None], 0.0, residual)
        u = self._raw_step(sensors, phase, residual)
        if math.isnan(np.add.reduce(u, axis=None)):
            for e in np.flatnonzero(np.isnan(u).any(axis=1)).tolist():
                rejected.setdefault(e, NONFINITE_OUTPUT)
        return u, rejected

    def input_problem(self, sensors, phase) -> str | None:
        """What is wrong with `step`'s sensors or phase, if anything (None): for the message a bad call gets."""
        shape = (len(self.legs),) if self.n_envs == 1 else (self.n_envs, len(self.legs))
        if not isinstance(sensors, Mapping):
            return (f"sensors must be a mapping {{name: array}} of {', '.join(self.sensor_keys)}, not "
                    f"{type(sensors).__name__}")
        missing = [k for k in self.sensor_keys if k not in sensors]
        if missing:
            return f"sensors lacks {', '.join(map(repr, missing))} (this kernel reads {', '.join(self.sensor_keys)})"
        if not isinstance(phase, np.ndarray) or phase.dtype.kind not in "iu":
            kind = f"a {phase.dtype} array" if isinstance(phase, np.ndarray) else type(phase).__name__
            return (f"phase must be a numpy array of whole numbers (gait phases 0..4) of shape {shape}, e.g. "
                    f"np.zeros({shape}, dtype=int), not {kind}")
        if phase.shape != shape and phase.size != len(self.legs) * self.n_envs:
            return f"phase must have shape {shape} (columns: legs {', '.join(self.legs)}), not {phase.shape}"
        return None

    def step(self, sensors: Mapping[str, np.ndarray], phase: np.ndarray, residual=None) -> np.ndarray:  # noqa: D401
        """Replaced per instance by the generated step function (see `source`), wrapped in the NaN policy
        (`_checked`): a non-finite residual action, or a NaN reaching the excitations, raises NonFiniteInput."""
        raise NotImplementedError  # pragma: no cover

    def __repr__(self) -> str:
        per_env = ", per_env_params=True" if self.per_env_params else ""
        return (f"Kernel({self.plan.name!r}, n_envs={self.n_envs}{per_env}, dt={self.dt}, muscles={len(self.muscles)}, "
                f"params={len(self.param_names)}, terms={len(self.plan.terms)}, slots={self.residual_names})")


def select_envs(envs, n_envs: int) -> np.ndarray:
    """Env indices from an index, an index array or a bool mask of shape (n_envs,); ValueError otherwise."""
    a = np.asarray(envs)
    if a.dtype == bool:
        if a.shape != (n_envs,):
            raise ValueError(f"an env mask must have shape ({n_envs},), not {a.shape}")
        return np.flatnonzero(a)
    if a.ndim > 1 or not np.issubdtype(a.dtype, np.integer):
        raise ValueError(f"envs must be an env index, an index array or a bool mask of shape ({n_envs},), "
                         f"not {envs!r}")
    index = a.reshape(-1).astype(np.intp)
    if len(index) and (index.min() < 0 or index.max() >= n_envs):
        raise ValueError(f"env index out of range 0..{n_envs - 1}: {index.tolist()}")
    if len(np.unique(index)) != len(index):
        raise ValueError(f"env indices repeat: {index.tolist()}")
    return index
