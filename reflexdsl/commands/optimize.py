"""`reflexdsl optimize`: CMA-ES over a topology's reflex parameters and initial-state offsets."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from reflexdsl.errors import UserError
from reflexdsl.limits import MAX_DURATION_S

from . import options

EXAMPLES = """examples:
  reflexdsl optimize topologies/h0918_rs2.reflex --speed 1.2 --generations 300 --out topologies/h0918_rs2.speed1.2.params.json
  reflexdsl optimize topologies/h0918_rs2.reflex --speed 1.2 --generations 600 --resume --out ...   # continue
  reflexdsl optimize topologies/h0918_rs2.reflex --speed 1.0 --init topologies/h0918_rs2.speed1.2.params.json --out ...
  reflexdsl optimize topologies/h0918_rs2.reflex --backend ray --workers 8 --out ...   # pip install '.[ray]'
  reflexdsl optimize topologies/h0918_rs2.reflex --family 0.6,0.8,1.0,1.2,1.4 --free-knots 0.6,1.4 \
      --init topologies/h0918_rs2.speeds.params.json --family-speeds 0.6,0.7,1.3,1.4 \
      --family-schedule 0.8@0,1.2@4~1,0.8@7~1 --out my.speeds.params.json   # a speed family, jointly
"""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "optimize", help="CMA-ES optimization of reflex parameters for walking at a target speed",
        description="Optimize a topology's tunable parameters (bounds and initial std from its literals) plus "
                    "the initial-state offsets with CMA-ES, so the reflex walker walks at --speed. A checkpoint "
                    "is written every generation; Ctrl-C saves before exiting; --resume continues.",
        epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("topology", help="a .reflex topology file")
    p.add_argument("--speed", type=float, help="target walking speed, m/s (required without --family)")
    p.add_argument("--out", required=True, help="parameter file to write (FILE.params.json)")
    p.add_argument("--generations", type=int, default=300, help="total generations (default 300)")
    p.add_argument("--popsize", type=int, help="population size (default: CMA's 4 + 3 ln n)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel evaluations (default: all cores)")
    p.add_argument("--backend", choices=("local", "ray"), default="local", help="local process pool or Ray")
    p.add_argument("--ray-address", help="address of an existing Ray cluster (default: start a local one)")
    p.add_argument("--sigma", type=float, default=1.0, help="initial step size in literal stds (default 1)")
    p.add_argument("--seed", type=int, default=1,
                   help="CMA seed, 1 or more (default 1; cma takes 0 as 'seed from the clock')")
    p.add_argument("--episode", type=float, default=10.0, help="episode length while optimizing, s (default 10)")
    p.add_argument("--initial-states", type=int, default=3, help="initial states per candidate (default 3)")
    p.add_argument("--perturbed-states", type=int, default=0,
                   help="extra episodes per candidate from noisy starts with the residual slots perturbed, drawn "
                        "anew each generation (default 0; needs --slot-offset and/or --slot-ou-std)")
    p.add_argument("--slot-offset", type=float, default=0.0,
                   help="constant offset ±A on one random residual slot in a perturbed episode (e.g. 0.2)")
    p.add_argument("--slot-ou-std", type=float, default=0.0,
                   help="stationary std of an Ornstein-Uhlenbeck a(t) on every slot in a perturbed episode")
    p.add_argument("--slot-ou-tau", type=float, default=0.5, help="OU time constant, s (default 0.5)")
    p.add_argument("--every-slot", action="store_true",
                   help="perturbed episodes: one per slot and sign of --slot-offset, then --perturbed-states OU "
                        "episodes (instead of random slots)")
    p.add_argument("--fixed-perturbations", action="store_true",
                   help="the same perturbed episodes every generation (a deterministic objective)")
    p.add_argument("--perturbed-episode", type=float, help="length of the perturbed episodes, s (default --episode)")
    p.add_argument("--init", help="start from this parameter file instead of the topology's literals")
    p.add_argument("--limit", action="append", default=[], metavar="NAME=LO:HI",
                   help="search NAME only within [LO, HI], inside the topology's bounds (repeatable; e.g. "
                        "st.iliopsoas.KL=0:1 to cap a residual pathway's gain); recorded in the parameter file")
    p.add_argument("--weights", help="JSON object overriding objective weights, e.g. '{\"grf\": 20}'")
    p.add_argument("--family", metavar="V1,V2,...",
                   help="optimize a speed family: one parameter set per knot speed (m/s, ascending), linear in "
                        "the target speed between knots; --out is then a family file (docs/OPTIMIZE.md)")
    p.add_argument("--free-knots", metavar="V,...", help="with --family: the knots CMA-ES moves (default all; "
                                                          "the others keep their --init values)")
    p.add_argument("--family-speeds", metavar="V,...",
                   help="with --family: target speeds of the episodes, --initial-states at each (default the knots)")
    p.add_argument("--family-schedule", action="append", default=[], metavar="PROFILE",
                   help="with --family: one more episode per candidate whose target follows PROFILE "
                        "(e.g. 0.8@0,1.2@4~1,0.8@7~1, repeatable; the parameters follow the target)")
    p.add_argument("--transition-rate", type=float, metavar="R",
                   help="with --family: the family's parameters follow a changing target at most R m/s per s "
                        "(written into --out; default: the --init family's rates, else at once)")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint beside --out")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out parameter file")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (for logs)")
    p.set_defaults(func=run)


def _parse_limits(items: list[str]) -> dict[str, tuple[float, float]]:
    """`NAME=LO:HI` strings as {NAME: (LO, HI)}; names are resolved against the topology later."""
    limits: dict[str, tuple[float, float]] = {}
    for item in items:
        name, eq, rng = item.partition("=")
        name = name.strip()
        lo_text, colon, hi_text = rng.partition(":")
        try:
            lo, hi = float(lo_text), float(hi_text)
            ok = bool(name and eq and colon and math.isfinite(lo) and math.isfinite(hi) and lo < hi)
        except ValueError:
            ok = False
        if not ok:
            raise UserError(f"--limit {item!r}: expected NAME=LO:HI with numbers LO < HI",
                            hint="e.g. --limit st.iliopsoas.KL=0:1")
        if name in limits:
            raise UserError(f"--limit {name} is given twice")
        limits[name] = (lo, hi)
    return limits


def _speeds(flag: str, text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise UserError(f"{flag} {text!r}: expected speeds in m/s separated by commas",
                        hint=f"e.g. {flag} 0.6,0.8,1.0") from None
    for v in values:
        options.check(flag, v, options.speed)
    return values


def _family_settings(args):
    """The --family options as FamilySettings (None without --family); UserError (exit 2) on a bad one."""
    from reflexdsl.envs.speed import SpeedSchedule
    from reflexdsl.optimize.objective import FamilySettings

    family_only = (("--free-knots", args.free_knots), ("--family-speeds", args.family_speeds),
                   ("--family-schedule", args.family_schedule), ("--transition-rate", args.transition_rate))
    if args.family is None:
        for flag, value in family_only:
            if value:
                raise UserError(f"{flag} needs --family", hint="e.g. --family 0.8,1.0,1.2")
        if args.speed is None:
            raise UserError("--speed is required (or --family for a speed family)")
        return None
    if args.speed is not None:
        raise UserError("--speed and --family exclude each other: a family's episodes run at --family-speeds")
    if args.perturbed_states or args.slot_offset or args.slot_ou_std:
        raise UserError("the residual perturbations are not supported with --family")
    knots = _speeds("--family", args.family)
    if list(knots) != sorted(set(knots)):
        raise UserError(f"--family {args.family}: the knot speeds must be distinct and ascending")
    free = _speeds("--free-knots", args.free_knots) if args.free_knots else knots
    stray = [v for v in free if v not in knots]
    if stray:
        raise UserError(f"--free-knots {args.free_knots}: {stray[0]:g} m/s is not a knot of --family {args.family}")
    speeds = _speeds("--family-speeds", args.family_speeds) if args.family_speeds else knots
    schedules = []
    for text in args.family_schedule:
        try:
            schedule = SpeedSchedule.parse(text)
            schedule.check_within(args.episode, knots[0], knots[-1], "the family's knots")
        except ValueError as exc:
            raise UserError(f"--family-schedule {text}: {exc}") from None
        schedules.append(schedule.text())
    rate, down = args.transition_rate, None
    if rate is None and args.init:  # the --init family's rates
        import reflexdsl
        from reflexdsl.lang.tools.paramfile import read_family

        start = read_family(args.init, reflexdsl.load(args.topology))
        rate, down = start.transition_rate, start.deceleration_rate
    if rate is not None:
        options.check("--transition-rate", rate, options.real(0, 100, lo_open=True))
    return FamilySettings(knots=knots, free=free, speeds=speeds, schedules=tuple(schedules), transition_rate=rate,
                          deceleration_rate=down)


def run(args) -> int:
    from reflexdsl.optimize.objective import ObjectiveWeights
    from reflexdsl.optimize.search import OptimizeConfig, optimize

    if not Path(args.topology).exists():
        raise UserError(f"{args.topology}: no such topology file", exit_code=1)
    if args.init and not Path(args.init).exists():
        raise UserError(f"--init {args.init}: no such parameter file", exit_code=1)
    if not args.out.endswith(".json"):
        raise UserError(f"--out {args.out}: a parameter file ends in .json (e.g. NAME.speed1.2.params.json)")
    stem = Path(args.out).with_suffix("").with_suffix("")
    earlier_run = any(Path(f"{stem}{suffix}").exists() for suffix in (".ckpt.npz", ".ckpt.pkl"))
    # --resume (or the checkpoint's own message, below) governs a result that has a run beside it
    options.output_path(args.out, "--out", force=args.force or args.resume or earlier_run)
    if args.sigma <= 0:
        raise UserError("--sigma must be positive")
    if args.episode <= 1.0:
        raise UserError("--episode must be longer than 1 s")
    if args.initial_states < 1:
        raise UserError("--initial-states must be at least 1")

    for flag, value in (("--slot-offset", args.slot_offset), ("--slot-ou-std", args.slot_ou_std)):
        if not (math.isfinite(value) and 0.0 <= value <= 1.0):
            raise UserError(f"{flag} must be a number in [0, 1] (a residual action), not {value}")
    if not (math.isfinite(args.slot_ou_tau) and args.slot_ou_tau > 0):
        raise UserError("--slot-ou-tau must be a positive number of seconds")
    if args.perturbed_states < 0:
        raise UserError("--perturbed-states must be 0 or more")
    if args.perturbed_episode is not None and not (math.isfinite(args.perturbed_episode)
                                                    and 1.0 < args.perturbed_episode <= MAX_DURATION_S):
        raise UserError(f"--perturbed-episode must be longer than 1 s (and at most {MAX_DURATION_S:g} s)")
    if args.every_slot and not args.slot_offset:
        raise UserError("--every-slot needs --slot-offset", hint="e.g. --every-slot --slot-offset 0.2")
    if args.perturbed_states and not (args.slot_offset or args.slot_ou_std):
        raise UserError("--perturbed-states needs a perturbation", hint="add --slot-offset 0.2 and/or --slot-ou-std 0.2")
    options.check_all(args, {
        "--speed": options.speed, "--generations": options.whole(1, 100_000),
        "--popsize": options.whole(4, 10_000), "--workers": options.whole(1, 1024),
        "--sigma": options.real(0, 100, lo_open=True), "--seed": options.whole(1, options.MAX_SEED),
        "--episode": options.real(1, MAX_DURATION_S, lo_open=True), "--initial-states": options.whole(1, 1000),
        "--perturbed-states": options.whole(0, 1000), "--slot-offset": options.real(0, 1),
        "--slot-ou-std": options.real(0, 1), "--slot-ou-tau": options.real(0, 100, lo_open=True),
        "--perturbed-episode": options.real(1, MAX_DURATION_S, lo_open=True)})
    if args.backend == "ray":  # an address where nothing answers would make ray.init retry for minutes
        options.ray_address(args.ray_address, "--ray-address")
    from reflexdsl.lang.api import read_source

    read_source(args.topology)  # a FIFO, a device or a huge file is E100 here, before the search reads it
    limits = _parse_limits(args.limit)
    family = _family_settings(args)
    weights = ObjectiveWeights()
    if args.weights:
        try:
            overrides = json.loads(args.weights)
            assert isinstance(overrides, dict), "expected a JSON object of numbers"
            values = dict(overrides)
            for key, v in values.items():
                if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                    raise ValueError(f"{key}: {v!r} is not a finite number")
            weights = ObjectiveWeights(**{**weights.as_dict(), **{k: float(v) for k, v in values.items()}})
        except (ValueError, AssertionError, TypeError, RecursionError) as exc:
            raise UserError(f"--weights: {exc}", hint=f"known weights: {', '.join(weights.as_dict())}") from None
    config = OptimizeConfig(topology=args.topology, out=args.out,
                            speed=args.speed if family is None else family.knots[len(family.knots) // 2], generations=args.generations,
                            popsize=args.popsize, workers=args.workers, backend=args.backend,
                            ray_address=args.ray_address, sigma=args.sigma, seed=args.seed,
                            duration_s=args.episode, n_initial_states=args.initial_states, init_params=args.init,
                            resume=args.resume, limits=limits)
    config.settings.weights = weights
    config.settings.perturbed_states = args.perturbed_states
    config.settings.slot_offset = args.slot_offset
    config.settings.slot_ou_std = args.slot_ou_std
    config.settings.slot_ou_tau_s = args.slot_ou_tau
    config.settings.perturbation_design = "every-slot" if args.every_slot else "random"
    config.settings.resample_perturbations = not args.fixed_perturbations
    config.settings.perturbed_duration_s = args.perturbed_episode
    config.settings.family = family
    from reflexdsl.fileio import remove_stale_temporaries

    # temporary files of this run's own outputs that a kill -9 during a write left behind
    for stale in remove_stale_temporaries(Path(args.out).parent, {Path(args.out).name, config.checkpoint_path.name,
                                                                   config.log_path.name}):
        print(f"removed {stale}, left by an interrupted write", file=sys.stderr)
    try:
        result = optimize(config, progress=not args.no_progress)
    except KeyboardInterrupt:
        print(f"interrupted: checkpoint saved to {config.checkpoint_path}; best so far in {args.out}")
        print("continue with the same command and --resume")
        return 130
    state = result["state"]
    best = state["best"]
    validated = result["validated"]
    choice = validated[validated["choice"]]
    print(f"generations   {state['generation']}  wall {state['wall_s']:.0f} s")
    print(f"best cost     {best['cost']:.3f}  ({', '.join(f'{k} {v:.2f}' for k, v in best['terms'].items())})")
    print(f"{config.validate_s:.0f} s check    {validated['choice']}: cost {choice['cost']:.3f}, "
          f"survived {choice['survived']}/{choice['episodes']}, speed {choice['speed']:.3f} m/s")
    print(f"wrote         {args.out}")
    return 0
