"""`reflexdsl bench env`: the reflex env against raw MuJoCo stepping (control steps/s, realtime factor)."""

from __future__ import annotations

import argparse
from pathlib import Path

from reflexdsl.bench import env as bench
from reflexdsl.errors import UserError
from reflexdsl.resources import DEFAULT_TOPOLOGY, HYFYDY_PARAMS

from .output import add_json_option, machine_line, print_json


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "env", help="reflex env vs raw MuJoCo stepping (control steps/s, realtime factor)",
        description="\n\n".join(bench.__doc__.split("\n\n")[:2]), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--topology", default=str(DEFAULT_TOPOLOGY), help=f"a .reflex topology (default: the shipped {DEFAULT_TOPOLOGY.name})")
    p.add_argument("--params", default=None,
                   help=f"a parameter file (default: the shipped {HYFYDY_PARAMS.name} with the default topology, else none)")
    p.add_argument("--steps", type=int, default=3000, metavar="N",
                   help="control steps per loop and round (default 3000 = 15 s simulated)")
    p.add_argument("--repeats", type=int, default=5, metavar="R", help="interleaved rounds; best kept (default 5)")
    p.add_argument("--action", type=float, default=0.5, metavar="A",
                   help="constant residual action on every slot, in [-1, 1] (default 0.5)")
    p.add_argument("--profile", type=int, nargs="?", const=20, default=0, metavar="ROWS",
                   help="also profile the reflex env loop with cProfile and print the top ROWS functions "
                        "(default 20)")
    p.add_argument("--wall", action="store_true",
                   help="time with the wall clock instead of this process's CPU time (use on an idle machine)")
    p.add_argument("--breakdown", action="store_true",
                   help="also time each piece of a control step in isolation (timeit, on a mid-walk state)")
    p.add_argument("--batch", default=None, metavar="N,N,...",
                   help="instead, the batched walker (BatchWalker) at each batch size, beside raw mj_step and "
                        "mujoco.rollout of the same N states; --steps then counts env control steps per loop")
    add_json_option(p)
    p.set_defaults(func=run)


def _params(args) -> str | None:
    """The parameter file to use; UserError for a bad option or a missing file."""
    if args.steps < 10:
        raise UserError(f"--steps must be at least 10, got {args.steps}")
    if args.repeats < 1:
        raise UserError(f"--repeats must be at least 1, got {args.repeats}")
    if not (-1.0 <= args.action <= 1.0):
        raise UserError(f"--action must lie in [-1, 1], got {args.action}")
    if not Path(args.topology).exists():
        raise UserError(f"{args.topology}: no such topology file", exit_code=1)
    params = args.params
    if params is None and Path(args.topology).resolve() == DEFAULT_TOPOLOGY.resolve() and HYFYDY_PARAMS.exists():
        params = str(HYFYDY_PARAMS)
    if params is not None and not Path(params).exists():
        raise UserError(f"{params}: no such parameter file", exit_code=1)
    return params


def _batch_sizes(text: str) -> list[int]:
    try:
        sizes = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        sizes = []
    if not sizes or min(sizes) < 1 or len(set(sizes)) != len(sizes):
        raise UserError(f"--batch must list distinct positive batch sizes, like 1,4,16,32; got {text!r}")
    return sizes


def run(args) -> int:
    params = _params(args)
    if args.batch is not None:
        return _run_batch(args, params, _batch_sizes(args.batch))
    try:
        result = bench.measure_env(args.topology, params, args.steps, args.repeats, args.action, args.wall,
                                   breakdown=args.breakdown, profile_rows=args.profile)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if args.json:
        print_json("env", result)
        return 0
    print(f"reflexdsl bench env: {result.topology}" + (f"  params {result.params}" if result.params else ""))
    print(machine_line(result.machine))
    print(f"{result.substeps} physics steps of {result.timestep_ms:g} ms per {result.control_dt_ms:g} ms control "
          f"step; env step = {result.frame_skip} control steps; {result.steps} control steps per loop, best of "
          f"{result.repeats}; {result.clock} time")
    print()
    print(f"{'loop':<34}{'control steps/s':>16}{'realtime':>10}{'vs raw':>8}{'contacts':>10}")
    for row in result.rows:
        print(f"{row.name:<34}{row.rate:>16,.0f}{row.realtime:>9.1f}x{row.vs_raw:>8.2f}{row.mean_contacts:>10.2f}")
    print()
    print("; ".join(f"{r.name} {r.value:.2f}x (goal >= {r.goal:g}x: {'met' if r.met else 'missed'})"
                    for r in result.ratios))
    if result.breakdown is not None:
        _print_breakdown(result.breakdown, raw_rate=next(r.rate for r in result.rows if r.name == bench.RAW))
    if result.profile is not None:
        print()
        print(f"cProfile of the reflex env loop ({result.steps} control steps; the profiler itself slows it), "
              "by own time:")
        print(result.profile)
    return 0


def _print_breakdown(breakdown: bench.Breakdown, raw_rate: float) -> None:
    print()
    print(f"breakdown, microseconds per control step (each piece timed alone; {breakdown.contacts} contacts in "
          "this state):")
    print(f"  {'mj_step x substeps (this state)':<40}{breakdown.physics_us:>8.1f}")
    for name, value in breakdown.pieces_us.items():
        print(f"  {name:<40}{value:>8.1f}")
    print(f"  {'sum of the controller-side pieces':<40}{sum(breakdown.pieces_us.values()):>8.1f}  "
          f"(=> at most {breakdown.best_ratio:.2f}x raw, were nothing else to cost)")
    print(f"  the raw loop above: {1e6 / raw_rate:.1f} us per control step")


def _run_batch(args, params: str | None, sizes: list[int]) -> int:
    try:
        result = bench.measure_batch(args.topology, params, sizes, args.steps, args.repeats, args.wall)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if args.json:
        print_json("env --batch", result)
        return 0
    print(f"reflexdsl bench env --batch: {result.topology}" + (f"  params {result.params}" if result.params else ""))
    print(machine_line(result.machine) + (f"; load average {result.machine['load']}" if result.machine.get("load")
                                          is not None else ""))
    print(f"{result.substeps} physics steps per {result.control_dt_ms:g} ms control step; about {result.steps} env "
          f"control steps per loop and batch size, best of {result.repeats}; {result.clock} time")
    print(f"one Walker (one env per call): {result.walker_rate:,.0f} control steps/s")
    print()
    print(f"{'N':>4}{'batched walker':>16}{'raw mj_step':>13}{'rollout':>10}{'walker/raw':>12}{'rollout/raw':>13}"
          f"{'vs Walker':>11}{'contacts':>10}")
    for row in result.rows:
        print(f"{row.n_envs:>4}{row.walker_rate:>16,.0f}{row.raw_rate:>13,.0f}{row.rollout_rate:>10,.0f}"
              f"{row.vs_raw:>12.2f}{row.rollout_vs_raw:>13.2f}{row.vs_walker:>10.2f}x{row.mean_contacts:>10.2f}")
    print("(env control steps/s; raw: mj_step on one MjData per env, replayed; rollout: mujoco.rollout, one thread, "
          "the same states)")
    print()
    verdicts = [f"{r.name} {r.value:.2f}x (goal >= {r.goal:g}x: {'met' if r.met else 'missed'})" for r in result.ratios]
    print("; ".join([*verdicts, f"highest throughput at N = {result.best_n}"]))
    return 0
