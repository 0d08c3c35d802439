"""Shared paths and helpers for the walker-environment tests (short episodes only: the suite must stay fast)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
TOPOLOGY = REPO / "topologies" / "h0918_rs2.reflex"
OTHER_TOPOLOGY = REPO / "topologies" / "h0918_gh2010.reflex"
# a valid parameter file for h0918_rs2; with it the walker walks about 2 s, then falls (fine for tests)
PARAMS = REPO / "topologies" / "h0918_rs2.hyfydy.params.json"
FALL_TIME_S = 2.05  # when the walker falls with PARAMS and no perturbation (measured; used only as a bound)


def make_env(mode: str = "reflex", **kwargs):
    from reflexdsl.envs import make

    kwargs.setdefault("topology", TOPOLOGY)
    kwargs.setdefault("params", PARAMS)
    kwargs.setdefault("duration_s", 1.0)
    return make(mode, **kwargs)


def zero_action(env) -> np.ndarray:
    return np.zeros(env.action_space.shape)


def rollout(env, seed: int | None = 0, action=None, max_steps: int = 10_000):
    """Run one episode; returns (observations incl. the reset one, rewards, infos, terminated, truncated)."""
    obs, info = env.reset(seed=seed)
    observations, rewards, infos = [obs], [], [info]
    terminated = truncated = False
    for _ in range(max_steps):
        a = zero_action(env) if action is None else (action() if callable(action) else action)
        obs, reward, terminated, truncated, info = env.step(a)
        observations.append(obs)
        rewards.append(reward)
        infos.append(info)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards), infos, terminated, truncated
