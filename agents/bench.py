"""`reflexdsl bench train`: env steps per second during training, updates included, and where the time goes.

Each configuration (number of envs x vectorization x update schedule x torch threads) trains for --steps env
steps in a scratch folder on the walker's reference update schedule (30 minibatches of 256 per 1000 steps, as
depRL) with updates starting after 1000 steps, no evaluation and one final checkpoint, and reports:
overall steps/s, the share of wall time in simulation (vector env step), acting (policy forward),
updates, and the rest (replay, logging, checkpoint), and this process's CPU time per 1000 steps (for
"sync" rows that is all the work, so it does not depend on what else the machine runs; "async" rows
leave out the env workers). All rows come from one run, so their ratios are comparable; record them
in docs/PERFORMANCE.md with the machine and date.
"""

from __future__ import annotations

import argparse
import itertools
import tempfile
import time
from pathlib import Path

DEFAULT_TOPOLOGY = "topologies/h0918_rs2.reflex"


def register_bench(subparsers) -> None:
    parser = subparsers.add_parser("train", help="training throughput: env steps/s and sim vs update time",
                                   description=__doc__.splitlines()[0])
    target = parser.add_mutually_exclusive_group()
    target.add_argument("--mode", choices=("residual", "direct", "dep"), help="the walker (needs reflexdsl.envs)")
    target.add_argument("--env-id", default=None, metavar="ID",
                        help="a Gymnasium env (default Pendulum-v1; Humanoid-v5 is a walker-priced proxy)")
    parser.add_argument("--topology", default=DEFAULT_TOPOLOGY, metavar="T")
    parser.add_argument("--params", default=None, metavar="P")
    parser.add_argument("--speed", type=float, default=1.2, metavar="V")
    parser.add_argument("--steps", type=int, default=6000, metavar="N", help="env steps per configuration")
    parser.add_argument("--envs", default="1,2,4", metavar="K,...", help="numbers of envs to compare")
    parser.add_argument("--vector", default="sync,async", metavar="KIND,...", help="sync and/or async")
    parser.add_argument("--threads", default="1", metavar="N,...", help="torch thread counts to compare")
    parser.add_argument("--schedule", default="rounds,overlap", metavar="KIND,...",
                        help="update schedules to compare: rounds, spread (async envs only), overlap")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from reflexdsl.errors import UserError

    from .threads import setup_torch_threads

    setup_torch_threads(1)
    import torch

    from .config import SCHEDULES, HyperParameters
    from .environments import EnvSpec
    from .trainer import RunOptions, Trainer

    if args.mode:
        spec = EnvSpec(mode=args.mode, topology=args.topology, params=args.params, speed=args.speed)
    else:
        spec = EnvSpec(mode="gym", env_id=args.env_id or "Pendulum-v1")
    try:
        env_counts = [int(k) for k in args.envs.split(",")]
        thread_counts = [int(k) for k in args.threads.split(",")]
    except ValueError:
        raise UserError("--envs and --threads take comma-separated whole numbers, e.g. 1,2,4") from None
    kinds = args.vector.split(",")
    schedules = args.schedule.split(",")
    if (any(kind not in ("sync", "async") for kind in kinds) or any(s not in SCHEDULES for s in schedules)
            or min(env_counts + thread_counts) < 1):
        raise UserError("--vector takes sync and/or async, --schedule some of rounds, spread, overlap; "
                        "--envs and --threads must be positive")
    if args.steps < 2000:
        raise UserError("--steps must be at least 2000 (updates start after 1000 steps)")

    hparams = HyperParameters.for_mode("residual")  # the walker's schedule, whatever the env
    hparams.mpo.steps_before_batches = 1000
    hparams.mpo.replay_size = args.steps
    print(f"bench train: {spec.describe()}, {args.steps} steps per row, schedule "
          f"{hparams.mpo.batch_iterations}x{hparams.mpo.batch_size} per {hparams.mpo.steps_between_batches} steps")
    header = f"{'envs':>4} {'vector':>6} {'sched':>6} {'thr':>3} {'steps/s':>8} {'sim%':>5} {'act%':>5} {'upd%':>5} {'rest%':>5} " \
             f"{'sim steps/s':>11} {'ms/minibatch':>12} {'cpu s/1k steps':>14} {'sim cpu':>7} {'upd cpu':>7}"
    print(header)
    for n_envs, kind, schedule, threads in itertools.product(env_counts, kinds, schedules, thread_counts):
        if (kind == "async" and n_envs < 2) or (schedule == "spread" and kind == "sync"):
            continue
        torch.set_num_threads(threads)
        with tempfile.TemporaryDirectory(prefix="reflexdsl-bench-") as scratch:
            options = RunOptions(steps=args.steps, n_envs=n_envs, vectorization=kind, schedule=schedule, eval_every=0,
                                 checkpoint_every=10**12, log_every=0, progress=False, tensorboard=False)
            trainer = Trainer(Path(scratch), spec, hparams, options)
            cpu_start = time.process_time()
            summary = trainer.train()
            cpu = time.process_time() - cpu_start
        timers = summary["session"]["timers_s"]
        total = timers["total"]
        shares = {name: 100 * timers[name] / total for name in ("sim", "act", "update")}
        rest = 100 - sum(shares.values())  # "overlap": the shares overlap, so this can go below 0
        # "overlap": upd% is the loop's wait for the background thread; ms/minibatch is the thread's own time
        update_wall = timers["update_background"] if schedule == "overlap" else timers["update"]
        per_batch = 1e3 * update_wall / max(summary["updates"], 1)
        print(f"{n_envs:>4} {kind:>6} {schedule:>6} {threads:>3} {summary['session']['steps_per_s']:>8.0f} {shares['sim']:>5.1f} "
              f"{shares['act']:>5.1f} {shares['update']:>5.1f} {rest:>5.1f} {summary['steps'] / timers['sim']:>11.0f} "
              f"{per_batch:>12.2f} {1000 * cpu / summary['steps']:>14.3f} "
              f"{1000 * timers['sim_cpu'] / summary['steps']:>7.3f} {1000 * timers['update_cpu'] / summary['steps']:>7.3f}")
    return 0
