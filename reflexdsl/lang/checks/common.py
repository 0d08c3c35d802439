"""What every rule module shares: how a rule reports, and how it reads a value that may be a `$constant`."""

from __future__ import annotations

from collections.abc import Callable, Iterator

from reflexdsl.lang.diagnostics import Diagnostic, Span, make
from reflexdsl.lang.model.topology import Constant, Pathway, Topology, Value

Check = Callable[[Topology], Iterator[Diagnostic]]


def report(topo: Topology, code: str, span: Span | None, message: str, hint: str | None = None) -> Diagnostic:
    return make(code, topo.file, span, message, hint)


def constants(topo: Topology) -> dict[str, Constant]:
    return {c.name: c for c in topo.constants}


def number(topo: Topology, v: Value | None) -> float | None:
    """The number a value stands for before the passes run (None: absent, or an undefined `$constant`)."""
    if v is None:
        return None
    if v.const is not None:
        c = constants(topo).get(v.const)
        return None if c is None else c.value
    return v.value


def label(p: Pathway) -> str:
    """A pathway as written: `target` or `target <- source`."""
    return p.target if p.source is None else f"{p.target} <- {p.source}"
