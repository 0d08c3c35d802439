"""The structure hash: what a parameter vector means, as one sha256.

It digests everything that decides the meaning of a parameter vector — structure, canonical parameter names,
bounds and delays — and not the nominal values of tunable parameters, their std or the residual slots, so
tuning a literal keeps parameter files valid.  It is defined on the resolved topology (after
passes.pipeline.resolve), where sides are expanded and defaults filled; callers resolve first.
"""

from __future__ import annotations

import hashlib
import json

from reflexdsl.lang.model.names import literal_table
from reflexdsl.lang.model.topology import Topology

FORMAT = "reflexdsl.structure/1"


def structure_payload(topo: Topology) -> dict:
    """What `structure_hash` digests, as plain data."""
    if not topo.resolved:
        raise ValueError("the structure hash is defined on a resolved topology (passes.pipeline.resolve)")
    pathways = []
    for block, p in topo.pathways():
        terms = [{"sense": t.sense, "clip": t.clip} for t in p.senses]
        pathways.append({"group": block.group, "leg": p.leg, "target": p.target, "source": p.source_name,
                         "terms": terms, "pd": p.pd is not None, "const": p.const is not None,
                         "window": None if p.window is None else p.window.dof,
                         "delay_s": None if p.delay is None else round(p.delay.seconds, 12)})
    literals = []
    for canonical, _aliases, lit, _g, _p, _f in literal_table(topo):
        if lit.tunable:
            literals.append([canonical, "tunable", lit.lower.value, lit.upper.value])
        else:
            literals.append([canonical, "fixed", lit.value.value])
    return {
        "format": FORMAT,
        "muscles": topo.muscle_names, "legs": topo.leg_names, "symmetric": topo.symmetric, "dofs": topo.dof_names,
        "phases": topo.phases.names if topo.phases else [],
        "groups": [[g.name, g.phases] for g in topo.groups],
        "output": [v.value for v in topo.output] if topo.output else None,
        "pathways": pathways, "literals": literals,
    }


def structure_hash(topo: Topology) -> str:
    """sha256 (hex) of `structure_payload(topo)`; `topo` must be resolved."""
    payload = json.dumps(structure_payload(topo), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(payload.encode()).hexdigest()
