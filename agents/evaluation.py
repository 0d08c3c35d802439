"""Deterministic evaluation episodes: the policy's mean action, no exploration, no DEP.

Episode e of every evaluation starts from `reset(seed=seed + e)`, so successive evaluations of a run
are measured on the same initial states and their numbers are comparable.

`run_episode` runs one episode in one env; `run_batched_episodes` runs many on a vector env (the walker's:
envs/vector_env.py), every env refilled with the next episode when its own ends, and returns for each episode
what `run_episode` returns for it, to the last bit when each env of the vector env is the single env.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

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
    return episode_outcome(run, env.unwrapped.walker.time)


def episode_outcome(run: dict, survived_s: float) -> dict:
    """`walk_outcome` of an episode that lasted `survived_s` (a batched run's "survived_s")."""
    distance = run["info"]["distance"] - run["reset_info"]["distance"]
    return {"survived_s": survived_s, "distance": distance, "speed": distance / max(survived_s, 1e-9)}


@dataclass(frozen=True)
class EpisodeJob:
    """One episode of `run_batched_episodes`: its reset seed; the actor, observations (n, obs_dim) -> actions
    (n, act_dim) with every row as for that observation alone (e.g. `Policy.act_rows`), None for the zero
    action; and the env settings it runs with (`H0918VectorEnv.configure`), None to keep the env's."""

    seed: int
    actor: Callable[[np.ndarray], np.ndarray] | None = None
    settings: dict[str, Any] | None = None


def run_batched_episodes(venv: gym.vector.VectorEnv, jobs: Sequence[EpisodeJob],
                         on_end: Callable[[int, int, dict], None] | None = None) -> list[dict]:
    """Every job's episode on `venv` (a vector env with autoreset DISABLED: an ended env is not stepped until
    reset), as many at once as it has envs: an env whose episode ends is reset with the next job, and waits
    once there is none. Each actor acts on all its envs' observations in one call per step. Returns, in job
    order, `run_episode`'s dict for each episode plus "survived_s" (the env's time at its end) and "wall_s"
    (this process's wall time spent on it: each step's time shared evenly among the envs it advanced).
    `on_end(job index, env index, result)` runs as an episode ends, before its env is reset again (to take
    its trajectory, say)."""
    if venv.metadata.get("autoreset_mode") != gym.vector.AutoresetMode.DISABLED:
        raise ValueError("run_batched_episodes needs a vector env with autoreset_mode DISABLED")
    n = venv.num_envs
    act_dim = int(np.prod(venv.single_action_space.shape))
    results: list[dict | None] = [None] * len(jobs)
    pending = iter(range(len(jobs)))
    job_of = np.full(n, -1)  # the job each env runs, -1: none
    obs = np.zeros((n, *venv.single_observation_space.shape))
    total, speed_sum, wall = np.zeros(n), np.zeros(n), np.zeros(n)
    length, speed_count = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    terms: dict[str, np.ndarray] = {}
    reset_infos: list[dict] = [{} for _ in range(n)]

    def start(envs) -> None:
        mask = np.zeros(n, dtype=bool)
        seeds: list[int | None] = [None] * n
        for e in envs:
            j = next(pending, None)
            job_of[e] = -1 if j is None else j
            if j is None:
                continue
            if jobs[j].settings is not None:
                venv.configure(e, **jobs[j].settings)
            seeds[e], mask[e] = jobs[j].seed, True
        if not mask.any():
            return
        fresh, info = venv.reset(seed=seeds, options={"reset_mask": mask})
        obs[mask] = fresh[mask]
        for array in (total, speed_sum, wall, length, speed_count, *terms.values()):
            array[mask] = 0
        for e in np.flatnonzero(mask).tolist():
            reset_infos[e] = info_row(info, e)

    start(range(n))
    while (job_of >= 0).any():
        running = job_of >= 0
        actions = np.zeros((n, act_dim))
        by_actor: dict[Any, list[int]] = {}
        for e in np.flatnonzero(running).tolist():
            by_actor.setdefault(jobs[job_of[e]].actor, []).append(e)
        started = time.perf_counter()
        for actor, rows in by_actor.items():
            if actor is not None:
                actions[rows] = actor(obs[rows])
        obs, reward, terminated, truncated, info = venv.step(actions if act_dim else None)
        np.add(total, reward, out=total, where=running)
        length += running
        if "speed" in info:
            np.add(speed_sum, info["speed"], out=speed_sum, where=info["_speed"])
            speed_count += info["_speed"]
        for key in info:
            if key.startswith("reward/"):
                sums = terms.setdefault(key, np.zeros(n))
                np.add(sums, info[key], out=sums, where=info["_" + key])
        ended = np.flatnonzero(running & (terminated | truncated)).tolist()
        wall[running] += (time.perf_counter() - started) / np.count_nonzero(running)
        for e in ended:
            last = info_row(info, e)
            count = int(speed_count[e])
            result = {"return": float(total[e]), "length": int(length[e]), "fell": bool(terminated[e]),
                      "speed": float(speed_sum[e]) / count if count else None,
                      "terms": {key: float(sums[e]) for key, sums in terms.items() if info["_" + key][e]},
                      "reset_info": reset_infos[e], "info": last, "survived_s": last["time"],
                      "wall_s": float(wall[e])}
            results[job_of[e]] = result
            if on_end is not None:
                on_end(int(job_of[e]), e, result)
        if ended:
            start(ended)
    return results  # type: ignore[return-value]


def info_row(info: dict[str, Any], env: int) -> dict[str, Any]:
    """Env `env`'s info dict out of a vector env's infos (the keys its mask has), in Python types."""
    row: dict[str, Any] = {}
    for key, values in info.items():
        if key.startswith("_") or not info[f"_{key}"][env]:
            continue
        value = values[env]
        if isinstance(value, np.ndarray):
            value = tuple(value.tolist())
        elif isinstance(value, np.generic):
            value = value.item()
        row[key] = value
    return row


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
