"""The rule registry: every check, the diagnostic code it reports, and the stage it runs in, in order.

Stages: `declarations` look at the declarations alone; `references` resolve every name a pathway, group or
slot uses against them (so a group may be used before it is declared) and run only when the declarations
are sound enough (no E205/E206); `slots` run on the resolved topology.  Checks never raise: they yield
diagnostics.  To add a rule, write its function in the stage's module and list it here with its code.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

from reflexdsl.lang.checks import declarations, references, slots, values
from reflexdsl.lang.diagnostics import Diagnostic
from reflexdsl.lang.model.topology import Topology

DECLARATIONS, REFERENCES, SLOTS = "declarations", "references", "slots"
# the reference stage looks names up in the declarations, so these stop it
BLOCKING = ("E206", "E205")


@dataclass(frozen=True)
class Rule:
    code: str  # the one code the rule reports
    stage: str
    check: Callable[..., Iterator[Diagnostic]]  # Topology → diagnostics (stage slots: slots.Slots → ...)


RULES: tuple[Rule, ...] = (
    Rule("E206", DECLARATIONS, declarations.required_declarations),
    Rule("E205", DECLARATIONS, declarations.two_legs),
    Rule("E209", DECLARATIONS, declarations.reserved_word_as_name),
    Rule("E201", DECLARATIONS, declarations.declared_twice),
    Rule("E202", DECLARATIONS, declarations.unknown_phase),
    Rule("E204", DECLARATIONS, declarations.phases_in_order),
    Rule("E203", DECLARATIONS, declarations.empty_group),
    Rule("E210", DECLARATIONS, declarations.phase_listed_twice),
    Rule("W603", DECLARATIONS, declarations.groups_with_same_phases),
    Rule("E207", DECLARATIONS, declarations.unknown_body),
    Rule("W605", DECLARATIONS, declarations.not_in_body),
    Rule("E208", DECLARATIONS, declarations.unknown_gait_setting),
    Rule("E302", REFERENCES, references.unknown_group),
    Rule("E310", REFERENCES, references.side_suffixed_name),
    Rule("E301", REFERENCES, references.unknown_muscle),
    Rule("E307", REFERENCES, references.unknown_dof),
    Rule("E104", REFERENCES, references.missing_arrow),
    Rule("E309", REFERENCES, references.pathway_without_terms),
    Rule("E305", REFERENCES, references.term_given_twice),
    Rule("E312", REFERENCES, references.missing_argument),
    Rule("E308", REFERENCES, references.term_does_not_fit_source),
    Rule("W606", REFERENCES, references.gain_fixed_at_zero),
    Rule("E303", REFERENCES, values.undefined_constant),
    Rule("E306", REFERENCES, values.constant_of_wrong_kind),
    Rule("E404", REFERENCES, values.std_without_bounds),
    Rule("E403", REFERENCES, values.std_not_positive),
    Rule("E401", REFERENCES, values.bounds_in_wrong_order),
    Rule("E402", REFERENCES, values.value_outside_bounds),
    Rule("E311", REFERENCES, values.delay_without_unit),
    Rule("E405", REFERENCES, values.negative_delay),
    Rule("E409", REFERENCES, values.delay_too_long),
    Rule("W602", REFERENCES, values.pathway_without_delay),
    Rule("E406", REFERENCES, values.empty_output_range),
    Rule("E408", REFERENCES, values.std_default_not_positive),
    Rule("E407", REFERENCES, values.residual_scale_not_positive),
    Rule("E304", REFERENCES, references.pathway_listed_twice),
    Rule("W604", REFERENCES, references.unused_group),
    Rule("E503", SLOTS, slots.slot_on_fixed_value),
    Rule("E501", SLOTS, slots.slot_names_no_parameter),
    Rule("E505", SLOTS, slots.slot_on_gait_setting),
    Rule("E502", SLOTS, slots.slot_on_zero),
    Rule("E504", SLOTS, slots.parameter_in_two_slots),
    Rule("W607", SLOTS, slots.slot_silenced_by_bound),
)


def _stage(stage: str, subject) -> list[Diagnostic]:
    return [d for rule in RULES if rule.stage == stage for d in rule.check(subject)]


def run_checks(topo: Topology) -> list[Diagnostic]:
    """The declaration and reference stages on a built (unresolved) topology."""
    diagnostics = _stage(DECLARATIONS, topo)
    if any(d.code in BLOCKING for d in diagnostics):
        return diagnostics
    return diagnostics + _stage(REFERENCES, topo)


def check_slots(topo: Topology, override: list[str] | None = None) -> list[Diagnostic]:
    """The slot stage on a resolved topology: the file's slots, or `override` (names in action order)."""
    subject = slots.slots_of(topo, override)
    return [] if subject is None else _stage(SLOTS, subject)
