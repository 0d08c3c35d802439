"""The topology as a networkx MultiDiGraph: who excites whom, in which phase group, with which gain.

Nodes: every muscle per side (`soleus_r`, ...) with `kind="muscle"`, `leg`, `muscle`, and the trunk
sensor `trunk` (`kind="trunk"`).  Edges run source → target, one per term:

    term        "length" | "velocity" | "force" | "kp" | "kd"
    group       group name; `phases` its phases
    gain        nominal gain value;  gain_param  canonical name (None: fixed)
    threshold   nominal threshold;   threshold_param
    clip        True when g = max(0, ·)
    delay_s     the pathway's delay
    slots       residual slot names modulating this term's gain or threshold (empty: none)
    window      condition dof (e.g. "knee_angle_r") or None

Constants (no source) are node attributes: `constants` = [{group, value, param, slots, source}], and so
are windows: `windows` = [{group, dof, source, min: (value, param) | None, max: (value, param) | None}].
"""

from __future__ import annotations

import networkx as nx

from reflexdsl.lang.model.names import field_names, parameter_table
from reflexdsl.lang.model.topology import SENSE_FIELDS, TRUNK, Topology
from reflexdsl.lang.passes.defaults import DEFAULT_RESIDUAL_SCALE
from reflexdsl.lang.passes.pipeline import resolve


def topology_graph(topo: Topology, residual: list[str] | None = None) -> nx.MultiDiGraph:
    """The graph of a topology; `residual` overrides the file's slots (names in any accepted spelling)."""
    r = resolve(topo)
    table = parameter_table(r)
    if residual is not None:
        slot_params = {table.canonical(n): f"a{i + 1}" for i, n in enumerate(residual)}
    elif r.residual is not None:
        slot_params = {s.param: s.name for s in r.residual.slots}
    else:
        slot_params = {}
    g = nx.MultiDiGraph(name=r.name, symmetric=r.symmetric, legs=tuple(r.leg_names),
                        groups={grp.name: list(grp.phases) for grp in r.groups},
                        residual_scale=(r.residual.scale.value if r.residual and r.residual.scale else DEFAULT_RESIDUAL_SCALE))
    for leg in r.leg_names:
        for m in r.muscle_names:
            g.add_node(f"{m}_{leg}", kind="muscle", muscle=m, leg=leg, constants=[], windows=[])
    g.add_node(TRUNK, kind="trunk", leg=None, muscle=None, constants=[], windows=[])

    def lit(group, p, fld, literal):
        name = field_names(r, group, p, fld)[0] if literal.tunable else None
        return literal.value.value, name

    for block, p in r.pathways():
        target = f"{p.target}_{p.leg}"
        source = TRUNK if p.source_name == TRUNK else f"{p.source_name}_{p.leg}"
        phases = list(r.group(block.group).phases)
        delay = p.delay.seconds if p.delay is not None else 0.0
        window = f"{p.window.dof}_{p.leg}" if p.window is not None else None
        terms = []
        for t in p.senses:
            gain_f, rest_f = SENSE_FIELDS[t.sense]
            terms.append((t.sense, lit(block.group, p, gain_f, t.gain), lit(block.group, p, rest_f, t.rest),
                          bool(t.clip)))
        if p.pd is not None:
            terms.append(("kp", lit(block.group, p, "KP", p.pd.kp), lit(block.group, p, "P0", p.pd.ref), False))
            if p.pd.kd.tunable or p.pd.kd.value.value != 0:
                terms.append(("kd", lit(block.group, p, "KD", p.pd.kd), (0.0, None), False))
        for term, (gain, gain_param), (thr, thr_param), clip in terms:
            slots = [slot_params[n] for n in (gain_param, thr_param) if n in slot_params]
            g.add_edge(source, target, key=f"{block.group}:{term}", term=term, group=block.group, phases=phases,
                       gain=gain, gain_param=gain_param, threshold=thr, threshold_param=thr_param, clip=clip,
                       delay_s=delay, slots=slots, window=window, leg=p.leg)
        if p.window is not None:
            g.nodes[target]["windows"].append({
                "group": block.group, "dof": window, "source": source,
                "min": lit(block.group, p, "pos_min", p.window.pos_min) if p.window.pos_min is not None else None,
                "max": lit(block.group, p, "pos_max", p.window.pos_max) if p.window.pos_max is not None else None})
        if p.const is not None:
            value, name = lit(block.group, p, "C", p.const)
            g.nodes[target]["constants"].append({"group": block.group, "value": value, "param": name,
                                                 "slots": [slot_params[name]] if name in slot_params else [],
                                                 "source": source})
    return g
