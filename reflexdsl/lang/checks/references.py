"""Rules on names and terms (the second stage): every name a pathway or block uses resolves against the
declarations, and every pathway's terms fit its source.  One function per diagnostic code."""

from __future__ import annotations

from collections.abc import Iterator

from reflexdsl.lang.checks.common import label, number, report
from reflexdsl.lang.diagnostics import Diagnostic, Span, did_you_mean
from reflexdsl.lang.model.bodies import DEFAULT_DOFS, known_body
from reflexdsl.lang.model.topology import TRUNK, Pathway, Topology


def unknown_group(topo: Topology) -> Iterator[Diagnostic]:
    """E302: `during GROUP` names a declared group (declared anywhere in the file)."""
    groups = {g.name for g in topo.groups}
    for block in topo.blocks:
        if block.group not in groups:
            yield report(topo, "E302", block.group_span, f"unknown group `{block.group}`",
                         did_you_mean(block.group, groups) or f"declare it: `group {block.group} = EarlyStance ...`")


def _unresolved_muscles(topo: Topology) -> Iterator[tuple[str, str, Span | None]]:
    """(role, name, span) of each pathway target or source that is not a declared muscle (or the trunk)."""
    muscles = topo.muscle_names
    for _block, p in topo.pathways():
        for role, name, span in (("target", p.target, p.target_span), ("source", p.source, p.source_span)):
            if name is None or name in muscles or (role == "source" and name == TRUNK):
                continue
            yield role, name, span


def _side_suffixed(topo: Topology, name: str) -> str | None:
    """`soleus` for `soleus_r` when `soleus` is a muscle and `r` a leg."""
    base, _, suffix = name.rpartition("_")
    return base if base in topo.muscle_names and suffix in topo.leg_names else None


def side_suffixed_name(topo: Topology) -> Iterator[Diagnostic]:
    """E310: pathways are written once for both legs, so a muscle inside one carries no side."""
    for _role, name, span in _unresolved_muscles(topo):
        base = _side_suffixed(topo, name)
        if base is not None:
            yield report(topo, "E310", span, f"`{name}`: pathways are written once for both legs",
                         f"write `{base}`; the compiler makes one copy per leg")


def unknown_muscle(topo: Topology) -> Iterator[Diagnostic]:
    """E301: a pathway's target and source are declared muscles (a source may also be the trunk)."""
    muscles = topo.muscle_names
    for role, name, span in _unresolved_muscles(topo):
        if _side_suffixed(topo, name) is not None:
            continue
        choices = muscles + ([TRUNK] if role == "source" else [])
        yield report(topo, "E301", span, f"unknown muscle `{name}`" + (" as a target" if name == TRUNK else ""),
                     (did_you_mean(name, choices) if name != TRUNK else None)
                     or ("the trunk is a source only: write `muscle <- trunk pd(...)`" if name == TRUNK
                         else "declared muscles: " + " ".join(muscles)))


def unknown_dof(topo: Topology) -> Iterator[Diagnostic]:
    """E307: a window gates on a declared degree of freedom (or the body's, when `dofs` is not written)."""
    if topo.dofs is not None:
        dofs = topo.dof_names
    else:
        body = known_body(topo)
        dofs = list(body.dofs if body is not None else DEFAULT_DOFS)
    for _block, p in topo.pathways():
        if p.window is not None and p.window.dof not in dofs:
            yield report(topo, "E307", p.window.dof_span, f"unknown degree of freedom `{p.window.dof}`",
                         did_you_mean(p.window.dof, dofs) or "dofs: " + " ".join(dofs))


def _termless(topo: Topology) -> Iterator[tuple[Pathway, Pathway | None]]:
    """(pathway, the pathway after it in its block) for each pathway without terms."""
    for block in topo.blocks:
        for i, p in enumerate(block.pathways):
            if p.senses or p.pd is not None or p.const is not None:
                continue
            yield p, block.pathways[i + 1] if i + 1 < len(block.pathways) else None


def _arrow_missing(p: Pathway, nxt: Pathway | None) -> bool:
    """`tib_ant soleus force(...)` parses as two pathways on one line, the first without terms."""
    return (p.source is None and nxt is not None and nxt.source is None and p.target_span is not None
            and nxt.target_span is not None and nxt.target_span.line == p.target_span.line)


def missing_arrow(topo: Topology) -> Iterator[Diagnostic]:
    """E104: a source muscle is written with the arrow, `target <- source`."""
    for p, nxt in _termless(topo):
        if _arrow_missing(p, nxt):
            yield report(topo, "E104", nxt.target_span,
                         f"`{nxt.target}` after the target `{p.target}`: a source muscle needs the arrow",
                         f"write `{p.target} <- {nxt.target}` for feedback from {nxt.target} onto {p.target}")


def pathway_without_terms(topo: Topology) -> Iterator[Diagnostic]:
    """E309: a pathway has at least one term."""
    for p, nxt in _termless(topo):
        if not _arrow_missing(p, nxt):
            yield report(topo, "E309", p.target_span, f"pathway `{label(p)}` has no terms",
                         "add a term: length(...), velocity(...), force(...), pd(...) or const(...)")


def term_given_twice(topo: Topology) -> Iterator[Diagnostic]:
    """E305: a pathway has each of length, velocity and force at most once."""
    for _block, p in topo.pathways():
        seen = set()
        for term in p.senses:
            if term.sense in seen:
                yield report(topo, "E305", term.span, f"`{term.sense}(...)` is given twice in `{label(p)}`",
                             "merge them into one term")
            seen.add(term.sense)


def missing_argument(topo: Topology) -> Iterator[Diagnostic]:
    """E312: a sense term has a gain, `pd` a kp or kd, a window a min or max."""
    for _block, p in topo.pathways():
        for term in p.senses:
            if term.gain is None:
                yield report(topo, "E312", term.span, f"`{term.sense}(...)` in `{label(p)}` has no gain",
                             f"write `{term.sense}(gain 1.0 in [0, 10])`")
        if p.pd is not None and p.pd.kp is None and p.pd.kd is None:
            yield report(topo, "E312", p.pd.span, "`pd(...)` has neither `kp` nor `kd`",
                         "write `pd(kp 1.0 in [-10, 10], ref -0.105)`")
        if p.window is not None and p.window.pos_min is None and p.window.pos_max is None:
            yield report(topo, "E312", p.window.span, "`window` has neither `min` nor `max`",
                         f"write `window {p.window.dof}(max -0.175 in [-1, 0])`")


def term_does_not_fit_source(topo: Topology) -> Iterator[Diagnostic]:
    """E308: the trunk feeds back through `pd` only; `pd` and windows need the source they are made for."""
    for _block, p in topo.pathways():
        if p.source == TRUNK and p.senses:
            yield report(topo, "E308", p.senses[0].span, "the trunk has no length, velocity or force",
                         "feedback from the trunk is `pd(kp ..., kd ..., ref ...)`")
        if p.pd is not None and p.source != TRUNK:
            yield report(topo, "E308", p.pd.span, f"`pd(...)` reads the trunk pitch, but `{label(p)}` reads a muscle",
                         f"write it as its own pathway: `{p.target} <- trunk pd(...)`")
        if p.window is not None and p.source == TRUNK:
            yield report(topo, "E308", p.window.span, "a window gates muscle feedback, not trunk feedback",
                         "put the window on a muscle pathway")


def gain_fixed_at_zero(topo: Topology) -> Iterator[Diagnostic]:
    """W606: a term whose gain is fixed at 0 does nothing."""
    for _block, p in topo.pathways():
        for term in p.senses:
            if term.gain is not None and not term.gain.tunable and number(topo, term.gain.value) == 0:
                yield report(topo, "W606", term.gain.span, f"the {term.sense} gain of `{label(p)}` is fixed at 0",
                             "the term has no effect; remove it or give the gain bounds")


def pathway_listed_twice(topo: Topology) -> Iterator[Diagnostic]:
    """E304: a group has one pathway per (target, source)."""
    seen: dict[tuple[str, str, str], Span | None] = {}
    for block, p in topo.pathways():
        key = (block.group, p.target, p.source_name)
        if key in seen:
            first = seen[key]
            written = p.target if p.source_name == p.target else f"{p.target} <- {p.source_name}"
            yield report(topo, "E304", p.target_span,
                         f"pathway `{written}` is listed twice in group `{block.group}`"
                         + (f" (first at line {first.line})" if first else ""),
                         "merge the terms into one pathway")
        else:
            seen[key] = p.target_span


def unused_group(topo: Topology) -> Iterator[Diagnostic]:
    """W604: every group with phases has pathways."""
    used = {b.group for b in topo.blocks if b.pathways}
    for g in topo.groups:
        if g.name not in used and g.phases:
            yield report(topo, "W604", g.span, f"group `{g.name}` has no pathways",
                         f"add `during {g.name} {{ ... }}` or remove it")
