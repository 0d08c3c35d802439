"""What the agents know of an environment: a picklable `EnvSpec`, gymnasium envs made from it, and the
map from the policy's action space [-1, 1]^k to the env's Box.

Modes: "residual" and "direct" are the walker (reflexdsl.envs.make), "dep" is the direct walker driven
partly by DEP, "gym" is any registered Gymnasium env with Box observations and actions.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from reflexdsl.envs.observation import OBS_BLOCKS

WALKER_STEP_S = 0.025  # one walker env step = five 5-ms reflex control steps
LENGTHS_BLOCK = OBS_BLOCKS["fiber_length"]  # the 18 normalized fiber lengths: DEP's sensor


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


def make_env(spec: EnvSpec) -> gym.Env:
    """One env; seed it through `reset(seed=...)`, the Gymnasium way."""
    if spec.mode == "gym":
        return gym.make(spec.env_id, **spec.env_kwargs)
    from reflexdsl.envs import make  # here, so that gym mode never loads the walker (MuJoCo, the compiler)

    return make(spec.walker_mode, topology=spec.topology, params=spec.params, target_speed=spec.speed,
                **spec.env_kwargs)


def make_vector_env(spec: EnvSpec, n_envs: int, vectorization: str) -> gym.vector.VectorEnv:
    """K copies; autoreset in the same step, so `info["final_obs"]` holds the true last observation.

    "async" steps the envs in worker processes (worth it when a step is expensive, e.g. the walker),
    "sync" in this process (cheaper for classic-control envs).
    """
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
