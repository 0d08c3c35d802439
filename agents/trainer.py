"""The training loop: K vectorized envs, one batched policy, MPO updates on an update schedule
(agents/schedules.py: "rounds", the reference, or "overlap"), DEP mixing in "dep" mode, periodic
deterministic evaluation, logs and checkpoints.

Step counting follows the reference: `steps` is transitions summed over all envs. A checkpoint holds
everything needed to continue from the same step: networks, targets, optimizers, duals, normalizer, counters, RNG states,
DEP state and (optionally) the replay buffer. The envs themselves are not saved: a resumed run starts
fresh episodes.
"""

from __future__ import annotations

import collections
import ctypes
import dataclasses
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from reflexdsl.envs.observation import lengths_block
from reflexdsl.fileio import write_json_atomic

from . import checkpoint as ckpt
from .config import DEVICES, EVAL_SEED_OFFSET, WALKER_MODES, HyperParameters
from .dep import DEP, DEPSwitch
from .environments import (
    WALKER_STEP_S,
    ActionMap,
    EnvSpec,
    check_spaces,
    make_env,
    make_vector_env,
)
from .evaluation import env_step_seconds, run_episodes
from .logger import RunLogger
from .mpo import MPO
from .replay import ReplayBuffer
from .schedules import SCHEDULE_TYPES

RECENT_EPISODES = 10


@dataclass
class RunOptions:
    steps: int
    n_envs: int = 1
    seed: int = 0
    vectorization: str = "sync"  # or "async", "batch", "ray" (agents/environments.py make_vector_env)
    ray_actors: int | None = None  # "ray": the actors the envs are split over (None: as many as Ray offers CPUs)
    device: str = "cpu"  # the learner's torch device, "cpu" or "cuda" (the envs are always on the CPU)
    schedule: str = "rounds"  # or "overlap" (agents/schedules.py)
    eval_every: int = 10_000
    eval_episodes: int = 3
    checkpoint_every: int = 50_000
    log_every: int = 5_000
    save_replay: bool = False
    keep_checkpoints: int = 2
    progress: bool | None = None  # None: tqdm shows the bar only on a terminal
    tensorboard: bool = True
    init_from: str | None = None  # checkpoint whose learned state a fresh run started from (Trainer.warm_start)

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        if data["ray_actors"] is None:  # not a ray run: its config reads as before the option existed
            data.pop("ray_actors")
        return data


@dataclass
class Counters:
    steps: int = 0
    episodes: int = 0
    updates: int = 0  # minibatch updates
    last_update_step: int = 0
    updates_from_step: int = 0  # no updates before this step (fresh: steps_before_batches)
    next_eval_step: int = 0
    next_checkpoint_step: int = 0


@dataclass
class Timers:
    """Wall seconds spent in each part of the loop (for logs and `reflexdsl bench train`), and this
    process's CPU seconds for simulation and updates (all of the simulation with sync envs; with async
    envs only the hand-over to the workers), which do not depend on what else the machine runs."""

    sim: float = 0.0
    act: float = 0.0
    update: float = 0.0  # "overlap": only the time the loop waited for the background group
    update_background: float = 0.0  # "overlap": wall time of the background groups themselves
    sim_cpu: float = 0.0
    update_cpu: float = 0.0
    eval: float = 0.0
    checkpoint: float = 0.0
    total: float = 0.0

    def shares(self) -> dict[str, float]:
        if self.total <= 0:
            return {}
        names = ["sim", "act", "update", "eval", "checkpoint"] + (["update_background"] if self.update_background else [])
        return {f"share_{name}": getattr(self, name) / self.total for name in names}


class Trainer:
    """`ray_address`: with vectorization "ray", the cluster to sample on (None: RAY_ADDRESS if set, else a local
    Ray started here); not a run option, since a resumed run may sample elsewhere."""

    def __init__(self, run_dir: Path, spec: EnvSpec, hparams: HyperParameters, options: RunOptions,
                 ray_address: str | None = None):
        self.run_dir = Path(run_dir)
        self.spec = spec
        self.hparams = hparams
        self.options = options
        if options.schedule not in SCHEDULE_TYPES:  # e.g. a run saved with the removed "spread" schedule
            raise ValueError(f"unknown update schedule {options.schedule!r} (known: {', '.join(SCHEDULE_TYPES)})")
        options.device = resolve_device(options.device)
        keep_freed_memory_in_heap()
        self.envs = make_vector_env(spec, options.n_envs, options.vectorization, actors=options.ray_actors,
                                    address=ray_address)
        if options.vectorization == "ray":
            options.ray_actors = self.envs.actors  # the number Ray offered, recorded in config.json
        try:
            self.obs_dim, self.act_dim = check_spaces(self.envs.single_observation_space,
                                                      self.envs.single_action_space)
        except ValueError:
            self.envs.close()
            raise
        # DEP's sensor: the fiber lengths, one per muscle, the first block of the walker's observation
        self._lengths = lengths_block(self.act_dim)
        if spec.mode == "dep" and self.obs_dim < self._lengths.stop:
            self.envs.close()
            raise ValueError(f"DEP needs one fiber-length sensor per muscle, the env has {self.act_dim} actions")
        space = self.envs.single_action_space
        self.action_map = ActionMap(spec.action_map, space.low, space.high)
        mpo = hparams.mpo
        self.agent = MPO(self.obs_dim, self.act_dim, mpo, seed=options.seed, device=options.device)
        self.replay = ReplayBuffer(mpo.replay_size, self.obs_dim, self.act_dim, options.n_envs, mpo.n_step,
                                   mpo.discount)
        self.rng = np.random.default_rng(options.seed)
        self.dep = self.switch = None
        if spec.mode == "dep":
            self.dep = DEP(options.n_envs, self.act_dim, hparams.dep)
            self.switch = DEPSwitch(hparams.dep, np.random.default_rng([options.seed, 1]))
        self.counters = Counters(updates_from_step=mpo.steps_before_batches,
                                 next_checkpoint_step=options.checkpoint_every)
        self.timers = Timers()
        self.eval_env = None
        self.last_eval: dict[str, float] = {}
        self.recent = collections.deque(maxlen=RECENT_EPISODES)  # (return, length) of finished episodes
        self.schedule = SCHEDULE_TYPES[options.schedule](self.agent, self.replay, self.rng, mpo, self.counters,
                                                         self.timers, options.seed)
        self.dep_steps = 0  # vector steps in which DEP acted since the last log row
        self.logged_at = (0, time.perf_counter())
        self.resumed = False
        self.last_checkpoint: Path | None = None

    # ---- checkpoints

    def payload(self) -> dict[str, Any]:
        return {
            "format": 1,
            "env": self.spec.to_dict(),
            "hyperparameters": self.hparams.to_dict(),
            "options": self.options.to_dict(),
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "action_map": self.action_map.to_dict(),
            "counters": dataclasses.asdict(self.counters),
            "agent": self.agent.state_dict(),
            "rng": self.rng.bit_generator.state,
            "dep": None if self.dep is None else self.dep.state_dict(),
            "switch": None if self.switch is None else {
                **self.switch.state_dict(), "rng": self.switch.rng.bit_generator.state},
            "replay": self.replay.state_dict() if self.options.save_replay else None,
            "acting_generator": self.schedule.state(),
        }

    def restore(self, payload: dict[str, Any]) -> None:
        """Continue from a checkpoint of this run (same env, hyperparameters and number of envs)."""
        self.agent.load_state_dict(payload["agent"])
        # in place: the schedule holds the counters; update_credit was the removed "spread" schedule's
        for name, value in payload["counters"].items():
            if name != "update_credit":
                setattr(self.counters, name, value)
        self.rng.bit_generator.state = payload["rng"]
        self.schedule.refresh_actor()
        self.schedule.load_state(payload.get("acting_generator"))
        if self.dep is not None:
            self.dep.load_state_dict(payload["dep"])
            self.switch.load_state_dict(payload["switch"])
            self.switch.rng.bit_generator.state = payload["switch"]["rng"]
        if payload.get("replay") is not None:
            self.replay.load_state_dict(payload["replay"])
        else:  # refill before learning resumes, so the first minibatches are not drawn from a handful
            self.counters.updates_from_step = max(self.counters.updates_from_step,
                                                  self.counters.steps + self.hparams.mpo.steps_before_batches)
        self.resumed = True

    def warm_start(self, payload: dict[str, Any]) -> None:
        """Start this fresh run from another run's learned state (MPO.load_learned_state): e.g. fine-tune a
        trained policy under another reward, speed or scenario. The optimizers start afresh with this run's
        learning rates; counters, replay and exploration are this run's own, so steps_before_batches and
        actor_delay_steps apply again and give the critic time to learn the new returns first."""
        mode = payload["env"]["mode"]
        if mode != self.spec.mode:
            raise ValueError(f"it was trained in mode {mode}, this run is {self.spec.mode}")
        if (payload["obs_dim"], payload["act_dim"]) != (self.obs_dim, self.act_dim):
            raise ValueError(f"it has {payload['obs_dim']} observations and {payload['act_dim']} actions, this "
                             f"env {self.obs_dim} and {self.act_dim}")
        if payload["action_map"] != self.action_map.to_dict():
            raise ValueError("its actions map onto the env differently (another residual scale or action range)")
        try:
            self.agent.load_learned_state(payload["agent"])
        except (RuntimeError, KeyError, TypeError) as exc:  # networks of another shape (--set mpo.hidden_sizes)
            raise ValueError(f"its networks do not fit this run's: {str(exc).splitlines()[0]}") from None
        self.schedule.refresh_actor()

    def save_checkpoint(self) -> Path:
        self.schedule.finish()
        path = ckpt.checkpoint_path(self.run_dir, self.counters.steps)
        if path == self.last_checkpoint:  # nothing happened since it was written
            return path
        start = time.perf_counter()
        ckpt.save_checkpoint(path, self.payload())
        self.last_checkpoint = path
        ckpt.prune_checkpoints(self.run_dir, self.options.keep_checkpoints)
        self.timers.checkpoint += time.perf_counter() - start
        return path

    # ---- the loop

    def train(self) -> dict[str, Any]:
        options, counters = self.options, self.counters
        logger = RunLogger(self.run_dir, tensorboard=options.tensorboard)
        if self.resumed:
            logger.truncate_after(counters.steps)
        # a fresh run starts its episodes from `seed`; a resumed one from new seeds
        obs, _ = self.envs.reset(seed=options.seed + counters.steps)
        episode_return = np.zeros(options.n_envs)
        episode_length = np.zeros(options.n_envs, dtype=np.int64)
        bar = tqdm(total=options.steps, initial=counters.steps, unit="step", unit_scale=True,
                   dynamic_ncols=True, mininterval=1.0, disable=None if options.progress is None else not
                   options.progress, file=sys.stderr)
        start = time.perf_counter()
        self.session_start_step = counters.steps
        self.logged_at = (counters.steps, start)
        try:
            if options.eval_every > 0 and counters.steps >= counters.next_eval_step:
                self.evaluate(logger, bar)
            while counters.steps < options.steps:
                obs, episode_return, episode_length = self._step(obs, episode_return, episode_length, bar)
                self.schedule.after_step()
                if options.eval_every > 0 and counters.steps >= counters.next_eval_step:
                    self.evaluate(logger, bar)
                if options.log_every > 0 and counters.steps - self.logged_at[0] >= options.log_every:
                    self.timers.total = time.perf_counter() - start
                    self._log_train(logger)
                if options.checkpoint_every > 0 and counters.steps >= counters.next_checkpoint_step:
                    # advanced first, so that a run resumed from this checkpoint does not write it again
                    counters.next_checkpoint_step = _next_multiple(counters.steps, options.checkpoint_every)
                    self.save_checkpoint()
            if options.eval_every > 0 and self.last_eval.get("step") != counters.steps:
                self.evaluate(logger, bar)
            self.schedule.finish()  # the last background group belongs to this session's time
            self.timers.total = time.perf_counter() - start
            if counters.steps != self.logged_at[0]:
                self._log_train(logger)
            final_checkpoint = self.save_checkpoint()
        except KeyboardInterrupt:
            bar.close()
            path = self.save_checkpoint()  # waits for a background group first
            print(f"interrupted at step {counters.steps}; saved {path}", file=sys.stderr)
            raise
        finally:
            bar.close()
            logger.close()
            self.close()
        summary = self.summary(final_checkpoint)
        write_json_atomic(self.run_dir / "summary.json", summary)
        return summary

    def _step(self, obs, episode_return, episode_length, bar):
        counters = self.counters
        t0 = time.perf_counter()
        self.agent.normalizer.record(obs)
        actions = self._actions(obs)
        t1 = time.perf_counter()
        c1 = self.schedule.cpu_clock()
        next_obs, rewards, terminated, truncated, info = self.envs.step(self.action_map(actions))
        t2 = time.perf_counter()
        c2 = self.schedule.cpu_clock()
        ended = terminated | truncated
        true_next = next_obs
        if "_final_obs" in info and np.any(info["_final_obs"]):
            true_next = next_obs.copy()
            for env in np.flatnonzero(info["_final_obs"]):
                true_next[env] = info["final_obs"][env]
        self.replay.store(obs, actions, rewards, true_next, terminated, ended)
        episode_return = episode_return + rewards
        episode_length = episode_length + 1
        for env in np.flatnonzero(ended):
            self.recent.append((float(episode_return[env]), int(episode_length[env])))
            counters.episodes += 1
        if np.any(ended):
            episode_return = np.where(ended, 0.0, episode_return)
            episode_length = np.where(ended, 0, episode_length)
            last_return, last_length = self.recent[-1]
            bar.set_postfix_str(f"ep_return={last_return:.1f} ep_len={last_length}", refresh=False)
        counters.steps += len(obs)
        bar.update(len(obs))
        self.timers.act += t1 - t0
        self.timers.sim += t2 - t1
        self.timers.sim_cpu += c2 - c1
        return next_obs, episode_return, episode_length

    def _actions(self, obs: np.ndarray) -> np.ndarray:
        if self.switch is None:
            return self._policy_actions(obs)
        source = self.switch.choose(self.counters.steps, self.counters.episodes)
        if source == DEPSwitch.POLICY_ONLY:
            return self._policy_actions(obs)
        dep_actions = self.dep.step(obs[:, self._lengths])
        if source == DEPSwitch.DEP:
            self.dep_steps += 1
            return dep_actions
        return self._policy_actions(obs)

    def _policy_actions(self, obs: np.ndarray) -> np.ndarray:
        return self.schedule.act(obs)

    def evaluate(self, logger: RunLogger, bar) -> dict[str, float]:
        self.schedule.finish()
        start = time.perf_counter()
        if self.eval_env is None:
            self.eval_env = make_env(self.spec)
        step_s = env_step_seconds(self.eval_env, self.spec.mode in WALKER_MODES, WALKER_STEP_S)
        policy = lambda obs: self.action_map(self.agent.act(obs[None], deterministic=True)[0])  # noqa: E731
        result = run_episodes(self.eval_env, policy, self.options.eval_episodes,
                              self.options.seed + EVAL_SEED_OFFSET, step_s)
        counters = self.counters
        self.last_eval = {"step": counters.steps, **result}
        logger.write("eval", counters.steps, result)
        logger.flush()
        line = f"eval @ {counters.steps}: return {result['return']:.1f} length {result['length']:.0f}"
        if "survival_s" in result:
            line += f" survival {result['survival_s']:.2f} s"
        if "speed" in result:
            line += f" speed {result['speed']:.3f} m/s"
        bar.write(line, file=sys.stderr)
        counters.next_eval_step = _next_multiple(counters.steps, self.options.eval_every)
        self._keep_best(result)
        self.timers.eval += time.perf_counter() - start
        return result

    def _keep_best(self, result: dict[str, float]) -> None:
        """Keep the checkpoint of the best deterministic evaluation as RUN_DIR/best.ckpt (+ best.json):
        off-policy training can lose a good policy later (a checkpoint that is pruned is gone)."""
        best_file = self.run_dir / "best.json"
        best = json.loads(best_file.read_text()) if best_file.exists() else None
        if best is not None and best.get("return", -math.inf) >= result["return"]:
            return
        ckpt.save_checkpoint(self.run_dir / "best.ckpt", self.payload())
        write_json_atomic(best_file, {"step": self.counters.steps, **result})

    def _log_train(self, logger: RunLogger) -> None:
        counters = self.counters
        now = time.perf_counter()
        steps_then, time_then = self.logged_at
        row: dict[str, float] = {
            "steps_per_s": (counters.steps - steps_then) / max(now - time_then, 1e-9),
            "episodes": counters.episodes, "updates": counters.updates,
        }
        if self.recent:
            row["episode_return"] = float(np.mean([r for r, _ in self.recent]))
            row["episode_length"] = float(np.mean([n for _, n in self.recent]))
        if self.dep is not None:
            vector_steps = max((counters.steps - steps_then) / self.options.n_envs, 1)
            row["dep_share"] = self.dep_steps / vector_steps
            self.dep_steps = 0
        row.update(self.timers.shares())
        row.update(self.schedule.update_stats)
        logger.write("train", counters.steps, row)
        logger.flush()
        self.logged_at = (counters.steps, now)

    def summary(self, checkpoint: Path) -> dict[str, Any]:
        total = self.timers.total
        session_steps = self.counters.steps - self.session_start_step
        return {
            "env": self.spec.to_dict(), "steps": self.counters.steps, "episodes": self.counters.episodes,
            "updates": self.counters.updates, "n_envs": self.options.n_envs,
            "vectorization": self.options.vectorization, "device": self.options.device, "resumed": self.resumed,
            "session": {"steps": session_steps, "wall_s": total,
                        "steps_per_s": session_steps / total if total > 0 else None,
                        "timers_s": dataclasses.asdict(self.timers)},
            "last_eval": self.last_eval,
            "checkpoint": str(checkpoint.relative_to(self.run_dir)),
        }

    def close(self) -> None:
        self.schedule.close()
        try:
            self.envs.close()
        except Exception:  # a worker already gone (Ctrl-C reaches the whole process group)
            pass
        if self.eval_env is not None:
            self.eval_env.close()


def write_run_config(run_dir: Path, spec: EnvSpec, hparams: HyperParameters, options: RunOptions) -> None:
    write_json_atomic(Path(run_dir) / "config.json", {
        "env": spec.to_dict(), "hyperparameters": hparams.to_dict(), "options": options.to_dict(),
        "versions": {"torch": torch.__version__, "numpy": np.__version__, "python": sys.version.split()[0]},
    })


def read_run_config(run_dir: Path) -> dict[str, Any]:
    return json.loads((Path(run_dir) / "config.json").read_text())


def resolve_device(choice: str) -> str:
    """The learner's torch device for a `--device` choice: "cpu", "cuda" (ValueError when torch finds no CUDA
    device) or "auto" (cuda when torch finds one, else cpu)."""
    if choice not in DEVICES:
        raise ValueError(f"device must be one of {', '.join(DEVICES)}, got {choice!r}")
    if choice == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if choice == "cuda" and not torch.cuda.is_available():
        build = "a CPU-only build" if torch.version.cuda is None else f"built for CUDA {torch.version.cuda}"
        raise ValueError(f"device cuda: torch {torch.__version__} ({build}) finds no CUDA device here")
    return choice


def keep_freed_memory_in_heap() -> None:
    """Stop glibc from returning torch's multi-MB activation buffers to the OS after every op.

    With the default (dynamic) mmap threshold, each (N*B, 256) intermediate of an MPO update is
    mmap'ed, page-faulted in and unmapped again; keeping them in the heap made updates ~1.4x faster on
    this machine (docs/PERFORMANCE.md). A no-op where glibc's mallopt is unavailable.
    """
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return
    m_trim_threshold, m_mmap_threshold = -1, -3
    libc.mallopt(m_mmap_threshold, 1 << 30)
    libc.mallopt(m_trim_threshold, 1 << 30)


def _next_multiple(step: int, interval: int) -> int:
    return (step // interval + 1) * interval

