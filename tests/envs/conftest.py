"""Shared paths and helpers for the walker-environment tests (short episodes only: the suite must stay fast).

Session-scoped, so module-scoped fixtures of the test files can use them too."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def topology_path() -> Path:
    return REPO / "topologies" / "h0918_rs2.reflex"


@pytest.fixture(scope="session")
def other_topology_path() -> Path:
    return REPO / "topologies" / "h0918_gh2010.reflex"


@pytest.fixture(scope="session")
def params_path() -> Path:
    """A valid parameter file for h0918_rs2; with it the walker walks about 2 s, then falls (fine for tests)."""
    return REPO / "topologies" / "h0918_rs2.hyfydy.params.json"


@pytest.fixture(scope="session")
def fall_time_s() -> float:
    """When the walker falls with `params_path` and no perturbation (measured; used only as a bound)."""
    return 2.05


@pytest.fixture(scope="session")
def make_env(topology_path, params_path):
    """`make_env(mode="reflex", **kwargs)`: an env on the test topology and parameters, 1 s long by default."""

    def make(mode: str = "reflex", **kwargs):
        from reflexdsl.envs import make as make_walker_env

        kwargs.setdefault("topology", topology_path)
        kwargs.setdefault("params", params_path)
        kwargs.setdefault("duration_s", 1.0)
        return make_walker_env(mode, **kwargs)

    return make


def _zero_action(env) -> np.ndarray:
    return np.zeros(env.action_space.shape)


@pytest.fixture(scope="session")
def zero_action():
    """`zero_action(env)`: the all-zero action of the env's action space."""
    return _zero_action


@pytest.fixture(scope="session")
def rollout():
    """`rollout(env, seed=0, action=None, max_steps=10_000)`: run one episode; returns (observations incl. the reset
    one, rewards, infos, terminated, truncated). `action` is an array, a callable giving one, or None (zeros)."""

    def run(env, seed: int | None = 0, action=None, max_steps: int = 10_000):
        obs, info = env.reset(seed=seed)
        observations, rewards, infos = [obs], [], [info]
        terminated = truncated = False
        for _ in range(max_steps):
            a = _zero_action(env) if action is None else (action() if callable(action) else action)
            obs, reward, terminated, truncated, info = env.step(a)
            observations.append(obs)
            rewards.append(reward)
            infos.append(info)
            if terminated or truncated:
                break
        return np.array(observations), np.array(rewards), infos, terminated, truncated

    return run
