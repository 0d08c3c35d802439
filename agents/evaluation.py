"""Deterministic evaluation episodes: the policy's mean action, no exploration, no DEP.

Episode e of every evaluation starts from `reset(seed=seed + e)`, so successive evaluations of a run
are measured on the same initial states and their numbers are comparable.
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np


def run_episode(env: gym.Env, act: Callable[[np.ndarray], np.ndarray], seed: int,
                max_steps: int | None = None, before_step: Callable[[int], None] | None = None) -> dict:
    """One episode from `reset(seed=seed)`: its return, length, whether it fell (terminated), the mean of
    info["speed"] per step (None if the env does not report it), the sum of each info["reward/<term>"], and
    the info dicts of the reset and of the last step. `before_step(k)` runs before step k (0, 1, ...), e.g. to
    render a video frame of the state the action is chosen in."""
    obs, reset_info = env.reset(seed=seed)
    info = reset_info
    total, length, speed_sum, speed_count = 0.0, 0, 0.0, 0
    terms: dict[str, float] = {}
    terminated = False
    while True:
        if before_step is not None:
            before_step(length)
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
    return {"return": total, "length": length, "fell": bool(terminated),
            "speed": speed_sum / speed_count if speed_count else None, "terms": terms,
            "reset_info": reset_info, "info": info}


def walk_outcome(env: gym.Env, run: dict) -> dict:
    """What a walker episode (`run` from `run_episode`) achieved: time survived (s), distance the COM moved
    from the reset (m) and mean speed (distance / time survived)."""
    survived = env.unwrapped.walker.time
    distance = run["info"]["distance"] - run["reset_info"]["distance"]
    return {"survived_s": survived, "distance": distance, "speed": distance / max(survived, 1e-9)}


def run_episodes(env: gym.Env, act: Callable[[np.ndarray], np.ndarray], episodes: int, seed: int,
                 step_s: float | None = None, max_steps: int | None = None) -> dict[str, float]:
    """Mean over episodes of return, length, fall fraction, and, where known, survival time (s), speed
    (mean of info["speed"] per step) and per-term reward sums (info["reward/<term>"])."""
    runs = [run_episode(env, act, seed + episode, max_steps) for episode in range(episodes)]
    lengths = [run["length"] for run in runs]
    result = {"return": float(np.mean([run["return"] for run in runs])),
              "return_std": float(np.std([run["return"] for run in runs])),
              "length": float(np.mean(lengths)), "fell": float(np.mean([float(run["fell"]) for run in runs]))}
    if step_s is not None:
        result["survival_s"] = float(np.mean(lengths)) * step_s
    speeds = [run["speed"] for run in runs if run["speed"] is not None]
    if speeds:
        result["speed"] = float(np.mean(speeds))
    term_sums: dict[str, list[float]] = {}
    for run in runs:
        for key, value in run["terms"].items():
            term_sums.setdefault(key, []).append(value)
    for key, values in sorted(term_sums.items()):
        result[key] = float(np.mean(values))
    return result


def env_step_seconds(env: gym.Env, walker: bool, walker_step_s: float) -> float | None:
    """Seconds of simulated time per env step, when the env says (gymnasium's `dt`) or is the walker."""
    dt = getattr(env.unwrapped, "dt", None)
    if isinstance(dt, int | float) and dt > 0:
        return float(dt)
    return walker_step_s if walker else None
