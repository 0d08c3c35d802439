"""Rules on the declarations alone (the first stage): what the file declares and how, before any name is
looked up.  One function per diagnostic code."""

from __future__ import annotations

from collections.abc import Iterator

from reflexdsl.lang.checks.common import report
from reflexdsl.lang.diagnostics import Diagnostic, Span, did_you_mean
from reflexdsl.lang.frontend.syntax import reserved_words
from reflexdsl.lang.model.bodies import BODIES, body_problem, known_body
from reflexdsl.lang.model.topology import GAIT_PHASES, GAIT_SETTINGS, TRUNK, Topology


def required_declarations(topo: Topology) -> Iterator[Diagnostic]:
    """E206: a topology names itself, its muscles and its legs."""
    first = Span(1, 1)
    if topo.name is None:
        yield report(topo, "E206", first, "the file does not name its topology",
                     "start the file with `topology NAME`, e.g. `topology my_controller`")
    if topo.muscles is None:
        yield report(topo, "E206", first, "the file does not declare its muscles",
                     "add `muscles hamstrings bifemsh glut_max iliopsoas rect_fem vasti gastroc soleus tib_ant`")
    elif not topo.muscles.names:
        yield report(topo, "E206", topo.muscles.span, "`muscles` lists no muscle", "name the muscles of one leg")
    if topo.legs is None:
        yield report(topo, "E206", first, "the file does not declare its legs",
                     "add `legs r l symmetric` (or `legs r l` for one parameter per leg)")


def two_legs(topo: Topology) -> Iterator[Diagnostic]:
    """E205: a walker has two legs."""
    if topo.legs is not None and len(topo.legs.names) != 2:
        yield report(topo, "E205", topo.legs.span, f"`legs` names {len(topo.legs.names)} legs; a walker has two",
                     "write `legs r l`: right leg first (phase column 0), then left")


def reserved_word_as_name(topo: Topology) -> Iterator[Diagnostic]:
    """E209: keywords of the grammar (and `trunk`) cannot name a muscle, leg, dof or group."""
    words = reserved_words() | {TRUNK}
    for kind, decl in (("muscle", topo.muscles), ("leg", topo.legs), ("dof", topo.dofs)):
        if decl is None:
            continue
        for name, span in zip(decl.names, decl.spans, strict=False):
            if name in words:
                yield report(topo, "E209", span, f"`{name}` is a reserved word and cannot name a {kind}",
                             "choose another name")
    for g in topo.groups:
        if g.name in words:
            yield report(topo, "E209", g.span, f"`{g.name}` is a reserved word and cannot name a group",
                         "choose another name, e.g. `st` or `sw`")


def _twice(topo: Topology, kind: str, items: list[tuple[str, Span | None]]) -> Iterator[Diagnostic]:
    seen: dict[str, Span | None] = {}
    for name, span in items:
        if name in seen:
            where = f" (first at line {seen[name].line})" if seen[name] else ""
            yield report(topo, "E201", span, f"{kind} `{name}` is declared twice{where}", "remove one of them")
        else:
            seen[name] = span


def declared_twice(topo: Topology) -> Iterator[Diagnostic]:
    """E201: a muscle, leg, dof, group, constant, gait setting or slot declared twice."""
    for kind, decl in (("muscle", topo.muscles), ("leg", topo.legs), ("dof", topo.dofs)):
        if decl is not None:
            yield from _twice(topo, kind, list(zip(decl.names, decl.spans, strict=False)))
    yield from _twice(topo, "group", [(g.name, g.span) for g in topo.groups])
    yield from _twice(topo, "constant", [(c.name, c.span) for c in topo.constants])
    yield from _twice(topo, "gait setting", [(g.name, g.span) for g in topo.gait])
    if topo.residual is not None:
        yield from _twice(topo, "residual slot", [(s.name, s.span) for s in topo.residual.slots])


def unknown_phase(topo: Topology) -> Iterator[Diagnostic]:
    """E202: every phase named in `phases` or in a group is one of the five gait phases."""
    hint_all = "the phases are " + " ".join(GAIT_PHASES)
    if topo.phases is not None:
        for name, span in zip(topo.phases.names, topo.phases.spans, strict=False):
            if name not in GAIT_PHASES:
                yield report(topo, "E202", span, f"unknown gait phase `{name}`",
                             did_you_mean(name, GAIT_PHASES) or hint_all)
    for g in topo.groups:
        for phase, span in zip(g.phases, g.phase_spans, strict=False):
            if phase not in GAIT_PHASES:
                yield report(topo, "E202", span, f"unknown gait phase `{phase}` in group `{g.name}`",
                             did_you_mean(phase, GAIT_PHASES) or hint_all)


def phases_in_order(topo: Topology) -> Iterator[Diagnostic]:
    """E204: `phases`, when written, lists the five gait phases in the state machine's order."""
    if topo.phases is None:
        return
    names = topo.phases.names
    if tuple(names) != GAIT_PHASES and all(n in GAIT_PHASES for n in names):
        yield report(topo, "E204", topo.phases.span, "`phases` must list the five gait phases in order",
                     "write `phases " + " ".join(GAIT_PHASES) + "` (the gait state machine's phase numbers 0..4)")


def empty_group(topo: Topology) -> Iterator[Diagnostic]:
    """E203: a phase group has at least one phase."""
    for g in topo.groups:
        if not g.phases:
            yield report(topo, "E203", g.span, f"group `{g.name}` has no phases",
                         f"list its phases, e.g. `group {g.name} = EarlyStance LateStance`")


def phase_listed_twice(topo: Topology) -> Iterator[Diagnostic]:
    """E210: a group lists each phase once."""
    for g in topo.groups:
        seen = set()
        for phase, span in zip(g.phases, g.phase_spans, strict=False):
            if phase in GAIT_PHASES and phase in seen:
                yield report(topo, "E210", span, f"phase `{phase}` is listed twice in group `{g.name}`",
                             "list each phase once")
            seen.add(phase)


def groups_with_same_phases(topo: Topology) -> Iterator[Diagnostic]:
    """W603: SCONE-style labels name a group by its phases, so two groups with the same phases collide."""
    by_set: dict[frozenset, str] = {}
    for g in topo.groups:
        if not g.phases:
            continue
        key = frozenset(g.phases)
        if key in by_set and by_set[key] != g.name:
            yield report(topo, "W603", g.span, f"groups `{by_set[key]}` and `{g.name}` have the same phases",
                         "SCONE-style labels (S.....) cannot tell them apart; merge the two groups")
        else:
            by_set.setdefault(key, g.name)


def unknown_body(topo: Topology) -> Iterator[Diagnostic]:
    """E207: `model NAME` names a known musculoskeletal body, `model "PATH"` a valid body description."""
    problem = body_problem(topo)
    if problem is None:
        return
    hint = "a body description: docs/MODEL.md, \"Bring your own model\"" if topo.model_is_file else \
        did_you_mean(topo.model, BODIES) or "known models: " + ", ".join(BODIES)
    yield report(topo, "E207", topo.decl_spans.get("model"), problem, hint)


def not_in_body(topo: Topology) -> Iterator[Diagnostic]:
    """W605: with `model NAME`, the declared muscles and dofs are the body's."""
    body = known_body(topo)
    if body is None:
        return
    for kind, decl, known in (("muscle", topo.muscles, body.muscles), ("dof", topo.dofs, body.dofs)):
        if decl is None:
            continue
        for name, span in zip(decl.names, decl.spans, strict=False):
            if name not in known:
                hint = did_you_mean(name, known) or f"{body.name} has: " + " ".join(known)
                yield report(topo, "W605", span, f"model {body.name} has no {kind} `{name}`", hint)


def unknown_gait_setting(topo: Topology) -> Iterator[Diagnostic]:
    """E208: `gait NAME = ...` names a setting of the gait state machine."""
    for g in topo.gait:
        if g.name not in GAIT_SETTINGS:
            yield report(topo, "E208", g.span, f"unknown gait setting `{g.name}`",
                         did_you_mean(g.name, GAIT_SETTINGS) or "gait settings: " + ", ".join(GAIT_SETTINGS))
