"""`reflexdsl params TOPOLOGY [--params FILE] [--residual NAMES]`: list every tunable parameter."""

from __future__ import annotations

import argparse
import json

EXAMPLES = """examples:
  reflexdsl params topologies/h0918_rs2.reflex
  reflexdsl params topologies/h0918_rs2.reflex --params topologies/h0918_rs2.speed1.2.params.json
  reflexdsl params topologies/h0918_rs2.reflex --residual S11111.soleus.KF,S00011.vasti.KF --json"""


def register(subparsers) -> None:
    p = subparsers.add_parser("params", help="list a topology's tunable parameters, their names, values and bounds",
                              description="List every tunable parameter of a topology: canonical name, readable "
                                          "and SCONE aliases, value (from a parameter file when given), std, "
                                          "bounds; residual slots are marked.",
                              epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("topology", help="a .reflex file")
    p.add_argument("--params", metavar="FILE", help="take the values from this parameter file")
    p.add_argument("--residual", metavar="NAMES", help="comma-separated names to mark as residual slots "
                                                       "(instead of the file's)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=run)


def run(args) -> int:
    from reflexdsl.commands.compile import parse_residual
    from reflexdsl.lang.api import compile as compile_topology
    from reflexdsl.lang.api import load
    from reflexdsl.lang.tools.paramfile import read_params

    topo = load(args.topology)
    kernel = compile_topology(topo, residual=parse_residual(args.residual))
    if args.params:
        read_params(args.params, topo).apply(kernel)
    slot_of = dict(zip(kernel.residual_params, kernel.residual_names, strict=True))
    rows = []
    for i, spec in enumerate(kernel.plan.table.specs):
        rows.append({"name": spec.name, "readable": spec.readable, "scone": spec.scone,
                     "value": float(kernel.params[i]), "std": spec.std, "lower": spec.lower, "upper": spec.upper,
                     "slot": slot_of.get(spec.name)})
    if args.json:
        print(json.dumps({"topology": topo.name, "topology_hash": kernel.plan.structure_hash,
                          "residual_scale": kernel.residual_scale, "parameters": rows}, indent=2))
        return 0
    widths = [max(len(r[key] or "") for r in rows) if rows else 4 for key in ("name", "readable", "scone")]
    head = (f"{'slot':<5}{'name':<{widths[0] + 2}}{'readable':<{widths[1] + 2}}{'scone':<{widths[2] + 2}}"
            f"{'value':>10} {'std':>8}  bounds")
    print(head)
    for r in rows:
        print(f"{(r['slot'] or ''):<5}{r['name']:<{widths[0] + 2}}{r['readable']:<{widths[1] + 2}}"
              f"{(r['scone'] or ''):<{widths[2] + 2}}{r['value']:>10.6g} {r['std']:>8.4g}  "
              f"[{r['lower']:g}, {r['upper']:g}]")
    source = f"from {args.params}" if args.params else "nominal values from the topology"
    print(f"{len(rows)} parameters ({source}); residual slots: "
          + (", ".join(f"{n} = {p}" for n, p in zip(kernel.residual_names, kernel.residual_params, strict=True))
             or "none") + (f"; λ = {kernel.residual_scale:g}" if kernel.residual_names else ""))
    return 0
