"""Rules on residual slots (the third stage, on the resolved topology, because slots name canonical
parameters): each slot names an existing, tunable, non-zero reflex parameter, each parameter at most once.
The slots are the file's, or the names given on the command line (`--residual`), checked the same way."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass, field

from reflexdsl.lang.diagnostics import Diagnostic, Span, make
from reflexdsl.lang.model.names import ParameterTable, ParamSpec, field_names, literal_table, parameter_table
from reflexdsl.lang.model.topology import SENSE_FIELDS, Topology


@dataclass
class SlotRef:
    slot: str  # a1, a2, ...
    ref: str  # the name as written
    span: Span | None
    spec: ParamSpec | None  # the parameter it names, if any


@dataclass
class Slots:
    """What the slot rules look at: the slots, the parameter table and the fixed literals by every name."""

    file: str
    table: ParameterTable
    refs: list[SlotRef] = field(default_factory=list)
    fixed: dict[str, tuple[str, float]] = field(default_factory=dict)  # any name → (canonical, value)
    # gain or threshold of a clipped sense term → (its threshold's canonical name, the sense)
    clipped: dict[str, tuple[str, str]] = field(default_factory=dict)
    values: dict[str, float] = field(default_factory=dict)  # canonical → value (a parameter file's, or literals)


def slots_of(topo: Topology, override: list[str] | None = None) -> Slots | None:
    """The slots to check: `override` (names in action order) or the file's; None when there are none."""
    table = parameter_table(topo)
    if override is not None:
        written = [(f"a{i + 1}", ref, None) for i, ref in enumerate(override)]
        file = "<--residual>"
    elif topo.residual is not None:
        written = [(s.name, s.ref, s.ref_span) for s in topo.residual.slots]
        file = topo.file
    else:
        return None
    slots = Slots(file, table, [SlotRef(slot, ref, span, table.lookup(ref)) for slot, ref, span in written])
    for canonical, aliases, lit, _g, _p, _f in literal_table(topo):
        if not lit.tunable:
            for name in [canonical, *aliases]:
                slots.fixed[name] = (canonical, lit.value.value)
    for block, p in topo.pathways():
        for term in p.senses:
            if term.clip and term.rest is not None and term.rest.tunable:
                gain_f, rest_f = SENSE_FIELDS[term.sense]
                rest = field_names(topo, block.group, p, rest_f)[0]
                slots.clipped[rest] = (rest, term.sense)
                if term.gain is not None:
                    slots.clipped[field_names(topo, block.group, p, gain_f)[0]] = (rest, term.sense)
    slots.values = {spec.name: spec.value for spec in table.specs}
    return slots


AT_BOUND_SHARE = 0.025  # a threshold within this share of its range from the upper bound "sits at" it


def slot_silenced_by_bound(slots: Slots) -> Iterator[Diagnostic]:
    """W607: a slot on a clipped term whose threshold sits at the top of its range can only act while the
    sensed value exceeds that threshold, which it may never do (CMA-ES switches a pathway off this way)."""
    for s in _reflex_slots(slots):
        if s.spec.name not in slots.clipped:
            continue
        rest, sense = slots.clipped[s.spec.name]
        spec = slots.table.lookup(rest)
        value = slots.values.get(rest, spec.value)
        if value >= spec.upper - AT_BOUND_SHARE * (spec.upper - spec.lower):
            yield make("W607", slots.file, s.span,
                       f"slot `{s.slot}` modulates `{s.spec.name}`, whose {sense} term is clipped at `{rest}` = "
                       f"{value:g}, at the top of its range [{spec.lower:g}, {spec.upper:g}]: the pathway fires only "
                       f"while the {sense} exceeds {value:g}, and may never do",
                       "lower the threshold or its upper bound, leave the term signed, or choose another slot; "
                       "`reflexdsl inspect` measures how often the pathway fires")


def silenced_slots(topo: Topology, values: dict[str, float], source: str | None = None) -> list[Diagnostic]:
    """W607 for parameter values other than the literals (a parameter file's, named by `source`), on a
    resolved topology."""
    subject = slots_of(topo)
    if subject is None:
        return []
    subject.values = {**subject.values, **values}
    found = list(slot_silenced_by_bound(subject))
    if source is not None:
        found = [dataclasses.replace(d, message=d.message.replace(" = ", f" = (in {source}) ", 1)) for d in found]
    return found


def slot_on_fixed_value(slots: Slots) -> Iterator[Diagnostic]:
    """E503: a slot modulates a tunable parameter, not a fixed literal."""
    for s in slots.refs:
        if s.spec is None and s.ref in slots.fixed:
            yield make("E503", slots.file, s.span, f"slot `{s.slot}` names `{s.ref}`, which is a fixed value "
                       f"({slots.fixed[s.ref][1]:g}), not a tunable parameter",
                       "give the literal bounds (`value in [lo, hi]`) to make it tunable")


def slot_names_no_parameter(slots: Slots) -> Iterator[Diagnostic]:
    """E501: a slot names a parameter (by any accepted spelling, unambiguously)."""
    for s in slots.refs:
        if s.spec is not None or s.ref in slots.fixed:
            continue
        if slots.table.is_ambiguous(s.ref):
            yield make("E501", slots.file, s.span, f"slot `{s.slot}`: `{s.ref}` is ambiguous (two groups share "
                       "its phases)", "use the canonical name, e.g. `sw.hamstrings.KL`")
        else:
            yield make("E501", slots.file, s.span, f"slot `{s.slot}` names `{s.ref}`, which is not a parameter",
                       slots.table.suggest(s.ref) or "`reflexdsl params FILE` lists every parameter")


def slot_on_gait_setting(slots: Slots) -> Iterator[Diagnostic]:
    """E505: slots modulate reflex parameters; the gait state machine runs in the walker."""
    for s in slots.refs:
        if s.spec is not None and s.spec.group is None:
            yield make("E505", slots.file, s.span, f"slot `{s.slot}` names the gait setting `{s.spec.name}`",
                       "residual slots modulate reflex parameters; the gait state machine runs in the walker")


def _reflex_slots(slots: Slots) -> Iterator[SlotRef]:
    """The slots that name a reflex parameter (the ones the other rules have not rejected)."""
    for s in slots.refs:
        if s.spec is not None and s.spec.group is not None:
            yield s


def slot_on_zero(slots: Slots) -> Iterator[Diagnostic]:
    """E502: p = p0·(1 + λ·a) stays 0 when p0 is 0."""
    for s in _reflex_slots(slots):
        if s.spec.value == 0:
            yield make("E502", slots.file, s.span, f"slot `{s.slot}` modulates `{s.spec.name}`, whose nominal value "
                       "is 0: p = p0·(1 + λ·a) would stay 0", "choose a parameter with a non-zero nominal value")


def parameter_in_two_slots(slots: Slots) -> Iterator[Diagnostic]:
    """E504: each parameter has at most one slot."""
    used: dict[str, str] = {}
    for s in _reflex_slots(slots):
        if s.spec.name in used:
            yield make("E504", slots.file, s.span, f"slot `{s.slot}` modulates `{s.spec.name}`, already modulated "
                       f"by slot `{used[s.spec.name]}`", "each parameter may have one slot")
        used.setdefault(s.spec.name, s.slot)
