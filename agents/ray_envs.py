"""Sampling on Ray actors (`reflexdsl train --vector ray`): the K envs of a run split over N actors, the learner
in this process.

`RayVectorEnv` is a Gymnasium vector env of K envs like the others `make_vector_env` builds, so the trainer's
loop is the same for every vectorization. Actor j holds envs [o_j, o_j + k_j) of the K (contiguous, near-equal
shares) as one vector env of its own: for the walker the batched `WalkVectorEnv` ("batch"), for a Gymnasium env
a `SyncVectorEnv`; autoreset in the same step, as everywhere in training. A step sends each actor its rows of the
actions the driver's policy computed, all actors step at once, and their results come back concatenated in env
order. `reset(seed=S)` resets actor j's envs with seed S + o_j, so env e gets seed S + e, the seed it gets in
the in-process paths: with the same envs and the same actions the transitions are the same
(tests/agents/test_train_ray.py).

The actors need one CPU each and nothing else: the env and its kernel run on the actor's node, on its CPU. On a
cluster every node must have this package installed (the same version) and the files the spec names (topology,
parameter file) at the same paths; docs/TRAINING.md ("Sampling on Ray actors").
"""

from __future__ import annotations

import os
import pickle
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector.utils import batch_space

from reflexdsl.errors import UserError

from .environments import EnvSpec, make_vector_env

RAY_HINT = "pip install '.[ray]'"


def require_ray():
    """The `ray` module, or a UserError (exit 2) saying how to install it."""
    try:
        import ray
    except ImportError:
        raise UserError("--vector ray needs Ray, which is not installed", hint=RAY_HINT, exit_code=2) from None
    return ray


def shares(n_envs: int, actors: int) -> list[tuple[int, int]]:
    """(first env, number of envs) of each actor: `n_envs` in `actors` contiguous runs of near-equal length."""
    if not 1 <= actors <= n_envs:
        raise ValueError(f"{actors} Ray actors for {n_envs} envs: each actor needs at least one env")
    bounds = np.linspace(0, n_envs, actors + 1).round().astype(int).tolist()
    return [(a, b - a) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


class EnvActor:
    """What one Ray actor holds: a vector env of its share of the envs (made in the actor's process)."""

    def __init__(self, spec: dict[str, Any], n_envs: int):
        env_spec = EnvSpec.from_dict(spec)
        inner = "sync" if env_spec.mode == "gym" else "batch"
        self.envs = make_vector_env(env_spec, n_envs, inner)

    def spaces(self) -> tuple[gym.Space, gym.Space]:
        return self.envs.single_observation_space, self.envs.single_action_space

    # results go back pickled, as one bytes object: Ray's own serialization of a tuple holding the info dict's ~30
    # small arrays cost ~1.5 ms more per step on this machine (11 -> 7 ms a round trip of 8 walkers; the bytes
    # are this process's own, read only by the driver that started it)
    def reset(self, seed, options) -> bytes:
        return pickle.dumps(self.envs.reset(seed=seed, options=options), protocol=pickle.HIGHEST_PROTOCOL)

    def step(self, actions: np.ndarray) -> bytes:
        return pickle.dumps(self.envs.step(actions), protocol=pickle.HIGHEST_PROTOCOL)


class RayVectorEnv(gym.vector.VectorEnv):
    """K envs on N Ray actors, one vector env per actor (see the module's docstring).

    Starts Ray (`ray.init(address)`: None starts a local Ray with `actors` CPUs, or all of this machine's
    when `actors` is None) unless it is running already; `actors` None means as many as Ray offers CPUs, at
    most K. `close` kills the actors and, if this env started Ray, shuts it down.
    """

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}

    def __init__(self, spec: EnvSpec, n_envs: int, actors: int | None = None, address: str | None = None):
        self._started = False
        self._actors: list = []
        self.ray = ray = require_ray()
        address = address or os.environ.get("RAY_ADDRESS") or None  # ray.init's own default, said here
        if not ray.is_initialized():
            try:
                ray.init(address=address, num_cpus=None if address else actors, include_dashboard=False,
                         log_to_driver=False, configure_logging=False)
            except Exception as exc:  # Ray's own start-up failures (a temp folder it cannot make, ...)
                reason = str(exc).splitlines()[0][:300] if str(exc) else ""
                raise UserError(f"Ray did not start: {type(exc).__name__}: {reason}", exit_code=1,
                                hint="use another --vector, or check the cluster (`ray status`)") from None
            self._started = True
        try:
            cpus = int(ray.cluster_resources().get("CPU", 0))
            if actors is None:
                actors = max(1, min(n_envs, cpus))
            if actors > cpus:
                raise UserError(f"--ray-actors {actors}: the Ray cluster offers {cpus} CPUs, one per actor",
                                hint=f"use --ray-actors {max(cpus, 1)} or fewer, or add nodes (`ray start --address`)")
            if actors > n_envs:
                raise UserError(f"--ray-actors {actors}: more actors than the {n_envs} envs (--envs)",
                                hint=f"use --ray-actors {n_envs} or fewer, or more --envs")
            self.shares = shares(n_envs, actors)
            self._sizes = [count for _, count in self.shares]
            remote = ray.remote(num_cpus=1)(EnvActor)
            self._actors = [remote.remote(spec.to_dict(), count) for _, count in self.shares]
            spaces = self._get([actor.spaces.remote() for actor in self._actors])
        except BaseException:
            self.close()
            raise
        self.num_envs = n_envs
        self.actors = actors
        self.single_observation_space, self.single_action_space = spaces[0]
        self.observation_space = batch_space(self.single_observation_space, n_envs)
        self.action_space = batch_space(self.single_action_space, n_envs)

    def _get(self, refs: list, packed: bool = False) -> list:
        try:
            results = self.ray.get(refs)
            return [pickle.loads(r) for r in results] if packed else results
        except self.ray.exceptions.RayError as exc:  # an actor that died, or an env that raised inside one
            reason = str(exc).strip().splitlines()
            raise UserError(f"a Ray env actor failed: {type(exc).__name__}: {reason[-1][:300] if reason else ''}",
                            hint="the run's last checkpoint is kept: continue it with --resume", exit_code=1) \
                from None

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        if options is not None and "reset_mask" in options:
            raise ValueError("RayVectorEnv.reset: reset_mask is not supported; reset every env")
        if seed is None or isinstance(seed, int | np.integer):
            seeds = [None if seed is None else int(seed) + first for first, _ in self.shares]
        else:
            seed = list(seed)
            if len(seed) != self.num_envs:
                raise ValueError(f"seed: give one seed (or None) per env, {self.num_envs}, got {len(seed)}")
            seeds = [seed[first:first + count] for first, count in self.shares]
        results = self._get([actor.reset.remote(s, options) for actor, s in zip(self._actors, seeds, strict=True)],
                            packed=True)
        obs = np.concatenate([r[0] for r in results])
        return obs, merge_infos([r[1] for r in results], self._sizes)

    def step(self, actions):
        actions = np.asarray(actions)
        refs = [actor.step.remote(actions[first:first + count])
                for actor, (first, count) in zip(self._actors, self.shares, strict=True)]
        results = self._get(refs, packed=True)
        obs, rewards, terminated, truncated = (np.concatenate([r[i] for r in results]) for i in range(4))
        return obs, rewards, terminated, truncated, merge_infos([r[4] for r in results], self._sizes)

    def close(self, **kwargs) -> None:
        """Kill the actors (their envs go with them) and shut Ray down if this env started it; idempotent."""
        actors, self._actors = getattr(self, "_actors", []), []
        for actor in actors:
            try:
                self.ray.kill(actor)
            except Exception:  # already gone
                pass
        if getattr(self, "_started", False):
            self._started = False
            self.ray.shutdown()
        self.closed = True

    def __repr__(self) -> str:
        return f"RayVectorEnv({self.num_envs} envs on {len(self.shares)} actors)"


def merge_infos(parts: list[dict], sizes: list[int]) -> dict:
    """The vector info dicts of consecutive groups of envs as one: every key's rows concatenated in env order. A
    key that only some groups report gets the rows a vector env gives an env without it (False in a `_key` mask,
    zeros or None in the values)."""
    merged: dict[str, Any] = {}
    for key in dict.fromkeys(k for part in parts for k in part):
        values = [part.get(key) for part in parts]
        present = [v for v in values if v is not None]
        if all(isinstance(v, dict) for v in present):
            merged[key] = merge_infos([v if v is not None else {} for v in values], sizes)
            continue
        template = np.asarray(present[0])
        rows = []
        for value, n in zip(values, sizes, strict=True):
            if value is None:
                value = (np.full(n, None, dtype=object) if template.dtype == object
                         else np.zeros((n, *template.shape[1:]), dtype=template.dtype))
            rows.append(np.asarray(value))
        merged[key] = np.concatenate(rows)
    return merged
