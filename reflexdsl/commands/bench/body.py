"""`reflexdsl bench body`: our walker on a body against raw mj_step of its MJCF and MyoAssist's reflex controller."""

from __future__ import annotations

import argparse
import math
import shutil
from pathlib import Path

from reflexdsl.bench import body as bench
from reflexdsl.errors import UserError

from .output import add_json_option, machine_line, print_json

EXAMPLES = f"""examples:
  reflexdsl bench body                                   # ours only, on MyoAssist's planar legs (myolegs22)
  reflexdsl bench body --peer /tmp/myoassist             # and MyoAssist's controller, from a clone of it
  reflexdsl bench body --peer "${bench.ENV_PEER}" --seconds 2 --repeats 1 --json

The peer runs in a subprocess (tools/myoassist_reflex.py) under --peer-python, else ${bench.ENV_PYTHON}, else
PATH/.venv/bin/python if there is one, else this python; docs/PERFORMANCE.md says what it needs."""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "body", help="our walker on a body vs raw mj_step and MyoAssist's reflex controller (control steps/s)",
        description="\n\n".join(bench.__doc__.split("\n\n")[:5]), epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--body", default=None,
                   help="a registered body or a .body.toml path (default: the one built from assist-sim, "
                        "MyoAssist's planar legs: myolegs22)")
    p.add_argument("--params", default=None, metavar="FILE",
                   help="a parameter file for the body's topology (default: the body's shipped one if it exists, "
                        "else the topology's values)")
    p.add_argument("--peer", default=None, metavar="PATH",
                   help="a MyoAssist checkout (git clone of neumovelab/myoassist): also run its reflex controller")
    p.add_argument("--peer-python", default=None, metavar="PYTHON",
                   help=f"the python with the checkout's requirements (default: ${bench.ENV_PYTHON}, else "
                        "PATH/.venv/bin/python, else this one)")
    p.add_argument("--peer-unwrapped", action="store_true",
                   help="let MyoAssist's interface step myosuite's env without gymnasium's wrappers around it (in "
                        "the gymnasium 0.29 it pins, their attribute forwarding warns on every access): its best case")
    p.add_argument("--seconds", type=float, default=10.0, metavar="S",
                   help="simulated seconds per loop and round, on each side (default 10)")
    p.add_argument("--repeats", type=int, default=3, metavar="R", help="rounds; best kept (default 3)")
    p.add_argument("--wall", action="store_true",
                   help="time with the wall clock instead of process CPU time (use on an idle machine)")
    add_json_option(p)
    p.set_defaults(func=run)


def _body(given: str | None) -> str:
    """The body to run: as given (checked: unknown is exit 2), else the registered one built by the assist_sim
    recipe, the model MyoAssist's controller drives."""
    from reflexdsl.bodyfile import load_body_description, registered_bodies

    if given is not None:
        desc = load_body_description(given)  # unknown name: exit 2; a path that does not load: exit 1
        return given if "/" in given or given.endswith(".toml") else desc.name
    for name, path in registered_bodies().items():
        build = load_body_description(path).build
        if build is not None and build.recipe == "assist_sim":
            return name
    raise UserError("no registered body is built from assist-sim (MyoAssist's legs): give --body", exit_code=1)


def _check(args) -> str:
    if not (math.isfinite(args.seconds) and 0.05 <= args.seconds <= 600):
        raise UserError(f"--seconds must be in [0.05, 600] simulated seconds, got {args.seconds:g}")
    if not 1 <= args.repeats <= 100:
        raise UserError(f"--repeats must be in [1, 100], got {args.repeats}")
    if args.params is not None and not Path(args.params).is_file():
        raise UserError(f"{args.params}: no such parameter file", exit_code=1)
    if args.peer is not None:
        problem = bench.peer_problem(args.peer)
        if problem is not None:
            message, code = problem
            raise UserError(message, hint="clone neumovelab/myoassist and pass its folder (docs/PERFORMANCE.md)",
                            exit_code=code)
        python = bench.peer_python(args.peer, args.peer_python)
        if shutil.which(python) is None:
            raise UserError(f"the peer's python {python} is not an executable", hint=f"--peer-python, "
                            f"${bench.ENV_PYTHON} or PATH/.venv/bin/python (docs/PERFORMANCE.md)", exit_code=1)
    elif args.peer_python is not None or args.peer_unwrapped:
        raise UserError(f"{'--peer-python' if args.peer_python is not None else '--peer-unwrapped'} needs --peer")
    return _body(args.body)


def run(args) -> int:
    body = _check(args)
    try:
        result = bench.measure_body(body, args.seconds, args.repeats, args.peer, args.peer_python, args.wall,
                                    unwrapped=args.peer_unwrapped, params=args.params)
    except bench.PeerError as exc:
        python = bench.peer_python(args.peer, args.peer_python)
        raise UserError(str(exc), hint=f"run the driver alone to see all: MYOASSIST_TRACEBACK=1 {python} "
                                       f"{bench.DRIVER} --peer {args.peer} --seconds 1 --repeats 1",
                        exit_code=1) from None
    except ValueError as exc:
        raise UserError(str(exc), exit_code=1) from None
    if args.json:
        print_json("body", result)
        return 0
    _print(result)
    return 0


def _print(result: bench.BodyBench) -> None:
    print(f"reflexdsl bench body: {result.body}, {result.topology}; "
          + (f"params {result.params} ({result.params_note})" if result.params else result.params_note))
    load = result.load
    print(machine_line(result.machine) + f"; load average {load.get('start')} at the start, {load.get('end')} at "
          "the end")
    print(f"{result.seconds:g} simulated s per loop and round, best of {result.repeats}; {result.clock} time; "
          "resets on a fall, untimed")
    print()
    print(f"{'loop':<44}{'step':>7}{'control steps/s':>17}{'sim s/s':>9}{'physics steps/s':>17}"
          f"{'other us/step':>15}{'falls':>7}")
    for row in result.rows:
        falls = "" if row.falls is None else str(row.falls)
        other = "" if row.other_us is None else f"{row.other_us:,.0f}"
        print(f"{row.name:<44}{row.control_dt_ms:>5g}ms{row.rate:>17,.0f}{row.realtime:>8.2f}x"
              f"{row.physics_rate:>17,.0f}{other:>15}{falls:>7}")
    print("(other us/step: microseconds per control step beyond the raw row of the same model and step: the "
          "controller, sensors, env, bookkeeping)")
    print()
    for row in result.rows:
        if row.walk is not None:
            w = row.walk
            how = "then fell" if w.fell else "upright at the end"
            print(f"walk, {row.name}: {w.distance_m:.2f} m in {w.seconds:.2f} s ({w.speed:.2f} m/s), {how}")
    if result.peer is not None:
        p = result.peer
        versions = ", ".join(f"{k} {v}" for k, v in p.versions.items())
        print(f"peer: {p.checkout}" + (f" at {p.commit[:12]}" if p.commit else "") + f"; {p.python} ({versions})"
              + ("; stepping myosuite's env without gymnasium's wrappers" if p.unwrapped else ""))
        for run in p.runs:
            if run.get("skipped"):
                print(f"  {run['name']}: not run: {run['skipped']}")
                continue
            print(f"  {run['name']}: {run['model_file']}; {run['params_file']}; exo {'on' if run['exo'] else 'off'}, "
                  f"neural delays {'on' if run['delayed'] else 'off'}, warm start "
                  f"{'on' if run['warmstart'] else 'off'}")
    print()
    for r in result.ratios:
        verdict = "" if r.goal is None else f" (goal >= {r.goal:g}x: {'met' if r.met else 'missed'})"
        print(f"{r.name}: {r.value:.2f}x{verdict}")
    if result.peer_hint:
        print(result.peer_hint)
