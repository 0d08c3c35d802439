"""`reflexdsl bench kernel`: the compiled reflex kernel against the reference interpreter (µs per step)."""

from __future__ import annotations

import argparse

from reflexdsl.bench import kernel as bench
from reflexdsl.errors import UserError
from reflexdsl.resources import DEFAULT_TOPOLOGY

from .output import add_json_option, machine_line, print_json


def register(subparsers) -> None:
    p = subparsers.add_parser("kernel", help="compiled reflex kernel vs the reference interpreter (µs per step)",
                              description=bench.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--topology", default=str(DEFAULT_TOPOLOGY), help=f"a .reflex topology (default: the shipped {DEFAULT_TOPOLOGY.name})")
    p.add_argument("--envs", default="1,64,1024", help="comma-separated batch sizes (default 1,64,1024)")
    p.add_argument("--repeats", type=int, default=5, metavar="R", help="interleaved rounds, best kept (default 5)")
    p.add_argument("--budget", type=float, default=0.2, metavar="S",
                   help="seconds per kernel measurement and round (default 0.2)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--wall", action="store_true", help="time with the wall clock instead of CPU time")
    add_json_option(p)
    p.set_defaults(func=run)


def run(args) -> int:
    try:
        envs = [int(x) for x in args.envs.split(",") if x.strip()]
    except ValueError:
        raise UserError(f"--envs must be comma-separated integers, not {args.envs!r}", hint="e.g. --envs 1,64,1024") from None
    if not envs or min(envs) < 1:
        raise UserError("--envs needs positive batch sizes", hint="e.g. --envs 1,64,1024")
    if args.repeats < 1 or not args.budget > 0:
        raise UserError("--repeats and --budget must be positive")
    result = bench.measure_kernel(args.topology, envs, args.repeats, args.budget, args.seed, args.wall)
    if args.json:
        print_json("kernel", result)
        return 0
    print(f"kernel benchmark: {result.topology} ({result.terms} terms), best of {result.repeats} rounds, "
          f"{result.clock}")
    print(machine_line(result.machine))
    print(f"{'n_envs':>7} {'variant':<16} {'µs/step':>10} {'µs/env-step':>12} {'× interpreter':>14}")
    for row in result.rows:
        if row.vs_interpreter is None:
            print(f"{row.n_envs:>7} {row.variant:<16} {row.us_per_step:>10.1f} {row.us_per_env_step:>12.2f}")
        else:
            print(f"{row.n_envs:>7} {row.variant:<16} {row.us_per_step:>10.2f} {row.us_per_env_step:>12.4f} "
                  f"{row.vs_interpreter:>13.0f}×")
    print("(× interpreter: the interpreter's µs/env-step at the nearest measured batch, times n_envs, over the "
          "kernel's µs/step)")
    return 0
