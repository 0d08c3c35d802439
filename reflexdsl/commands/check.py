"""`reflexdsl check FILE...`: print every diagnostic of one or more .reflex files."""

from __future__ import annotations

import argparse
import sys

from . import options

EXAMPLES = """examples:
  reflexdsl check topologies/h0918_rs2.reflex
  reflexdsl check topologies/*.reflex --dt 0.01
  reflexdsl check my.reflex --strict          # warnings fail too
  reflexdsl check topologies/h0918_rs2.reflex --params topologies/h0918_rs2.speed1.2.params.json  # with its values
exit status: 0 valid, 1 errors (or warnings with --strict), 2 bad usage"""


def register(subparsers) -> None:
    p = subparsers.add_parser("check", help="check .reflex files and print every diagnostic",
                              description="Parse and check .reflex topologies; print each problem as "
                                          "file:line:col: CODE: message, with the source line and a hint.",
                              epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("files", nargs="+", metavar="FILE", help=".reflex files")
    p.add_argument("--dt", type=float, default=0.005, help="control step for the delay checks, s (default 0.005)")
    p.add_argument("--strict", action="store_true", help="treat warnings as errors")
    p.add_argument("--params", metavar="P", help="check the residual slots against this parameter file's values "
                                                  "(one FILE only)")
    p.add_argument("--quiet", "-q", action="store_true", help="print only diagnostics, no summary line")
    p.set_defaults(func=run)


def run(args) -> int:
    from reflexdsl.errors import UserError
    from reflexdsl.lang.api import analyse, read_source
    from reflexdsl.lang.backend.lower import lower
    from reflexdsl.lang.diagnostics import ReflexError, render
    from reflexdsl.lang.passes.pipeline import resolve

    if not args.dt > 0:
        raise UserError(f"--dt must be positive, not {args.dt}", hint="e.g. --dt 0.005")
    options.check("--dt", args.dt, options.dt)  # finite, 0.1 ms to 100 ms: the history a delay needs stays small
    if args.params and len(args.files) != 1:
        raise UserError("--params checks one topology file", hint="give the topology the parameter file belongs to")
    failed = False
    for path in args.files:
        try:
            text = read_source(path)
        except ReflexError as exc:
            print(exc.render(), file=sys.stderr)
            failed = True
            continue
        topo, diagnostics = analyse(text, path)
        plan = None
        if topo is not None and not any(d.is_error for d in diagnostics):
            resolved = resolve(topo)
            plan = lower(resolved, dt=args.dt)
            diagnostics += plan.diagnostics
            if args.params:
                diagnostics += _param_file_diagnostics(topo, resolved, args.params)
        if diagnostics:
            print(render(diagnostics, text), file=sys.stderr)
        bad = any(d.is_error for d in diagnostics) or (args.strict and bool(diagnostics))
        failed |= bad
        if plan is not None and not bad and not args.quiet:
            n_pathways = len(plan.pathways) // max(1, len(plan.legs))
            print(f"{path}: ok — topology {plan.name}: {n_pathways} pathways per leg, {plan.n_params} parameters, "
                  f"{len(plan.residual_names)} residual slots")
    return 1 if failed else 0


def _param_file_diagnostics(topo, resolved, path: str) -> list:
    """The slot rules that depend on values (W607), with the parameter file's values; its own errors raise."""
    from reflexdsl.lang.checks.slots import silenced_slots
    from reflexdsl.lang.tools.paramfile import read_params

    param_file = read_params(path, topo)
    return silenced_slots(resolved, dict(zip(param_file.names, param_file.vector().tolist(), strict=True)), source=path)
