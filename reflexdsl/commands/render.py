"""`reflexdsl render FILE --out PATH.png|.svg`: draw the topology like the paper's Fig. 1(b1)."""

from __future__ import annotations

import argparse

EXAMPLES = """examples:
  reflexdsl render topologies/h0918_rs2.reflex --out out/h0918_rs2.png
  reflexdsl render topologies/h0918_gh2010.reflex --out out/gh2010.svg
  reflexdsl render topologies/h0918_rs2.reflex --out out/alt.png --residual S11111.soleus.KF,S00011.vasti.KF
  reflexdsl render topologies/h0918_rs2.reflex --out out/rs2.dot       # graphviz source, for your own dot"""


def register(subparsers) -> None:
    p = subparsers.add_parser("render", help="draw a topology (PNG or SVG; residual slots in magenta)",
                              description="Draw one leg of a topology: muscles, self-feedback parameters, "
                                          "pathways between muscles and from the trunk, phase groups in "
                                          "colours, residual slots in magenta.  Uses graphviz when `dot` is "
                                          "installed, matplotlib otherwise.",
                              epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", metavar="FILE", help="a .reflex file")
    p.add_argument("--out", "-o", required=True, metavar="PATH", help="output file: .png, .svg, or .dot")
    p.add_argument("--residual", metavar="NAMES", help="comma-separated parameter names to highlight as slots")
    p.add_argument("--leg", help="which leg to draw (default: the first declared)")
    p.add_argument("--engine", choices=("auto", "graphviz", "matplotlib"), default="auto",
                   help="drawing engine (default auto: graphviz if `dot` exists, else matplotlib)")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from reflexdsl.commands.compile import parse_residual
    from reflexdsl.commands.options import output_path
    from reflexdsl.errors import UserError
    from reflexdsl.fileio import write_text_atomic
    from reflexdsl.lang.api import compile as compile_topology
    from reflexdsl.lang.api import load
    from reflexdsl.lang.tools.render import _prepare, render, to_dot

    output_path(args.out, "--out")
    topo = load(args.file)
    if not any(True for _ in topo.pathways()):
        raise UserError(f"{args.file}: the topology has no pathways, so there is nothing to draw", exit_code=1)
    residual = parse_residual(args.residual)
    if residual is not None:
        compile_topology(topo, residual=residual)  # validates the names (E501–E505)
    out = Path(args.out)
    if out.suffix.lower() == ".dot":
        g, leg = _prepare(topo, residual, args.leg)
        write_text_atomic(out, to_dot(g, leg))
    else:
        render(topo, out, residual=residual, leg=args.leg, engine=args.engine)
    print(f"wrote {out}")
    return 0
