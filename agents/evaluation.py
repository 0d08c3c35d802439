"""Deterministic evaluation episodes: the policy's mean action, no exploration, no DEP.

Episode e of every evaluation starts from `reset(seed=seed + e)`, so successive evaluations of a run
are measured on the same initial states and their numbers are comparable.
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np


def run_episodes(env: gym.Env, act: Callable[[np.ndarray], np.ndarray], episodes: int, seed: int,
                 step_s: float | None = None, max_steps: int | None = None) -> dict[str, float]:
    """Mean over episodes of return, length, fall fraction, and, where known, survival time (s), speed
    (mean of info["speed"] per step) and per-term reward sums (info["reward/<term>"])."""
    returns, lengths, falls, speeds = [], [], [], []
    term_sums: dict[str, list[float]] = {}
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        total, length, speed_sum, speed_count = 0.0, 0, 0.0, 0
        terms: dict[str, float] = {}
        while True:
            obs, reward, terminated, truncated, info = env.step(act(obs))
            total += float(reward)
            length += 1
            if "speed" in info:
                speed_sum += float(info["speed"])
                speed_count += 1
            for key, value in info.items():
                if key.startswith("reward/"):
                    terms[key] = terms.get(key, 0.0) + float(value)
            if terminated or truncated or (max_steps is not None and length >= max_steps):
                break
        returns.append(total)
        lengths.append(length)
        falls.append(float(terminated))
        if speed_count:
            speeds.append(speed_sum / speed_count)
        for key, value in terms.items():
            term_sums.setdefault(key, []).append(value)
    result = {"return": float(np.mean(returns)), "return_std": float(np.std(returns)),
              "length": float(np.mean(lengths)), "fell": float(np.mean(falls))}
    if step_s is not None:
        result["survival_s"] = float(np.mean(lengths)) * step_s
    if speeds:
        result["speed"] = float(np.mean(speeds))
    for key, values in sorted(term_sums.items()):
        result[key] = float(np.mean(values))
    return result


def env_step_seconds(env: gym.Env, walker: bool, walker_step_s: float) -> float | None:
    """Seconds of simulated time per env step, when the env says (gymnasium's `dt`) or is the walker."""
    dt = getattr(env.unwrapped, "dt", None)
    if isinstance(dt, int | float) and dt > 0:
        return float(dt)
    return walker_step_s if walker else None
