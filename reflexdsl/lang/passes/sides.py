"""Pass `expand_sides`: every pathway is written once per leg; `leg` is set on each copy."""

from __future__ import annotations

from reflexdsl.lang.model.topology import Topology


def expand_sides(topo: Topology) -> Topology:
    topo = topo.model_copy(deep=True)
    legs = topo.leg_names
    for block in topo.blocks:
        expanded = []
        for p in block.pathways:
            if p.leg is not None:
                expanded.append(p)
                continue
            for leg in legs:
                copy = p.model_copy(deep=True)
                copy.leg = leg
                expanded.append(copy)
        block.pathways = expanded
    return topo
