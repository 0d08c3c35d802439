"""`reflexdsl compile FILE --emit json|source|summary`: show what a topology compiles to."""

from __future__ import annotations

import argparse
import json

from . import options

EXAMPLES = """examples:
  reflexdsl compile topologies/h0918_rs2.reflex                   # summary
  reflexdsl compile topologies/h0918_rs2.reflex --emit json --out out/rs2.plan.json
  reflexdsl compile topologies/h0918_rs2.reflex --emit source --n-envs 64
  reflexdsl compile topologies/h0918_rs2.reflex --residual S11111.soleus.KF,S00011.vasti.KF
  reflexdsl compile topologies/h0918_rs2.reflex --dump-after expand_sides"""


def register(subparsers) -> None:
    p = subparsers.add_parser("compile", help="compile a topology; print a summary, the plan as JSON, or the kernel source",
                              description="Lower a .reflex topology to its kernel plan and print it: a summary, "
                                          "the documented JSON plan (schema reflexdsl.plan/1), or the generated "
                                          "numpy source of the step function.",
                              epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", metavar="FILE", help="a .reflex file")
    p.add_argument("--emit", choices=("summary", "json", "source"), default="summary", help="what to print (default summary)")
    p.add_argument("--dt", type=float, default=0.005, help="control step, s (default 0.005)")
    p.add_argument("--n-envs", type=int, default=1, help="batch size the source is generated for (default 1)")
    p.add_argument("--residual", metavar="NAMES", help="comma-separated parameter names replacing the file's residual slots")
    p.add_argument("--dump-after", metavar="PASS", help="print the model after a transform pass (JSON) and stop")
    p.add_argument("--out", metavar="PATH", help="write to PATH instead of standard output")
    p.set_defaults(func=run)


def parse_residual(value: str | None) -> list[str] | None:
    if value is None:
        return None
    from reflexdsl.errors import UserError

    names = [n.strip() for n in value.split(",") if n.strip()]
    if not names:
        raise UserError("--residual names no parameter", hint="e.g. --residual S11100.hamstrings.KL,S00011.vasti.KF")
    return names


def run(args) -> int:
    from reflexdsl.errors import UserError
    from reflexdsl.fileio import write_text_atomic
    from reflexdsl.lang.api import compile as compile_topology
    from reflexdsl.lang.api import load
    from reflexdsl.lang.passes.pipeline import PASSES, resolve
    from reflexdsl.lang.tools.emit import plan_json, summary

    if not args.dt > 0:
        raise UserError(f"--dt must be positive, not {args.dt}", hint="e.g. --dt 0.005")
    options.check("--dt", args.dt, options.dt)  # finite, 0.1 ms to 100 ms: the history a delay needs stays small
    if args.n_envs < 1:
        raise UserError(f"--n-envs must be at least 1, not {args.n_envs}")
    options.check("--n-envs", args.n_envs, options.whole(1, options.MAX_KERNEL_ENVS))
    options.output_path(args.out, "--out")
    topo = load(args.file)
    if args.dump_after is not None:
        names = [n for n, _ in PASSES]
        if args.dump_after not in names:
            raise UserError(f"no pass named {args.dump_after!r}", hint="passes, in order: " + ", ".join(names))
        text = json.dumps(resolve(topo, stop_after=args.dump_after).dump(), indent=2)
    else:
        kernel = compile_topology(topo, dt=args.dt, n_envs=args.n_envs, residual=parse_residual(args.residual))
        if args.emit == "json":
            text = json.dumps(plan_json(resolve(topo), kernel.plan), indent=2)
        elif args.emit == "source":
            text = kernel.source.rstrip("\n")
        else:
            text = summary(resolve(topo), kernel.plan)
        warnings = kernel.diagnostics + list(topo.diagnostics)
        if warnings:
            import sys

            from reflexdsl.lang.diagnostics import render

            print(render(warnings, topo.source), file=sys.stderr)
    if args.out:
        write_text_atomic(args.out, text + "\n")
        print(f"wrote {args.out}")
    else:
        print(text)
    return 0
