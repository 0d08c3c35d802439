"""Checks on a built `Topology`: one function per rule, each returning diagnostics (checks never raise).

Pass 1 (SYMBOL_CHECKS) looks at the declarations alone; pass 2 (REFERENCE_CHECKS) resolves every name a
pathway, group or slot uses against them, so a group may be used before it is declared.  Residual slots
are checked on the resolved topology (RESIDUAL_CHECKS) because they name canonical parameters.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

from reflexdsl.lang.diagnostics import Diagnostic, Span, did_you_mean, make
from reflexdsl.lang.model import GAIT_PHASES, GAIT_SETTINGS, TRUNK, Param, Topology, Value
from reflexdsl.lang.models import DEFAULT_DOFS, MODELS
from reflexdsl.lang.syntax import reserved_words

Check = Callable[[Topology], Iterator[Diagnostic]]


def _d(topo: Topology, code: str, span: Span | None, message: str, hint: str | None = None) -> Diagnostic:
    return make(code, topo.file, span, message, hint)


# ---- pass 1: declarations ---------------------------------------------------------------------------

def check_required(topo: Topology) -> Iterator[Diagnostic]:
    first = Span(1, 1)
    if topo.name is None:
        yield _d(topo, "E206", first, "the file does not name its topology",
                 "start the file with `topology NAME`, e.g. `topology my_controller`")
    if topo.muscles is None:
        yield _d(topo, "E206", first, "the file does not declare its muscles",
                 "add `muscles hamstrings bifemsh glut_max iliopsoas rect_fem vasti gastroc soleus tib_ant`")
    elif not topo.muscles.names:
        yield _d(topo, "E206", topo.muscles.span, "`muscles` lists no muscle", "name the muscles of one leg")
    if topo.legs is None:
        yield _d(topo, "E206", first, "the file does not declare its legs",
                 "add `legs r l symmetric` (or `legs r l` for one parameter per leg)")


def check_legs(topo: Topology) -> Iterator[Diagnostic]:
    if topo.legs is not None and len(topo.legs.names) != 2:
        yield _d(topo, "E205", topo.legs.span, f"`legs` names {len(topo.legs.names)} legs; a walker has two",
                 "write `legs r l`: right leg first (phase column 0), then left")


def check_reserved(topo: Topology) -> Iterator[Diagnostic]:
    words = reserved_words() | {TRUNK}
    decls = [("muscle", topo.muscles), ("leg", topo.legs), ("dof", topo.dofs)]
    for kind, decl in decls:
        if decl is None:
            continue
        for name, span in zip(decl.names, decl.spans, strict=False):
            if name in words:
                yield _d(topo, "E209", span, f"`{name}` is a reserved word and cannot name a {kind}",
                         "choose another name")
    for g in topo.groups:
        if g.name in words:
            yield _d(topo, "E209", g.span, f"`{g.name}` is a reserved word and cannot name a group",
                     "choose another name, e.g. `st` or `sw`")


def _duplicates(topo: Topology, kind: str, items: list[tuple[str, Span | None]]) -> Iterator[Diagnostic]:
    seen: dict[str, Span | None] = {}
    for name, span in items:
        if name in seen:
            where = f" (first at line {seen[name].line})" if seen[name] else ""
            yield _d(topo, "E201", span, f"{kind} `{name}` is declared twice{where}", "remove one of them")
        else:
            seen[name] = span


def check_duplicates(topo: Topology) -> Iterator[Diagnostic]:
    for kind, decl in (("muscle", topo.muscles), ("leg", topo.legs), ("dof", topo.dofs)):
        if decl is not None:
            yield from _duplicates(topo, kind, list(zip(decl.names, decl.spans, strict=False)))
    yield from _duplicates(topo, "group", [(g.name, g.span) for g in topo.groups])
    yield from _duplicates(topo, "constant", [(c.name, c.span) for c in topo.constants])
    yield from _duplicates(topo, "gait setting", [(g.name, g.span) for g in topo.gait])
    if topo.residual is not None:
        yield from _duplicates(topo, "residual slot", [(s.name, s.span) for s in topo.residual.slots])


def check_phases(topo: Topology) -> Iterator[Diagnostic]:
    if topo.phases is None:
        return
    names = topo.phases.names
    for name, span in zip(names, topo.phases.spans, strict=False):
        if name not in GAIT_PHASES:
            yield _d(topo, "E202", span, f"unknown gait phase `{name}`",
                     did_you_mean(name, GAIT_PHASES) or "the phases are " + " ".join(GAIT_PHASES))
    if tuple(names) != GAIT_PHASES and all(n in GAIT_PHASES for n in names):
        yield _d(topo, "E204", topo.phases.span, "`phases` must list the five gait phases in order",
                 "write `phases " + " ".join(GAIT_PHASES) + "` (the gait state machine's phase numbers 0..4)")


def check_groups(topo: Topology) -> Iterator[Diagnostic]:
    by_set: dict[frozenset, str] = {}
    for g in topo.groups:
        if not g.phases:
            yield _d(topo, "E203", g.span, f"group `{g.name}` has no phases",
                     f"list its phases, e.g. `group {g.name} = EarlyStance LateStance`")
            continue
        seen = set()
        for phase, span in zip(g.phases, g.phase_spans, strict=False):
            if phase not in GAIT_PHASES:
                yield _d(topo, "E202", span, f"unknown gait phase `{phase}` in group `{g.name}`",
                         did_you_mean(phase, GAIT_PHASES) or "the phases are " + " ".join(GAIT_PHASES))
            elif phase in seen:
                yield _d(topo, "E210", span, f"phase `{phase}` is listed twice in group `{g.name}`",
                         "list each phase once")
            seen.add(phase)
        key = frozenset(g.phases)
        if key in by_set and by_set[key] != g.name:
            yield _d(topo, "W603", g.span, f"groups `{by_set[key]}` and `{g.name}` have the same phases",
                     "SCONE-style labels (S.....) cannot tell them apart; merge the two groups")
        else:
            by_set.setdefault(key, g.name)


def check_model(topo: Topology) -> Iterator[Diagnostic]:
    if topo.model is None:
        return
    model = MODELS.get(topo.model)
    if model is None:
        yield _d(topo, "E207", topo.decl_spans.get("model"), f"unknown model `{topo.model}`",
                 did_you_mean(topo.model, MODELS) or "known models: " + ", ".join(MODELS))
        return
    for kind, decl, known in (("muscle", topo.muscles, model.muscles), ("dof", topo.dofs, model.dofs)):
        if decl is None:
            continue
        for name, span in zip(decl.names, decl.spans, strict=False):
            if name not in known:
                hint = did_you_mean(name, known) or f"{model.name} has: " + " ".join(known)
                yield _d(topo, "W605", span, f"model {model.name} has no {kind} `{name}`", hint)


def check_gait(topo: Topology) -> Iterator[Diagnostic]:
    for g in topo.gait:
        if g.name not in GAIT_SETTINGS:
            yield _d(topo, "E208", g.span, f"unknown gait setting `{g.name}`",
                     did_you_mean(g.name, GAIT_SETTINGS) or "gait settings: " + ", ".join(GAIT_SETTINGS))


SYMBOL_CHECKS: tuple[Check, ...] = (check_required, check_legs, check_reserved, check_duplicates, check_phases,
                                    check_groups, check_model, check_gait)


# ---- pass 2: references -----------------------------------------------------------------------------

def _constants(topo: Topology) -> dict:
    return {c.name: c for c in topo.constants}


def _check_value(topo: Topology, v: Value | None, what: str, duration: bool = False) -> Iterator[Diagnostic]:
    if v is None or v.const is None:
        return
    table = _constants(topo)
    if v.const not in table:
        yield _d(topo, "E303", v.span, f"`{v.const}` is not defined",
                 did_you_mean(v.const, table) or f"define it first: `let {v.const} = ...`")
        return
    c = table[v.const]
    if c.unit is not None and not duration:
        yield _d(topo, "E306", v.span, f"`{v.const}` is a duration ({c.value:g} {c.unit}) but {what} is a number",
                 f"use a plain number here, or define `let {v.const} = {c.value:g}` without a unit")


def _val(topo: Topology, v: Value | None) -> float | None:
    if v is None:
        return None
    if v.const is not None:
        c = _constants(topo).get(v.const)
        return None if c is None else c.value
    return v.value


def _check_param(topo: Topology, p: Param | None, what: str) -> Iterator[Diagnostic]:
    if p is None:
        return
    for v in (p.value, p.std, p.lower, p.upper):
        yield from _check_value(topo, v, what)
    value, std = _val(topo, p.value), _val(topo, p.std)
    lo, hi = _val(topo, p.lower), _val(topo, p.upper)
    if p.std is not None and p.lower is None:
        yield _d(topo, "E404", p.std.span, f"{what} has a std but no bounds",
                 "a tunable value needs bounds: write `value ~ std in [lo, hi]`, or drop `~ std` to fix it")
    if std is not None and std <= 0:
        yield _d(topo, "E403", p.std.span, f"the std of {what} must be positive, not {std:g}",
                 "drop `~ std` for the default, or fix the value by removing the bounds")
    if lo is not None and hi is not None:
        if lo >= hi:
            yield _d(topo, "E401", p.lower.span, f"the bounds of {what} are [{lo:g}, {hi:g}]: lower must be below upper",
                     f"write `in [{min(lo, hi):g}, {max(lo, hi):g}]`" if lo != hi else
                     "to fix the value, write the number alone without bounds")
        elif value is not None and not lo <= value <= hi:
            yield _d(topo, "E402", p.value.span, f"{what} = {value:g} lies outside its bounds [{lo:g}, {hi:g}]",
                     "move the value inside the bounds or widen them")


def check_blocks(topo: Topology) -> Iterator[Diagnostic]:
    groups = {g.name for g in topo.groups}
    for block in topo.blocks:
        if block.group not in groups:
            yield _d(topo, "E302", block.group_span, f"unknown group `{block.group}`",
                     did_you_mean(block.group, groups) or f"declare it: `group {block.group} = EarlyStance ...`")


def check_pathway_names(topo: Topology) -> Iterator[Diagnostic]:
    muscles = topo.muscle_names
    legs = topo.leg_names
    if topo.dofs is not None:
        dofs = topo.dof_names
    else:
        dofs = list(MODELS[topo.model].dofs if topo.model in MODELS else DEFAULT_DOFS)
    for _block, p in topo.pathways():
        for role, name, span in (("target", p.target, p.target_span), ("source", p.source, p.source_span)):
            if name is None or name in muscles or (role == "source" and name == TRUNK):
                continue
            base, _, suffix = name.rpartition("_")
            if base in muscles and suffix in legs:
                yield _d(topo, "E310", span, f"`{name}`: pathways are written once for both legs",
                         f"write `{base}`; the compiler makes one copy per leg")
                continue
            choices = muscles + ([TRUNK] if role == "source" else [])
            yield _d(topo, "E301", span, f"unknown muscle `{name}`" + (" as a target" if name == TRUNK else ""),
                     (did_you_mean(name, choices) if name != TRUNK else None)
                     or ("the trunk is a source only: write `muscle <- trunk pd(...)`" if name == TRUNK
                         else "declared muscles: " + " ".join(muscles)))
        if p.window is not None and p.window.dof not in dofs:
            yield _d(topo, "E307", p.window.dof_span, f"unknown degree of freedom `{p.window.dof}`",
                     did_you_mean(p.window.dof, dofs) or "dofs: " + " ".join(dofs))


def check_pathway_terms(topo: Topology) -> Iterator[Diagnostic]:
    for block in topo.blocks:
        for i, p in enumerate(block.pathways):
            if p.senses or p.pd is not None or p.const is not None:
                continue
            nxt = block.pathways[i + 1] if i + 1 < len(block.pathways) else None
            if (p.source is None and nxt is not None and nxt.source is None and p.target_span and nxt.target_span
                    and nxt.target_span.line == p.target_span.line):
                yield _d(topo, "E104", nxt.target_span,
                         f"`{nxt.target}` after the target `{p.target}`: a source muscle needs the arrow",
                         f"write `{p.target} <- {nxt.target}` for feedback from {nxt.target} onto {p.target}")
                continue
            label = p.target if p.source is None else f"{p.target} <- {p.source}"
            yield _d(topo, "E309", p.target_span, f"pathway `{label}` has no terms",
                     "add a term: length(...), velocity(...), force(...), pd(...) or const(...)")
    for _block, p in topo.pathways():
        label = p.target if p.source is None else f"{p.target} <- {p.source}"
        seen = set()
        for term in p.senses:
            if term.sense in seen:
                yield _d(topo, "E305", term.span, f"`{term.sense}(...)` is given twice in `{label}`",
                         "merge them into one term")
            seen.add(term.sense)
            if term.gain is None:
                yield _d(topo, "E312", term.span, f"`{term.sense}(...)` in `{label}` has no gain",
                         f"write `{term.sense}(gain 1.0 in [0, 10])`")
        if p.source == TRUNK and p.senses:
            yield _d(topo, "E308", p.senses[0].span, "the trunk has no length, velocity or force",
                     "feedback from the trunk is `pd(kp ..., kd ..., ref ...)`")
        if p.pd is not None and p.source != TRUNK:
            yield _d(topo, "E308", p.pd.span, f"`pd(...)` reads the trunk pitch, but `{label}` reads a muscle",
                     f"write it as its own pathway: `{p.target} <- trunk pd(...)`")
        if p.pd is not None and p.pd.kp is None and p.pd.kd is None:
            yield _d(topo, "E312", p.pd.span, "`pd(...)` has neither `kp` nor `kd`",
                     "write `pd(kp 1.0 in [-10, 10], ref -0.105)`")
        if p.window is not None and p.window.pos_min is None and p.window.pos_max is None:
            yield _d(topo, "E312", p.window.span, "`window` has neither `min` nor `max`",
                     f"write `window {p.window.dof}(max -0.175 in [-1, 0])`")
        if p.window is not None and p.source == TRUNK:
            yield _d(topo, "E308", p.window.span, "a window gates muscle feedback, not trunk feedback",
                     "put the window on a muscle pathway")
        for term in p.senses:
            if term.gain is not None and not term.gain.tunable and _val(topo, term.gain.value) == 0:
                yield _d(topo, "W606", term.gain.span, f"the {term.sense} gain of `{label}` is fixed at 0",
                         "the term has no effect; remove it or give the gain bounds")


def check_values(topo: Topology) -> Iterator[Diagnostic]:
    for g in topo.gait:
        yield from _check_param(topo, g.value, f"`{g.name}`")
    for _block, p in topo.pathways():
        label = p.target if p.source is None else f"{p.target} <- {p.source}"
        for term in p.senses:
            yield from _check_param(topo, term.gain, f"the {term.sense} gain of `{label}`")
            yield from _check_param(topo, term.rest, f"the {term.sense} rest value of `{label}`")
        if p.pd is not None:
            for key in ("kp", "kd", "ref"):
                yield from _check_param(topo, getattr(p.pd, key), f"`{key}` of `{label}`")
        yield from _check_param(topo, p.const, f"the constant of `{label}`")
        if p.window is not None:
            yield from _check_param(topo, p.window.pos_min, f"the window min of `{label}`")
            yield from _check_param(topo, p.window.pos_max, f"the window max of `{label}`")
            lo, hi = _val(topo, p.window.pos_min.value) if p.window.pos_min else None, \
                _val(topo, p.window.pos_max.value) if p.window.pos_max else None
            if lo is not None and hi is not None and lo >= hi:
                yield _d(topo, "E401", p.window.span, f"the window of `{label}` is [{lo:g}, {hi:g}]",
                         "min must be below max")
        if p.delay is not None:
            v = p.delay.value
            yield from _check_value(topo, v, "a delay", duration=True)
            c = _constants(topo).get(v.const) if v.const else None
            unit = p.delay.unit or (c.unit if c else None)
            seconds = _val(topo, v)
            if unit is None and (v.const is None or c is not None):
                yield _d(topo, "E311", p.delay.span, f"the delay of `{label}` has no unit",
                         f"write `delay {seconds:g} ms` or `delay {seconds:g} s`" if seconds is not None
                         else "write e.g. `delay 20 ms`")
            if seconds is not None and seconds < 0:
                yield _d(topo, "E405", p.delay.span, f"the delay of `{label}` is negative", "delays are ≥ 0")
        elif p.senses or p.pd is not None:
            yield _d(topo, "W602", p.target_span, f"pathway `{label}` has no delay; it reads the current sensors",
                     "add e.g. `delay 20 ms` (write `delay 0 ms` to silence this)")
    if topo.output is not None:
        for v in topo.output:
            yield from _check_value(topo, v, "an output bound")
        lo, hi = (_val(topo, v) for v in topo.output)
        if lo is not None and hi is not None and lo >= hi:
            yield _d(topo, "E406", topo.decl_spans.get("output"), f"the output range [{lo:g}, {hi:g}] is empty",
                     "write `output in [0.01, 1]`")
    for v, what in ((topo.std_factor, "the std factor"), (topo.std_floor, "the std floor")):
        yield from _check_value(topo, v, what)
        x = _val(topo, v)
        if x is not None and x <= 0:
            yield _d(topo, "E408", v.span, f"{what} must be positive, not {x:g}", "SCONE's default is `std factor 0.1 floor 0.01`")
    if topo.residual is not None and topo.residual.scale is not None:
        yield from _check_value(topo, topo.residual.scale, "the residual scale")
        x = _val(topo, topo.residual.scale)
        if x is not None and x <= 0:
            yield _d(topo, "E407", topo.residual.scale.span, f"the residual scale must be positive, not {x:g}",
                     "the paper uses `residual scale 0.5`")


def check_pathway_duplicates(topo: Topology) -> Iterator[Diagnostic]:
    seen: dict[tuple[str, str, str], Span | None] = {}
    for block, p in topo.pathways():
        key = (block.group, p.target, p.source_name)
        if key in seen:
            first = seen[key]
            label = p.target if p.source_name == p.target else f"{p.target} <- {p.source_name}"
            yield _d(topo, "E304", p.target_span,
                     f"pathway `{label}` is listed twice in group `{block.group}`"
                     + (f" (first at line {first.line})" if first else ""),
                     "merge the terms into one pathway")
        else:
            seen[key] = p.target_span


def check_unused_groups(topo: Topology) -> Iterator[Diagnostic]:
    used = {b.group for b in topo.blocks if b.pathways}
    for g in topo.groups:
        if g.name not in used and g.phases:
            yield _d(topo, "W604", g.span, f"group `{g.name}` has no pathways", f"add `during {g.name} {{ ... }}` or remove it")


REFERENCE_CHECKS: tuple[Check, ...] = (check_blocks, check_pathway_names, check_pathway_terms, check_values,
                                       check_pathway_duplicates, check_unused_groups)


# ---- on the resolved topology: residual slots ---------------------------------------------------------

def check_slots(topo: Topology, override: list[str] | None = None) -> Iterator[Diagnostic]:
    """Residual slots name existing, tunable, non-zero parameters, each at most once."""
    from reflexdsl.lang.names import literal_table, parameter_table

    table = parameter_table(topo)
    fixed = {}
    for canonical, aliases, lit, _g, _p, _f in literal_table(topo):
        if not lit.tunable:
            for name in [canonical, *aliases]:
                fixed[name] = (canonical, lit.value.value)
    if override is not None:
        slots = [(f"a{i + 1}", ref, None) for i, ref in enumerate(override)]
        file = "<--residual>"
    elif topo.residual is not None:
        slots = [(s.name, s.ref, s.ref_span) for s in topo.residual.slots]
        file = topo.file
    else:
        return
    used: dict[str, str] = {}
    for slot, ref, span in slots:
        spec = table.lookup(ref)
        if spec is None:
            if ref in fixed:
                yield make("E503", file, span, f"slot `{slot}` names `{ref}`, which is a fixed value "
                           f"({fixed[ref][1]:g}), not a tunable parameter",
                           "give the literal bounds (`value in [lo, hi]`) to make it tunable")
            elif table.is_ambiguous(ref):
                yield make("E501", file, span, f"slot `{slot}`: `{ref}` is ambiguous (two groups share its phases)",
                           "use the canonical name, e.g. `sw.hamstrings.KL`")
            else:
                yield make("E501", file, span, f"slot `{slot}` names `{ref}`, which is not a parameter",
                           table.suggest(ref) or "`reflexdsl params FILE` lists every parameter")
            continue
        if spec.group is None:
            yield make("E505", file, span, f"slot `{slot}` names the gait setting `{spec.name}`",
                       "residual slots modulate reflex parameters; the gait state machine runs in the walker")
            continue
        if spec.value == 0:
            yield make("E502", file, span, f"slot `{slot}` modulates `{spec.name}`, whose nominal value is 0: "
                       "p = p0·(1 + λ·a) would stay 0", "choose a parameter with a non-zero nominal value")
        if spec.name in used:
            yield make("E504", file, span, f"slot `{slot}` modulates `{spec.name}`, already modulated by slot "
                       f"`{used[spec.name]}`", "each parameter may have one slot")
        used.setdefault(spec.name, slot)


def run_checks(topo: Topology) -> list[Diagnostic]:
    """Both passes; the reference pass runs only when the declarations are sound enough to resolve names."""
    diagnostics = [d for check in SYMBOL_CHECKS for d in check(topo)]
    if any(d.code in ("E206", "E205") for d in diagnostics):
        return diagnostics
    diagnostics += [d for check in REFERENCE_CHECKS for d in check(topo)]
    return diagnostics
