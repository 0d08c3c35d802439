"""Env steps per second during training, updates included, and where the time goes.

Each configuration (number of envs x vectorization x update schedule x torch threads) trains for `steps` env
steps in a scratch folder on the walker's reference update schedule (30 minibatches of 256 per 1000 steps, as
depRL) with updates starting after 1000 steps, no evaluation and one final checkpoint, and reports:
overall steps/s, the share of wall time in simulation (vector env step), acting (policy forward),
updates, and the rest (replay, logging, checkpoint), and this process's CPU time per 1000 steps (for
"sync" rows that is all the work, so it does not depend on what else the machine runs; "async" rows
leave out the env workers). All rows come from one run, so their ratios are comparable.

`measure_breakdown` times one minibatch update phase by phase (agents/mpo.py's PhaseClock, in this process's
CPU time) on random transitions of the env's sizes, and the reference update (agents/mpo_reference.py, the
update as first written) side by side with it.
"""

from __future__ import annotations

import itertools
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

# updates start after this many steps, so a short benchmark row still measures them
STEPS_BEFORE_BATCHES = 1000
BREAKDOWN_REPLAY = 10_000  # random transitions the breakdown's minibatches are drawn from


@dataclass
class TrainRow:
    envs: int
    vector: str  # "sync", "async" or "batch"
    schedule: str
    threads: int
    steps_per_s: float
    sim_pct: float  # shares of wall time: simulation, acting, updates, the rest
    act_pct: float
    update_pct: float
    rest_pct: float  # "overlap": the shares overlap, so this can go below 0
    sim_steps_per_s: float
    ms_per_minibatch: float  # "overlap": the background thread's own time
    cpu_s_per_1k_steps: float
    sim_cpu_s_per_1k_steps: float
    update_cpu_s_per_1k_steps: float


@dataclass
class UpdateBreakdown:
    obs_dim: int
    act_dim: int
    batch_size: int
    action_samples: int
    critic_target_samples: int
    hidden_sizes: list[int]
    threads: int
    updates: int  # minibatch updates per round, of each implementation
    rounds: int  # the two implementations alternate; each one's fastest round counts
    # CPU ms of this process (nothing else runs in it meanwhile), so other jobs on the machine count less
    update_ms: float  # per minibatch update, replay sampling included, agents/mpo.py
    reference_ms: float  # the same for the reference update, agents/mpo_reference.py
    identical: bool  # both agents' parameters, optimizer moments and statistics bit-identical at the end
    phases_ms: dict[str, float]  # ms per update in each phase, from the fastest round of agents/mpo.py


def bench_hyperparameters(steps: int):
    """The walker's update schedule (whatever the env), updates from step STEPS_BEFORE_BATCHES, a replay that
    holds the whole run."""
    from reflexdsl.agents.config import HyperParameters

    hparams = HyperParameters.for_mode("residual")
    hparams.mpo.steps_before_batches = STEPS_BEFORE_BATCHES
    hparams.mpo.replay_size = steps
    return hparams


def configurations(envs: list[int], vectors: list[str], schedules: list[str],
                   threads: list[int]) -> Iterator[tuple[int, str, str, int]]:
    """Every (envs, vector, schedule, threads) that can run: async needs 2+ envs."""
    for n_envs, vector, schedule, n_threads in itertools.product(envs, vectors, schedules, threads):
        if not (vector == "async" and n_envs < 2):
            yield n_envs, vector, schedule, n_threads


def measure_train(spec, steps: int, envs: list[int], vectors: list[str], schedules: list[str],
                  threads: list[int]) -> Iterator[TrainRow]:
    """Train each configuration for `steps` steps of the env `spec` (an agents EnvSpec); one row at a time (each
    takes seconds)."""
    from reflexdsl.agents.threads import setup_torch_threads

    setup_torch_threads(1)
    import torch

    from reflexdsl.agents.trainer import RunOptions, Trainer

    hparams = bench_hyperparameters(steps)
    for n_envs, vector, schedule, n_threads in configurations(envs, vectors, schedules, threads):
        torch.set_num_threads(n_threads)
        with tempfile.TemporaryDirectory(prefix="reflexdsl-bench-") as scratch:
            options = RunOptions(steps=steps, n_envs=n_envs, vectorization=vector, schedule=schedule, eval_every=0,
                                 checkpoint_every=10**12, log_every=0, progress=False, tensorboard=False)
            trainer = Trainer(Path(scratch), spec, hparams, options)
            cpu_start = time.process_time()
            summary = trainer.train()
            cpu = time.process_time() - cpu_start
        yield _row(n_envs, vector, schedule, n_threads, summary, cpu)


def _row(n_envs: int, vector: str, schedule: str, n_threads: int, summary: dict, cpu: float) -> TrainRow:
    timers = summary["session"]["timers_s"]
    total, done = timers["total"], summary["steps"]
    shares = {name: 100 * timers[name] / total for name in ("sim", "act", "update")}
    # "overlap": the update share is the loop's wait for the background thread; time a minibatch by the thread
    update_wall = timers["update_background"] if schedule == "overlap" else timers["update"]
    return TrainRow(
        envs=n_envs, vector=vector, schedule=schedule, threads=n_threads,
        steps_per_s=summary["session"]["steps_per_s"], sim_pct=shares["sim"], act_pct=shares["act"],
        update_pct=shares["update"], rest_pct=100 - sum(shares.values()), sim_steps_per_s=done / timers["sim"],
        ms_per_minibatch=1e3 * update_wall / max(summary["updates"], 1), cpu_s_per_1k_steps=1000 * cpu / done,
        sim_cpu_s_per_1k_steps=1000 * timers["sim_cpu"] / done,
        update_cpu_s_per_1k_steps=1000 * timers["update_cpu"] / done)


def measure_breakdown(spec, hparams, threads: int = 1, updates: int = 30, rounds: int = 5,
                      seed: int = 0) -> UpdateBreakdown:
    """Two agents from one seed for the sizes of the env `spec` (an agents EnvSpec), each drawing minibatches of
    one replay of random transitions with its own copy of one generator: one updated by MPO.update with a
    PhaseClock, the other by the reference update; the rounds alternate which goes first."""
    from reflexdsl.agents.threads import setup_torch_threads

    setup_torch_threads(threads)
    import numpy as np
    import torch

    from reflexdsl.agents.environments import check_spaces, make_env
    from reflexdsl.agents.mpo import MPO, PhaseClock
    from reflexdsl.agents.mpo_reference import identical_states, reference_update
    from reflexdsl.agents.replay import ReplayBuffer
    from reflexdsl.agents.trainer import keep_freed_memory_in_heap

    env = make_env(spec)
    try:
        obs_dim, act_dim = check_spaces(env.observation_space, env.action_space)
    finally:
        env.close()
    keep_freed_memory_in_heap()  # as the trainer does
    mpo = hparams.mpo
    # stored as one vector step of BREAKDOWN_REPLAY envs
    replay = ReplayBuffer(BREAKDOWN_REPLAY, obs_dim, act_dim, n_envs=BREAKDOWN_REPLAY, discount=mpo.discount)
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(BREAKDOWN_REPLAY, obs_dim)).astype(np.float32)
    replay.store(obs, rng.normal(size=(BREAKDOWN_REPLAY, act_dim)).astype(np.float32),
                 rng.normal(size=BREAKDOWN_REPLAY).astype(np.float32),
                 rng.normal(size=(BREAKDOWN_REPLAY, obs_dim)).astype(np.float32),
                 rng.random(BREAKDOWN_REPLAY) < 0.01, np.zeros(BREAKDOWN_REPLAY, bool))
    fast, reference = MPO(obs_dim, act_dim, mpo, seed), MPO(obs_dim, act_dim, mpo, seed)
    for agent in (fast, reference):
        agent.normalizer.record(obs)
        agent.normalizer.commit()
    runs = {"fast": (fast, fast.update, np.random.default_rng(seed + 1)),
            "reference": (reference, lambda batch, agent=reference: reference_update(agent, batch),
                          np.random.default_rng(seed + 1))}
    stats = {name: [] for name in runs}

    def one_round(name: str) -> tuple[float, dict[str, float]]:
        agent, update, batch_rng = runs[name]
        agent.clock = clock = PhaseClock(time.process_time)
        start = time.process_time()
        for _ in range(updates):
            sample_start = time.process_time()
            batch = replay.sample(mpo.batch_size, batch_rng)
            clock.seconds["replay sample"] += time.process_time() - sample_start
            stats[name].append(update(batch))
        return time.process_time() - start, dict(clock.seconds)

    one_round("fast"), one_round("reference")  # warm-up: first-touch allocations, lazy inits
    best = {name: (float("inf"), {}) for name in runs}
    for index in range(rounds):
        for name in (("fast", "reference") if index % 2 == 0 else ("reference", "fast")):
            best[name] = min(best[name], one_round(name), key=lambda run: run[0])
    identical = stats["fast"] == stats["reference"] and identical_states(fast.state_dict(), reference.state_dict())
    fast_s, phases = best["fast"]
    return UpdateBreakdown(
        obs_dim=obs_dim, act_dim=act_dim, batch_size=mpo.batch_size, action_samples=mpo.action_samples,
        critic_target_samples=mpo.critic_target_samples, hidden_sizes=list(mpo.hidden_sizes),
        threads=torch.get_num_threads(), updates=updates, rounds=rounds, update_ms=1e3 * fast_s / updates,
        reference_ms=1e3 * best["reference"][0] / updates, identical=identical,
        phases_ms={phase: 1e3 * seconds / updates for phase, seconds in phases.items()})

