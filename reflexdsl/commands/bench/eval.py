"""`reflexdsl bench eval`: evaluate's episodes one env at a time against side by side in the vector env."""

from __future__ import annotations

import argparse
from pathlib import Path

from reflexdsl.bench import eval as bench
from reflexdsl.errors import UserError

from .output import add_json_option, machine_line, print_json

SHIPPED_POLICY = "policies/residual_h0918_rs2_speed1.2"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "eval", help="evaluate's episodes: one env at a time vs the vector env (control steps/s)",
        description="\n\n".join(bench.__doc__.split("\n\n")[:3]), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", default=SHIPPED_POLICY, help=f"a residual policy (default {SHIPPED_POLICY})")
    p.add_argument("--episodes", type=int, default=4, metavar="E",
                   help="episodes per controller, the policy's and a = 0's (default 4)")
    p.add_argument("--duration", type=float, default=5.0, metavar="S", help="episode length, s (default 5)")
    p.add_argument("--batch", default="32", metavar="N,N,...",
                   help="vector env sizes (default 32; each cut to the 2 × E episodes there are)")
    p.add_argument("--repeats", type=int, default=3, metavar="R", help="interleaved rounds; best kept (default 3)")
    p.add_argument("--wall", action="store_true",
                   help="time with the wall clock instead of this process's CPU time (use on an idle machine)")
    add_json_option(p)
    p.set_defaults(func=run)


def run(args) -> int:
    try:
        sizes = tuple(int(part) for part in args.batch.split(",") if part.strip())
    except ValueError:
        sizes = ()
    if not sizes or min(sizes) < 1 or max(sizes) > 1024:
        raise UserError(f"--batch must list vector env sizes in [1, 1024], like 8,32; got {args.batch!r}")
    if not 1 <= args.episodes <= 1000:
        raise UserError(f"--episodes must be a whole number in [1, 1000], got {args.episodes}")
    if not 0.025 <= args.duration <= 600:
        raise UserError(f"--duration must be in [0.025, 600] s, got {args.duration}")
    if args.repeats < 1:
        raise UserError(f"--repeats must be at least 1, got {args.repeats}")
    if not Path(args.policy).exists():
        raise UserError(f"{args.policy}: no such policy file or run directory", exit_code=1)
    try:  # a checkpoint that is not a policy raises CheckpointError, a UserError
        result = bench.measure_eval(args.policy, args.episodes, args.duration, sizes, args.repeats, args.wall)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if args.json:
        print_json("eval", result)
        return 0
    print(f"reflexdsl bench eval: {result.policy}, {result.episodes} episodes each of the policy and a = 0, "
          f"{result.duration_s:g} s, best of {result.repeats}; {result.clock} time, episodes only (no start-up)")
    print(machine_line(result.machine))
    print()
    print(f"{'loop':<32}{'envs':>6}{'control steps/s':>17}{'vs one env':>12}")
    for row in result.rows:
        print(f"{row.name:<32}{row.n_envs:>6}{row.rate:>17,.0f}{row.vs_one_env:>11.2f}x")
    print()
    print("same episodes as one env at a time, to the last bit: " + ("yes" if result.same_results else "NO"))
    return 0 if result.same_results else 1
