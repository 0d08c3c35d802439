"""`reflexdsl params TOPOLOGY [--params FILE] [--residual NAMES]`: list every tunable parameter;
`--carry FILE --out NEW`: carry a parameter file of another topology into this one."""

from __future__ import annotations

import argparse
import json

EXAMPLES = """examples:
  reflexdsl params topologies/h0918_rs2.reflex
  reflexdsl params topologies/h0918_rs2.reflex --params topologies/h0918_rs2.speed1.2.params.json
  reflexdsl params topologies/h0918_rs2.reflex --residual S11111.soleus.KF,S00011.vasti.KF --json
  reflexdsl params topologies/h0918_rs2_signed.reflex --carry topologies/h0918_rs2.speed1.2.params.json --out signed.params.json"""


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
    p.add_argument("--carry", metavar="FILE", help="take the values from a parameter file of another topology (or "
                                                    "another structure of this one), by name; names it lacks keep "
                                                    "this topology's values")
    p.add_argument("--out", metavar="NEW", help="with --carry: write the carried values as a parameter file of "
                                                "this topology")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=run)


def _check_args(args) -> None:
    from reflexdsl.commands.options import output_path
    from reflexdsl.errors import UserError

    if args.carry and args.params:
        raise UserError("--params and --carry both give the values: use one")
    if args.out and not args.carry:
        raise UserError("--out writes carried values: add --carry FILE")
    output_path(args.out, "--out", force=args.force)


def _carry(args, topo, kernel) -> str:
    """Apply the carried values to `kernel`, write --out when given, and return the summary line."""
    from reflexdsl.lang.tools.paramfile import carry_params, write_params

    got = carry_params(args.carry, topo)
    kernel.params = [got.values[n] for n in kernel.param_names]
    summary = (f"carried {len(got.carried)} of {len(kernel.param_names)} values from {args.carry} (topology "
               f"{got.source_topology})")
    if got.from_literals:
        summary += f"; {len(got.from_literals)} from this topology's literals: " + ", ".join(got.from_literals[:5])
    if got.dropped:
        summary += f"; dropped {len(got.dropped)} the topology lacks: " + ", ".join(got.dropped[:5])
    if args.out:
        extra = dict(got.extra)
        extra["provenance"] = {"carried_from": str(args.carry), "source_topology": got.source_topology,
                               "from_literals": list(got.from_literals), "dropped": list(got.dropped)}
        write_params(args.out, topo, got.values, extra)
        summary += f"; wrote {args.out}"
    return summary


def run(args) -> int:
    from reflexdsl.commands.compile import parse_residual
    from reflexdsl.lang.api import compile as compile_topology
    from reflexdsl.lang.api import load
    from reflexdsl.lang.tools.paramfile import read_params

    _check_args(args)
    topo = load(args.topology)
    kernel = compile_topology(topo, residual=parse_residual(args.residual))
    carried = None
    if args.params:
        read_params(args.params, topo).apply(kernel)
    elif args.carry:
        carried = _carry(args, topo, kernel)
    slot_of = dict(zip(kernel.residual_params, kernel.residual_names, strict=True))
    rows = []
    for i, spec in enumerate(kernel.plan.table.specs):
        rows.append({"name": spec.name, "readable": spec.readable, "scone": spec.scone,
                     "value": float(kernel.params[i]), "std": spec.std, "lower": spec.lower, "upper": spec.upper,
                     "slot": slot_of.get(spec.name)})
    if args.json:
        doc = {"topology": topo.name, "topology_hash": kernel.plan.structure_hash,
               "residual_scale": kernel.residual_scale, "parameters": rows}
        if carried:
            doc["carried"] = carried
        print(json.dumps(doc, indent=2))
        return 0
    widths = [max(len(r[key] or "") for r in rows) if rows else 4 for key in ("name", "readable", "scone")]
    head = (f"{'slot':<5}{'name':<{widths[0] + 2}}{'readable':<{widths[1] + 2}}{'scone':<{widths[2] + 2}}"
            f"{'value':>10} {'std':>8}  bounds")
    print(head)
    for r in rows:
        print(f"{(r['slot'] or ''):<5}{r['name']:<{widths[0] + 2}}{r['readable']:<{widths[1] + 2}}"
              f"{(r['scone'] or ''):<{widths[2] + 2}}{r['value']:>10.6g} {r['std']:>8.4g}  "
              f"[{r['lower']:g}, {r['upper']:g}]")
    source = (f"from {args.params}" if args.params else f"carried from {args.carry}" if args.carry
              else "nominal values from the topology")
    print(f"{len(rows)} parameters ({source}); residual slots: "
          + (", ".join(f"{n} = {p}" for n, p in zip(kernel.residual_names, kernel.residual_params, strict=True))
             or "none") + (f"; λ = {kernel.residual_scale:g}" if kernel.residual_names else ""))
    if carried:
        print(carried)
    return 0
