"""Pass `bind_slots`: residual slots get the canonical name of the parameter they modulate."""

from __future__ import annotations

from reflexdsl.lang.model.names import parameter_table
from reflexdsl.lang.model.topology import Topology


def bind_slots(topo: Topology) -> Topology:
    topo = topo.model_copy(deep=True)
    if topo.residual is None:
        return topo
    table = parameter_table(topo)
    for slot in topo.residual.slots:
        spec = table.lookup(slot.ref)
        slot.param = spec.name if spec is not None else None
    return topo
