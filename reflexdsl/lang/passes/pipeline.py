"""The passes `Topology -> Topology` that run after the checks, in the order of `PASSES`.

`resolve(topo)` runs them all; `reflexdsl compile --dump-after PASS` prints the model after one.  Each pass
returns a new topology and leaves its input alone; see the pass modules for what each fills in.
"""

from __future__ import annotations

from collections.abc import Callable

from reflexdsl.lang.model.topology import Topology
from reflexdsl.lang.passes.constants import resolve_constants
from reflexdsl.lang.passes.defaults import fill_defaults
from reflexdsl.lang.passes.sides import expand_sides
from reflexdsl.lang.passes.slots import bind_slots

PASSES: tuple[tuple[str, Callable[[Topology], Topology]], ...] = (
    ("resolve_constants", resolve_constants),
    ("fill_defaults", fill_defaults),
    ("expand_sides", expand_sides),
    ("bind_slots", bind_slots),
)


def resolve(topo: Topology, stop_after: str | None = None) -> Topology:
    """Run the passes in order (all of them, or up to and including `stop_after`)."""
    if topo.resolved:
        return topo
    for name, fn in PASSES:
        topo = fn(topo)
        if name == stop_after:
            return topo
    topo.resolved = True
    return topo
