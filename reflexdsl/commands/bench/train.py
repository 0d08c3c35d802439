"""`reflexdsl bench train`: training throughput, env steps/s and where the time goes (sim, act, updates)."""

from __future__ import annotations

import argparse
import dataclasses

from reflexdsl.agents.config import WALKER_MODES
from reflexdsl.bench import train as bench
from reflexdsl.errors import UserError
from reflexdsl.resources import DEFAULT_TOPOLOGY

from .output import add_json_option, machine_line, print_json

COLUMNS = (  # (header, field, format): one table row per configuration
    ("envs", "envs", ">4"), ("vector", "vector", ">6"), ("sched", "schedule", ">6"), ("thr", "threads", ">3"),
    ("steps/s", "steps_per_s", ">8.0f"), ("sim%", "sim_pct", ">5.1f"), ("act%", "act_pct", ">5.1f"),
    ("upd%", "update_pct", ">5.1f"), ("rest%", "rest_pct", ">5.1f"), ("sim steps/s", "sim_steps_per_s", ">11.0f"),
    ("ms/minibatch", "ms_per_minibatch", ">12.2f"), ("cpu s/1k steps", "cpu_s_per_1k_steps", ">14.3f"),
    ("sim cpu", "sim_cpu_s_per_1k_steps", ">7.3f"), ("upd cpu", "update_cpu_s_per_1k_steps", ">7.3f"))


@dataclasses.dataclass
class TrainBench:
    env: str
    steps: int
    schedule: str  # the update schedule every row trains on
    machine: dict
    rows: list[bench.TrainRow]
    breakdown: bench.UpdateBreakdown | None = None  # --breakdown


def register(subparsers) -> None:
    parser = subparsers.add_parser("train", help="training throughput: env steps/s and sim vs update time",
                                   description=bench.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    target = parser.add_mutually_exclusive_group()
    target.add_argument("--mode", choices=WALKER_MODES, help="the walker")
    target.add_argument("--env-id", default=None, metavar="ID",
                        help="a Gymnasium env (default Pendulum-v1; Humanoid-v5 is a walker-priced proxy)")
    parser.add_argument("--topology", default=str(DEFAULT_TOPOLOGY), metavar="T")
    parser.add_argument("--params", default=None, metavar="P")
    parser.add_argument("--speed", type=float, default=1.2, metavar="V")
    parser.add_argument("--steps", type=int, default=6000, metavar="N", help="env steps per configuration")
    parser.add_argument("--envs", default="1,2,4", metavar="K,...", help="numbers of envs to compare")
    parser.add_argument("--vector", default="sync,async", metavar="KIND,...", help="some of sync, async, batch (batch: the walker only)")
    parser.add_argument("--threads", default="1", metavar="N,...", help="torch thread counts to compare")
    parser.add_argument("--schedule", default="rounds,overlap", metavar="KIND,...",
                        help="update schedules to compare (agents/config.py's SCHEDULES)")
    parser.add_argument("--breakdown", action="store_true",
                        help="first time one minibatch update phase by phase, beside the reference update "
                             "(agents/mpo_reference.py), on random transitions of the env's sizes")
    parser.add_argument("--breakdown-updates", type=int, default=30, metavar="N",
                        help="updates per breakdown round (default 30, one group)")
    parser.add_argument("--breakdown-rounds", type=int, default=5, metavar="R",
                        help="rounds per implementation, alternating; the fastest counts (default 5)")
    add_json_option(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from reflexdsl.agents.config import SCHEDULES
    from reflexdsl.agents.environments import EnvSpec
    from reflexdsl.bench.machine import describe_machine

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
    if (any(kind not in ("sync", "async", "batch") for kind in kinds) or any(s not in SCHEDULES for s in schedules)
            or min(env_counts + thread_counts) < 1):
        raise UserError(f"--vector takes some of sync, async, batch, --schedule some of {', '.join(SCHEDULES)}; "
                        "--envs and --threads must be positive")
    if min(args.breakdown_updates, args.breakdown_rounds) < 1:
        raise UserError("--breakdown-updates and --breakdown-rounds must be positive")
    if args.steps < 2 * bench.STEPS_BEFORE_BATCHES:
        raise UserError(f"--steps must be at least {2 * bench.STEPS_BEFORE_BATCHES} (updates start after "
                        f"{bench.STEPS_BEFORE_BATCHES} steps)")
    mpo = bench.bench_hyperparameters(args.steps).mpo
    import torch

    result = TrainBench(spec.describe(), args.steps,
                        f"{mpo.batch_iterations}x{mpo.batch_size} per {mpo.steps_between_batches} steps",
                        {**describe_machine(), "torch": torch.__version__}, [])
    if args.breakdown:
        result.breakdown = bench.measure_breakdown(spec, bench.bench_hyperparameters(args.steps), thread_counts[0],
                                                   args.breakdown_updates, args.breakdown_rounds)
    rows = bench.measure_train(spec, args.steps, env_counts, kinds, schedules, thread_counts)
    if args.json:
        result.rows = list(rows)
        print_json("train", result)
        return 0
    print(f"bench train: {result.env}, {result.steps} steps per row, schedule {result.schedule}")
    print(machine_line(result.machine))
    if result.breakdown is not None:
        print_breakdown(result.breakdown)
    print(" ".join(f"{header:{fmt.split('.')[0].rstrip('f')}}" for header, _, fmt in COLUMNS))
    for row in rows:  # printed as each configuration finishes
        print(" ".join(f"{getattr(row, name):{fmt}}" for _, name, fmt in COLUMNS), flush=True)
    return 0


def print_breakdown(breakdown: bench.UpdateBreakdown) -> None:
    b = breakdown
    print(f"update breakdown: obs {b.obs_dim}, act {b.act_dim}, batch {b.batch_size}, N {b.action_samples} "
          f"(critic target {b.critic_target_samples}), hidden {'x'.join(map(str, b.hidden_sizes))}, "
          f"{b.threads} thread(s); CPU time, fastest of {b.rounds} alternating rounds of {b.updates} updates each")
    print(f"  reference update (agents/mpo_reference.py) {b.reference_ms:7.2f} ms")
    print(f"  update (agents/mpo.py)                     {b.update_ms:7.2f} ms   {b.reference_ms / b.update_ms:.2f}x, "
          f"{'bit-identical' if b.identical else 'NOT identical'} states and statistics")
    print(f"  {'phase':<16} {'ms':>6} {'share':>6}")
    for phase, ms in b.phases_ms.items():
        print(f"  {phase:<16} {ms:6.2f} {100 * ms / b.update_ms:5.1f}%")
