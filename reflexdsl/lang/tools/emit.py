"""What `reflexdsl compile --emit json|summary` prints: the lowered plan as documented JSON, or a summary.

JSON schema `reflexdsl.plan/1` (documented in docs/LANGUAGE.md, "compile --emit json"):

    {"format": "reflexdsl.plan/1", "topology": str, "topology_hash": hex, "dt": float,
     "muscles": [str], "dofs": [str], "legs": [str], "symmetric": bool, "history_steps": int,
     "output": {"min": float, "max": float},
     "groups": [{"name": str, "phases": [str], "scone_mask": "S....."}],
     "gait": {setting: {"value": float, "param": str | null}},
     "pathways": [{"group", "phases", "leg", "target", "source", "delay_s", "delay_steps",
                   "terms": [{"term": "length|velocity|force", "gain": VALUE, "threshold": VALUE, "clip": bool}],
                   "pd": {"kp": VALUE, "kd": VALUE, "ref": VALUE} | null,
                   "constant": VALUE | null,
                   "window": {"dof": str, "min": VALUE | null, "max": VALUE | null} | null}],
     "parameters": [{"name", "readable", "scone", "value", "std", "lower", "upper"}],
     "residual": {"scale": float, "slots": [{"name": str, "param": str, "nominal": float}]}}

    VALUE = {"value": float, "param": canonical name | null}   (param null: a fixed value)
"""

from __future__ import annotations

from typing import Any

from reflexdsl.lang.backend.plan import KernelPlan, delay_steps
from reflexdsl.lang.model.names import field_names, scone_mask
from reflexdsl.lang.model.topology import SENSE_FIELDS, Param, Topology

FORMAT = "reflexdsl.plan/1"


def _value(topo: Topology, group: str, p, fld: str, lit: Param | None) -> dict | None:
    if lit is None:
        return None
    name = field_names(topo, group, p, fld)[0] if lit.tunable else None
    return {"value": lit.value.value, "param": name}


def plan_json(topo: Topology, plan: KernelPlan) -> dict[str, Any]:
    """`topo` resolved (passes.pipeline.resolve); `plan` lowered from it."""
    pathways = []
    for block, p in topo.pathways():
        g = topo.group(block.group)
        seconds = p.delay.seconds if p.delay is not None else 0.0
        terms = []
        for term in p.senses:
            gain_f, rest_f = SENSE_FIELDS[term.sense]
            terms.append({"term": term.sense, "gain": _value(topo, block.group, p, gain_f, term.gain),
                          "threshold": _value(topo, block.group, p, rest_f, term.rest), "clip": bool(term.clip)})
        pd = None
        if p.pd is not None:
            pd = {key: _value(topo, block.group, p, fld, getattr(p.pd, key))
                  for key, fld in (("kp", "KP"), ("kd", "KD"), ("ref", "P0"))}
        window = None
        if p.window is not None:
            window = {"dof": f"{p.window.dof}_{p.leg}",
                      "min": _value(topo, block.group, p, "pos_min", p.window.pos_min),
                      "max": _value(topo, block.group, p, "pos_max", p.window.pos_max)}
        pathways.append({
            "group": block.group, "phases": list(g.phases), "leg": p.leg, "target": f"{p.target}_{p.leg}",
            "source": p.source_name if p.source_name == "trunk" else f"{p.source_name}_{p.leg}",
            "delay_s": seconds, "delay_steps": delay_steps(seconds, plan.dt), "terms": terms, "pd": pd,
            "constant": _value(topo, block.group, p, "C", p.const), "window": window})
    params = [{"name": s.name, "readable": s.readable, "scone": s.scone, "value": s.value, "std": s.std,
               "lower": s.lower, "upper": s.upper} for s in plan.table.specs]
    gait = plan_json_gait(plan)
    slots = [{"name": n, "param": p, "nominal": plan.table.specs[plan.table.index[p]].value}
             for n, p in zip(plan.residual_names, plan.residual_params, strict=True)]
    return {
        "format": FORMAT, "topology": plan.name, "topology_hash": plan.structure_hash, "dt": plan.dt,
        "muscles": list(plan.muscles), "dofs": list(plan.dofs), "legs": list(plan.legs), "symmetric": topo.symmetric,
        "history_steps": plan.history, "output": {"min": plan.output[0], "max": plan.output[1]},
        "groups": [{"name": g.name, "phases": list(g.phases), "scone_mask": scone_mask(g.phases)} for g in topo.groups],
        "gait": gait, "pathways": pathways, "parameters": params,
        "residual": {"scale": plan.residual_scale, "slots": slots},
    }


def plan_json_gait(plan: KernelPlan) -> dict[str, dict]:
    gait: dict[str, dict] = {}
    for name, (kind, v) in plan.gait.items():
        if kind == "param":
            spec = plan.table.specs[int(v)]
            gait[name] = {"value": spec.value, "param": spec.name}
        elif kind == "value":
            gait[name] = {"value": float(v), "param": None}
    for name, (kind, v) in plan.gait.items():
        if kind == "follows":
            gait[name] = dict(gait[str(v)])
    return gait


def summary(topo: Topology, plan: KernelPlan) -> str:
    lines = [f"topology {plan.name}  ({topo.file})",
             f"  muscles   {len(plan.muscles)}: {' '.join(topo.muscle_names)} × legs {' '.join(plan.legs)}"
             + ("  (symmetric: one parameter for both legs)" if topo.symmetric else "  (one parameter per leg)"),
             f"  output    clamped to [{plan.output[0]:g}, {plan.output[1]:g}]"]
    per_group: dict[str, int] = {}
    for block, p in topo.pathways():
        if p.leg == plan.legs[0]:
            per_group[block.group] = per_group.get(block.group, 0) + 1
    lines.append("  groups")
    for g in topo.groups:
        lines.append(f"    {g.name:<8} {scone_mask(g.phases)}  {' '.join(g.phases):<48} "
                     f"{per_group.get(g.name, 0)} pathways per leg")
    delays = sorted({round(p.delay_s * 1e3, 6) for p in plan.pathways})
    lines.append(f"  delays    {', '.join(f'{d:g}' for d in delays)} ms  (dt {plan.dt * 1e3:g} ms, history "
                 f"{plan.history} steps)")
    lines.append(f"  kernel    {len(plan.terms)} terms ({plan.n_clipped} clipped), {len(plan.windows)} windows")
    n_fixed = len(plan.fixed_values)
    lines.append(f"  params    {plan.n_params} tunable ({n_fixed} distinct fixed values)")
    gait = plan_json_gait(plan)
    lines.append("  gait      " + ", ".join(f"{k} {v['value']:g}" + (" (tunable)" if v["param"] else "")
                                           for k, v in gait.items()))
    if plan.residual_names:
        lines.append(f"  residual  λ = {plan.residual_scale:g}, p = p0·(1 + λ·a)")
        for n, p in zip(plan.residual_names, plan.residual_params, strict=True):
            spec = plan.table.specs[plan.table.index[p]]
            lines.append(f"    {n:<4} {p:<28} {spec.scone or '':<28} p0 = {spec.value:g}")
    else:
        lines.append("  residual  none")
    lines.append(f"  hash      {plan.structure_hash}")
    return "\n".join(lines)
