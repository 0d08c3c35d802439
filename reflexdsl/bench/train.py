"""Env steps per second during training, updates included, and where the time goes.

Each configuration (number of envs x vectorization x update schedule x torch threads) trains for `steps` env
steps in a scratch folder on the walker's reference update schedule (30 minibatches of 256 per 1000 steps, as
depRL) with updates starting after 1000 steps, no evaluation and one final checkpoint, and reports:
overall steps/s, the share of wall time in simulation (vector env step), acting (policy forward),
updates, and the rest (replay, logging, checkpoint), and this process's CPU time per 1000 steps (for
"sync" rows that is all the work, so it does not depend on what else the machine runs; "async" rows
leave out the env workers). All rows come from one run, so their ratios are comparable.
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


@dataclass
class TrainRow:
    envs: int
    vector: str  # "sync" or "async"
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
