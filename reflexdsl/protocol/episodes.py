"""Episodes of a protocol: the plan (every controller × condition × start), the key that names each one, the
worker that runs one, and the cache that keeps its result under the run folder.

An episode's key is a SHA-256 over everything that determines it: the controller's files by content (topology,
parameter file, policy checkpoint), its mode and target speed, the condition (per-muscle strength, pushes,
length), the start (seed, noise, legs), the walker model file and EPISODE_FORMAT. Labels and condition names
are not in it: renaming reruns nothing, and the same episode asked for twice (the 100 % soleus level and the
nominal condition) runs once. Code changes the key does not see; bump EPISODE_FORMAT or delete the cache then.

The cache is DIR/episodes/<key>.json (outcome, gait metrics) beside <key>.npz (the trajectory's columns the
report needs); the worker writes the .npz, then the .json, each atomically, so a .json means a finished episode
and an interrupt never leaves a half-written one. Every record carries digests and is checked when read
(cache.py): a damaged one is reported and its episode runs again.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from reflexdsl.errors import UserError
from reflexdsl.fileio import sha256_file
from reflexdsl.resources import DEFAULT_TOPOLOGY
from reflexdsl.trajectory import Trajectory

from .cache import CACHE_FOLDER, KEPT_COLUMNS, KEPT_PREFIXES, PATH_FIELDS, Cache, write_record
from .spec import POLICY_METHODS, Condition, Controller, Protocol

__all__ = ["CACHE_FOLDER", "EPISODE_FORMAT", "Cache", "Episode", "Plan", "ResolvedController", "plan_episodes",
           "run_batch", "run_one"]

EPISODE_FORMAT = 1


@dataclass
class ResolvedController:
    """A protocol controller made concrete: the env mode and files it runs with, or why it cannot run."""

    index: int
    controller: Controller
    mode: str | None = None  # "reflex" | "residual" | "direct"
    topology: str | None = None
    params: str | None = None
    policy: str | None = None  # the checkpoint file
    observation: str = "standard"  # the policy's observation layout (envs/observation.py)
    hashes: dict[str, str] = field(default_factory=dict)
    missing: str | None = None  # why it does not run

    @property
    def label(self) -> str:
        return self.controller.label


def resolve_controller(index: int, c: Controller) -> ResolvedController:
    """Find the files a controller needs; a missing file makes it `missing` (with the reason), not an error."""
    r = ResolvedController(index, c)
    if c.method == "cmaes":
        r.mode, r.topology, r.params = "reflex", c.topology or str(DEFAULT_TOPOLOGY), c.params
    else:
        from reflexdsl.agents.checkpoint import CheckpointError
        from reflexdsl.agents.policy import load_policy

        if not Path(c.policy).exists():
            r.missing = f"policy {c.policy} not found" + (f" ({c.note})" if c.note else "")
            return r
        try:
            policy = load_policy(c.policy)
        except CheckpointError as exc:
            r.missing = f"policy {c.policy} cannot be read: {exc}"
            return r
        expected = POLICY_METHODS[c.method]
        if policy.mode != expected:
            r.missing = f"policy {c.policy} is a {policy.mode!r} policy, a {c.method} controller needs {expected!r}"
            return r
        config = policy.config  # a shipped bundle's: its own nominal copy and its checked topology
        if c.topology and policy.bundle is not None:
            try:
                policy.bundle.check_topology(c.topology)
            except UserError as exc:  # another structure or residual slots (BundleError), or a broken file
                r.missing = f"policy {c.policy}: {exc}"
                return r
        r.mode = "residual" if policy.mode == "residual" else "direct"
        r.observation = policy.observation
        r.topology, r.params, r.policy = c.topology or config["topology"], c.params or config["params"], str(policy.source)
    for what, path in (("topology", r.topology), ("params", r.params), ("policy", r.policy)):
        if path is None:
            continue
        if not Path(path).is_file():
            r.missing = f"{what} file {path} not found" + (f" ({c.note})" if c.note else "")
            return r
        r.hashes[what] = sha256_file(path)
    return r


@dataclass(frozen=True)
class Episode:
    controller: int  # index into the protocol's controllers
    condition: str
    start: int  # 0 = the noise-free start (when [starts].nominal), then the noisy ones
    key: str
    spec: dict[str, Any]  # what the worker needs (plain data: it crosses process boundaries)


@dataclass
class Plan:
    protocol: Protocol
    controllers: list[ResolvedController]
    episodes: list[Episode]

    def unique(self) -> list[Episode]:
        """One episode per key (the same episode may serve two conditions)."""
        return list({e.key: e for e in self.episodes}.values())


def _starts(protocol: Protocol, condition: Condition) -> list[dict]:
    s = protocol.starts
    out = []
    if s.nominal:
        out.append({"seed": 0, "noise": [0.0, 0.0], "legs": "right"})
    noisy = s.noisy if condition.noisy is None else condition.noisy
    out += [{"seed": s.first_seed + i, "noise": [s.position_noise, s.velocity_noise], "legs": s.legs}
            for i in range(noisy)]
    return out


def _model_hashes(controllers: list[ResolvedController]) -> dict[int, str]:
    """Per runnable controller, the hash of the MJCF file of the body its topology drives, found as its walker
    finds it (envs.model.body_of: the body the topology names, else the registered body of its muscles): its
    episodes rerun when that file changes. One compile per topology file; no other body is loaded (or built)."""
    import reflexdsl
    from reflexdsl.envs.model import body_of

    by_topology: dict[str, str] = {}
    for r in controllers:
        if not r.missing and r.topology not in by_topology:
            kernel = reflexdsl.compile(reflexdsl.load(r.topology), n_envs=1)
            try:
                by_topology[r.topology] = sha256_file(body_of(kernel).mjcf_path)
            except ValueError:  # no registered body has its muscles: building its env says so
                by_topology[r.topology] = ""
    return {r.index: by_topology[r.topology] for r in controllers if not r.missing}


def plan_episodes(protocol: Protocol) -> Plan:
    controllers = [resolve_controller(i, c) for i, c in enumerate(protocol.controllers)]
    models = _model_hashes(controllers)
    episodes = []
    for condition in protocol.conditions:
        duration = condition.duration_s or protocol.duration_s
        pushes = [{"force_N": p.force, "start_s": p.start, "duration_s": p.duration, "period_s": p.period}
                  for p in condition.pushes]
        weakness, starts = condition.muscle_scales(), _starts(protocol, condition)  # once per condition
        for r in controllers:
            if r.missing or not protocol.applies(condition, r.controller):
                continue
            for k, start in enumerate(starts):
                spec = {"format": EPISODE_FORMAT, "mode": r.mode, "topology": r.topology, "params": r.params,
                        "policy": r.policy, "speed": r.controller.speed, "duration_s": duration,
                        "weakness": weakness, "pushes": pushes, **start}
                if condition.speed_profile is not None:  # only then: the keys of every other episode stay
                    spec["speed_profile"] = condition.speed_profile
                if r.observation != "standard":  # likewise
                    spec["observation"] = r.observation
                identity = {k2: v for k2, v in spec.items() if k2 not in PATH_FIELDS}
                identity.update(files=r.hashes, model=models[r.index])
                key = hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:24]
                episodes.append(Episode(r.index, condition.name, k, key, spec))
    return Plan(protocol, controllers, episodes)


# ------------------------------------------------------------------ the worker
_ENVS: dict[str, Any] = {}  # per process: env by everything but the seed (building one costs ~0.4 s)
_POLICIES: dict[str, Any] = {}
_MAX_ENVS = 6


def _env_for(spec: dict):
    from reflexdsl.envs import make
    from reflexdsl.envs.walker import Push

    env_key = json.dumps({k: v for k, v in spec.items() if k != "seed"}, sort_keys=True)
    env = _ENVS.get(env_key)
    if env is None:
        if len(_ENVS) >= _MAX_ENVS:
            _ENVS.pop(next(iter(_ENVS))).close()
        try:
            env = make(spec["mode"], topology=spec["topology"], params=spec["params"], target_speed=_target(spec),
                       duration_s=spec["duration_s"], pushes=[Push(**p) for p in spec["pushes"]],
                       weakness=spec["weakness"] or None, position_noise=spec["noise"][0],
                       velocity_noise=spec["noise"][1], swap_legs=spec["legs"] == "left",
                       random_swap=spec["legs"] == "random", record=True,
                       observation=spec.get("observation", "standard"))
        except ValueError as exc:
            raise UserError(str(exc), exit_code=1) from None
        _ENVS[env_key] = env
    return env


def _policy(path: str):
    policy = _POLICIES.get(path)
    if policy is None:
        from reflexdsl.agents.threads import setup_torch_threads

        setup_torch_threads(1)
        from reflexdsl.agents.policy import load_policy

        policy = _POLICIES[path] = load_policy(path)
    return policy


def _actor(spec: dict, env):
    if spec["policy"] is None:
        shape = env.action_space.shape
        return lambda obs: np.zeros(shape)
    policy = _policy(spec["policy"])
    if env.action_space.shape != (policy.act_dim,):
        raise UserError(f"{spec['policy']}: the policy gives {policy.act_dim} actions, the env expects "
                        f"{env.action_space.shape[0]}", exit_code=1)
    return policy.act


def run_one(job: tuple[str, dict, str]) -> dict:
    """Run one episode, write its trajectory and result into the cache folder, return the result."""
    from reflexdsl.agents.evaluation import run_episode, walk_outcome

    key, spec, folder = job
    started = time.perf_counter()
    env = _env_for(spec)
    run = run_episode(env, _actor(spec, env), spec["seed"])
    traj = env.trajectory({"target_speed_m_s": spec["speed"], "name": key})
    return _finish(key, spec, run, walk_outcome(env, run), traj, env.residual_names, env.kernel.residual_params,
                   time.perf_counter() - started, Path(folder))


def run_batch(batch: tuple[list[tuple[str, dict]], str, int], results: list | None = None) -> list[dict]:
    """Run the episodes of `batch` (keys and specs of one mode, topology and policy; the cache folder; the
    vector env's size) side by side in one vector env, each env refilled with the next episode as its own
    ends; write each episode into the cache as it ends, as `run_one` does (the same files, to the last bit:
    only wall_s and pid differ). Returns the results in the batch's order, also filled into `results` (one
    entry per episode) as they come, so a caller keeps those that ended should a later one fail."""
    from reflexdsl.agents.evaluation import EpisodeJob, episode_outcome, run_batched_episodes

    jobs, folder, size = batch
    if results is None:
        results = [None] * len(jobs)
    first = jobs[0][1]
    venv = _vector_env_for(first, max(size, len(jobs)))
    actor = _rows_actor(first, venv)

    def finish(j: int, e: int, run: dict) -> None:
        key, spec = jobs[j]
        traj = venv.trajectory(e, {"target_speed_m_s": spec["speed"], "name": key})
        results[j] = _finish(key, spec, run, episode_outcome(run, run["survived_s"]), traj, venv.residual_names,
                             venv.kernel.residual_params, run["wall_s"], Path(folder))

    run_batched_episodes(venv, [EpisodeJob(spec["seed"], actor, _settings(spec)) for _, spec in jobs], finish)
    return results  # type: ignore[return-value]


def _finish(key: str, spec: dict, run: dict, outcome: dict, traj: Trajectory, residual_names, residual_params,
            wall_s: float, folder: Path) -> dict:
    """An ended episode's result and the trajectory columns the report needs, written into the cache; its
    wall_s is `wall_s` (the episode's time so far) plus this."""
    from reflexdsl.analysis.gait import analyse

    started = time.perf_counter()
    kept = {n: v for n, v in traj.columns.items() if n in KEPT_COLUMNS or n.startswith(KEPT_PREFIXES)}
    traj = Trajectory(traj.time, kept, dict(traj.meta))
    residual_rms = {n.removeprefix("residual."): float(np.sqrt(np.mean(v ** 2))) if len(v) else 0.0
                    for n, v in kept.items() if n.startswith("residual.")}
    metrics, analysis_error = None, None
    try:
        metrics = analyse(traj, target_speed=spec["speed"]).metrics
        metrics.pop("source", None)
    except UserError as exc:
        analysis_error = exc.message
    result = {"key": key, "spec": spec, "survived_s": float(outcome["survived_s"]), "fell": bool(run["fell"]),
              "stop_reason": run["info"].get("stop_reason") if run["fell"] else None,
              "distance_m": float(outcome["distance"]), "speed_m_s": float(outcome["speed"]),
              "steps": int(run["length"]), "return": float(run["return"]), "residual_rms": residual_rms,
              "residual_params": dict(zip(residual_names, residual_params, strict=True))
              if spec["mode"] == "residual" else {},
              "metrics": metrics, "analysis_error": analysis_error,
              "wall_s": wall_s + time.perf_counter() - started, "pid": os.getpid()}
    return write_record(folder, key, spec, result, traj)  # with the digests every reader checks (cache.py)


# per process: a vector env by mode and topology (its envs are configured for each episode) and its size
_VECTOR_ENVS: dict[tuple[str, str, str], Any] = {}


def _settings(spec: dict) -> dict:
    """The walker env's settings of an episode (everything but its mode, topology, policy and seed)."""
    from reflexdsl.envs.walker import Push

    return dict(params=spec["params"], target_speed=_target(spec), duration_s=spec["duration_s"],
                pushes=[Push(**p) for p in spec["pushes"]], weakness=spec["weakness"] or None,
                position_noise=spec["noise"][0], velocity_noise=spec["noise"][1], swap_legs=spec["legs"] == "left",
                random_swap=spec["legs"] == "random")


def _target(spec: dict):
    """An episode's target: its speed, or its condition's speed profile (a schedule starting at that speed)."""
    return spec.get("speed_profile") or spec["speed"]


def _vector_env_for(spec: dict, size: int):
    from gymnasium.vector import AutoresetMode

    from reflexdsl.envs import make_vector

    observation = spec.get("observation", "standard")
    key = (spec["mode"], spec["topology"], observation)
    venv = _VECTOR_ENVS.get(key)
    if venv is None or venv.num_envs < size:
        try:
            venv = make_vector(spec["mode"], size, topology=spec["topology"], record=True,
                               autoreset_mode=AutoresetMode.DISABLED, observation=observation)
        except ValueError as exc:
            raise UserError(str(exc), exit_code=1) from None
        _VECTOR_ENVS.clear()  # one at a time: the walkers of another mode are not needed by this batch's order
        _VECTOR_ENVS[key] = venv
    return venv


def _rows_actor(spec: dict, venv):
    """The batch's actor on many observations at once: None (a = 0, or no action) or the policy's act_rows."""
    if spec["policy"] is None:
        return None
    policy = _policy(spec["policy"])
    if venv.single_action_space.shape != (policy.act_dim,):
        raise UserError(f"{spec['policy']}: the policy gives {policy.act_dim} actions, the env expects "
                        f"{venv.single_action_space.shape[0]}", exit_code=1)
    return policy.act_rows
