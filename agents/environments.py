"""What the agents know of an environment: a picklable `EnvSpec`, gymnasium envs made from it, and the
map from the policy's action space [-1, 1]^k to the env's Box.

Modes: "residual" and "direct" are the walker (reflexdsl.envs.make), "dep" is the direct walker driven
partly by DEP, "gym" is any registered Gymnasium env with Box observations and actions.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

WALKER_STEP_S = 0.025  # one walker env step = five 5-ms reflex control steps


@dataclass
class EnvSpec:
    mode: str
    env_id: str | None = None  # gym mode
    topology: str | None = None  # walker modes
    params: str | None = None
    speed: float = 1.2
    env_kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def walker_mode(self) -> str:
        return "direct" if self.mode == "dep" else self.mode

    @property
    def action_map(self) -> str:
        """How policy actions become env actions.

        "clip" for muscle excitations (direct, dep): as in depRL (scaled_actions=False), the policy's
        [-1, 1] output and DEP's +-1 go to the env clipped, so negative values are zero excitation.
        "affine" elsewhere: [-1, 1] is stretched onto [low, high] (the identity for residual actions).
        """
        return "clip" if self.mode in ("direct", "dep") else "affine"

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EnvSpec:
        return cls(**data)

    def describe(self) -> str:
        if self.mode == "gym":
            return self.env_id or "?"
        return f"walker {self.mode} {self.topology} params={self.params} speed={self.speed}"


# env_kwargs the walker's EnvSpec sets itself (EnvSpec.mode, .topology, .params, .speed)
_SPEC_ARGUMENTS = {"mode": "mode", "topology": "topology", "params": "params", "target_speed": "speed"}
MAX_KWARG_DEPTH = 16


def check_spec(spec: EnvSpec) -> None:
    """ValueError naming the first field of `spec` (a command line's, a recipe's or a checkpoint's) that no env
    can be built from: a mode, paths and a speed of the right type, env_kwargs JSON-like with finite numbers,
    and for the walker only the env's own arguments with values it accepts (envs/env.py check_env_arguments)."""
    from .config import MODES

    if spec.mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {spec.mode!r}")
    for name in ("env_id", "topology", "params"):
        if not isinstance(getattr(spec, name), str | None):
            raise ValueError(f"{name} must be a string, got {getattr(spec, name)!r}")
    if spec.mode == "gym" and not spec.env_id:
        raise ValueError("a gym run needs an env_id")
    speed = spec.speed
    if not (isinstance(speed, int | float) and not isinstance(speed, bool) and math.isfinite(speed) and speed > 0):
        raise ValueError(f"speed must be a positive number of m/s, got {speed!r}")
    if not isinstance(spec.env_kwargs, dict):
        raise ValueError(f"env_kwargs must be an object, got {spec.env_kwargs!r}")
    for name, value in spec.env_kwargs.items():
        if not isinstance(name, str) or not name.isidentifier():
            raise ValueError(f"env_kwargs: {name!r} is not an argument name")
        _check_plain(name, value, 0)
    if spec.mode != "gym":
        for name in spec.env_kwargs:
            if name in _SPEC_ARGUMENTS:
                raise ValueError(f"{name} is not an env kwarg here: the run's {_SPEC_ARGUMENTS[name]} sets it")
        from reflexdsl.envs.env import check_env_arguments

        check_env_arguments(spec.env_kwargs)


def _check_plain(name: str, value: Any, depth: int) -> None:
    """JSON-like (None, bool, int, finite float, str, lists and string-keyed objects), not too deep."""
    if depth > MAX_KWARG_DEPTH:
        raise ValueError(f"{name}: nested deeper than {MAX_KWARG_DEPTH} levels")
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if isinstance(value, list | tuple):
        for item in value:
            _check_plain(name, item, depth + 1)
    elif isinstance(value, dict):
        for key, item in value.items():
            if not isinstance(key, str):
                raise ValueError(f"{name}: keys must be strings, got {key!r}")
            _check_plain(f"{name}[{key!r}]", item, depth + 1)
    elif not isinstance(value, None | bool | int | float | str):
        raise ValueError(f"{name}: {type(value).__name__} is not a JSON value")


def make_env(spec: EnvSpec) -> gym.Env:
    """One env; seed it through `reset(seed=...)`, the Gymnasium way."""
    if spec.mode == "gym":
        return gym.make(spec.env_id, **spec.env_kwargs)
    from reflexdsl.envs import make  # here, so that gym mode never loads the walker (MuJoCo, the compiler)

    return make(spec.walker_mode, topology=spec.topology, params=spec.params, target_speed=spec.speed,
                **spec.env_kwargs)


def make_vector_env(spec: EnvSpec, n_envs: int, vectorization: str, *, actors: int | None = None,
                    address: str | None = None) -> gym.vector.VectorEnv:
    """K copies; autoreset in the same step, so `info["final_obs"]` holds the true last observation.

    "async" steps the envs in worker processes (worth it when a step is expensive, e.g. the walker),
    "sync" in this process (cheaper for classic-control envs), "batch" (the walker only) all K walkers in this
    process by one BatchWalker call per control step (envs/vector_env.py; env by env the same as "sync"),
    "ray" on `actors` Ray actors of the cluster at `address` (agents/ray_envs.py; env by env the same as "sync").
    """
    if vectorization == "ray":
        from .ray_envs import RayVectorEnv

        return RayVectorEnv(spec, n_envs, actors=actors, address=address)
    if vectorization == "batch":
        if spec.mode == "gym":
            raise ValueError("--vector batch is for the walker (--mode residual/direct/dep), not --env-id")
        from reflexdsl.envs import make_vector

        return make_vector(spec.walker_mode, n_envs, topology=spec.topology, params=spec.params,
                           target_speed=spec.speed, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
                           **spec.env_kwargs)
    env_fns = [functools.partial(make_env, spec) for _ in range(n_envs)]
    mode = gym.vector.AutoresetMode.SAME_STEP
    if vectorization == "async":
        # forkserver: workers never inherit torch's thread pools from the training process
        return gym.vector.AsyncVectorEnv(env_fns, autoreset_mode=mode, context="forkserver")
    return gym.vector.SyncVectorEnv(env_fns, autoreset_mode=mode)


def check_spaces(observation_space: gym.Space, action_space: gym.Space) -> tuple[int, int]:
    """(obs_dim, act_dim) for flat Box spaces; ValueError otherwise."""
    if not isinstance(observation_space, gym.spaces.Box) or len(observation_space.shape) != 1:
        raise ValueError(f"MPO needs a flat Box observation space, the env has {observation_space}")
    if not isinstance(action_space, gym.spaces.Box) or len(action_space.shape) != 1:
        raise ValueError(f"MPO needs a flat Box (continuous) action space, the env has {action_space}")
    return observation_space.shape[0], action_space.shape[0]


class ActionMap:
    """Policy actions in [-1, 1]^k (samples may stray outside) -> actions inside the env's Box."""

    def __init__(self, kind: str, low: np.ndarray, high: np.ndarray):
        if kind not in ("affine", "clip"):
            raise ValueError(f"unknown action map {kind!r}")
        self.kind = kind
        self.low = np.asarray(low, dtype=np.float64)
        self.high = np.asarray(high, dtype=np.float64)
        if kind == "affine" and not (np.all(np.isfinite(self.low)) and np.all(np.isfinite(self.high))):
            self.kind = "clip"  # an unbounded Box has nothing to stretch onto

    def __call__(self, actions: np.ndarray) -> np.ndarray:
        actions = np.asarray(actions, dtype=np.float64)
        if self.kind == "affine":
            unit = (np.clip(actions, -1.0, 1.0) + 1.0) / 2.0
            return self.low + unit * (self.high - self.low)
        return np.clip(actions, self.low, self.high)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "low": self.low.tolist(), "high": self.high.tolist()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ActionMap:
        return cls(data["kind"], np.array(data["low"]), np.array(data["high"]))
