"""A residual policy against the nominal reflex controller (a = 0): the same residual env, the same initial
states, the same reward; and the choice of a checkpoint on validation starts.

`reflexdsl evaluate` parses the options, builds the env and prints what these functions return.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence

import gymnasium as gym
import numpy as np

from .evaluation import EpisodeJob, episode_outcome, run_batched_episodes, run_episode, walk_outcome


def comparison_setting(config: dict, *, params: str | None = None, speed: float | None = None,
                       noise: tuple[float, float] | None = None, legs: str | None = None) -> dict:
    """Where a policy is compared: its training settings (`policy.config`) unless given. Topology, parameter
    file, target speed, start noise (position rad, velocity rad/s) and the leg in stance at the start ("right",
    "left", or "random": drawn per episode from its seed)."""
    trained = config.get("env_kwargs") or {}
    if noise is None:
        noise = (float(trained.get("position_noise", 0.0)), float(trained.get("velocity_noise", 0.0)))
    return {"topology": config["topology"], "params": params or config["params"],
            "speed": config["speed"] if speed is None else speed, "noise": tuple(noise),
            "legs": legs or ("random" if trained.get("random_swap") else "right")}


def score_episodes(env: gym.Env | gym.vector.VectorEnv, act: Callable[[np.ndarray], np.ndarray] | None,
                   seeds: Iterable[int], target: float) -> list[dict]:
    """One episode per seed: time survived, fall, mean speed (distance / time), |speed - target|, return and
    per-term reward sums. `env` is the walker env, `act` an observation's action; or the walker's vector env
    (autoreset DISABLED), `act` the actions of a batch of observations (`Policy.act_rows`) or None for a = 0,
    and then the episodes run side by side, each row as the single env gives it."""
    if isinstance(env, gym.vector.VectorEnv):
        return score_batched(env, [(seed, act) for seed in seeds], target)
    rows = []
    for seed in seeds:
        run = run_episode(env, act, seed)
        rows.append(score_run(run, walk_outcome(env, run), target))
    return rows


def score_batched(venv: gym.vector.VectorEnv, episodes: Sequence[tuple[int, Callable | None]],
                  target: float) -> list[dict]:
    """`score_episodes` of (seed, actor) episodes on a vector env, all in one queue (actor None: a = 0)."""
    runs = run_batched_episodes(venv, [EpisodeJob(seed, actor) for seed, actor in episodes])
    return [score_run(run, episode_outcome(run, run["survived_s"]), target) for run in runs]


def score_run(run: dict, outcome: dict, target: float) -> dict:
    """One scored episode from `run_episode`'s dict and `walk_outcome`'s."""
    speed = outcome["speed"]
    return {"survived_s": outcome["survived_s"], "fell": run["fell"], "speed": speed,
            "speed_error": abs(speed - target), "return": run["return"],
            "reward_terms": {key.removeprefix("reward/"): value for key, value in run["terms"].items()}}


def summarize(rows: list[dict]) -> dict:
    """Episodes, how many survived, and the means of survival time, speed error and return."""
    n = len(rows)
    return {"episodes": n, "survived": sum(not r["fell"] for r in rows),
            "survived_s": sum(r["survived_s"] for r in rows) / n,
            "speed_error": sum(r["speed_error"] for r in rows) / n,
            "return": sum(r["return"] for r in rows) / n}


def nominal_action(act_dim: int) -> Callable[[np.ndarray], np.ndarray]:
    """a = 0 on every residual slot: the reflex controller as optimized."""
    return lambda obs: np.zeros(act_dim)


def compare_with_nominal(policy, env: gym.Env | gym.vector.VectorEnv, seeds: Sequence[int], target: float,
                         nominal: list[dict] | None = None) -> tuple[list[dict], dict]:
    """Each seed's episode with the policy's deterministic action and with a = 0, on the same residual env:
    (episodes [{"seed", "policy": {...}, "nominal": {...}}], summary {"policy": {...}, "nominal": {...}}).
    `nominal` is a = 0's `score_episodes` on the same env and seeds, when already known. On the walker's
    vector env both controllers' episodes run side by side, each as on the single env."""
    if isinstance(env, gym.vector.VectorEnv):
        runs = [(seed, policy.act_rows) for seed in seeds] + ([(seed, None) for seed in seeds] if not nominal else [])
        scored = score_batched(env, runs, target)
        rows = {"policy": scored[:len(seeds)], "nominal": nominal or scored[len(seeds):]}
    else:
        rows = {"policy": score_episodes(env, policy.act, seeds, target),
                "nominal": nominal or score_episodes(env, nominal_action(policy.act_dim), seeds, target)}
    episodes = [{"seed": seed, "policy": p, "nominal": n} for seed, p, n in zip(seeds, *rows.values(), strict=True)]
    return episodes, {name: summarize(runs) for name, runs in rows.items()}


def score_policy(policy, env: gym.Env | gym.vector.VectorEnv, seeds: Sequence[int],
                 target: float) -> tuple[list[dict], dict]:
    """Each seed's episode with the policy's deterministic action alone, for a policy on the muscles (E2E-RL,
    DEP-RL: there is no reflex controller to set a = 0 on): (episodes [{"seed", "policy": {...}}], summary
    {"policy": {...}}), as `compare_with_nominal` gives them without the nominal's half."""
    if isinstance(env, gym.vector.VectorEnv):
        rows = score_batched(env, [(seed, policy.act_rows) for seed in seeds], target)
    else:
        rows = score_episodes(env, policy.act, seeds, target)
    return [{"seed": seed, "policy": row} for seed, row in zip(seeds, rows, strict=True)], {"policy": summarize(rows)}


def policy_wins(summary: dict) -> list[str]:
    """Where the policy beats a = 0 on average: "return", "speed error", "survival" (in that order)."""
    p, n = summary["policy"], summary["nominal"]
    return [name for name, won in (("return", p["return"] > n["return"]),
                                   ("speed error", p["speed_error"] < n["speed_error"]),
                                   ("survival", p["survived"] > n["survived"])) if won]


def qualifies(policy: dict, nominal: dict | None) -> bool:
    """A checkpoint may be chosen when it survives every start and earns more reward than a = 0 (summaries);
    a policy on the muscles (`nominal` None: it has no a = 0) when it survives every start."""
    survives = policy["survived"] == policy["episodes"]
    return survives and (nominal is None or policy["return"] > nominal["return"])


def score_checkpoints(checkpoints: Iterable[tuple[int, object]], load: Callable[[object], object], env: gym.Env,
                      seeds: Sequence[int], target: float, nominal: list[dict] | None) -> Iterator[dict]:
    """Each (step, path) checkpoint's summary on the seeds against a = 0's episodes `nominal` (None for a run on
    the muscles: the policy alone), one row at a time (a checkpoint takes seconds):
    {"step", "checkpoint", "qualifies", **summary}."""
    reference = summarize(nominal) if nominal is not None else None
    for step, path in checkpoints:
        if nominal is None:
            _, summary = score_policy(load(path), env, seeds, target)
        else:
            _, summary = compare_with_nominal(load(path), env, seeds, target, nominal=nominal)
        p = summary["policy"]
        yield {"step": step, "checkpoint": str(path), "qualifies": qualifies(p, reference), **p}


def choose_checkpoint(rows: Iterable[dict]) -> dict | None:
    """Among the checkpoints that qualify, the smallest speed error (the earlier step on a tie); None if none."""
    qualified = [r for r in rows if r["qualifies"]]
    return min(qualified, key=lambda r: (r["speed_error"], r["step"])) if qualified else None
