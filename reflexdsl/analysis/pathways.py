"""Which pathways carry the stimulation: per-term activity of a recorded run, as a table and a heat map.

A term is one sensed quantity of one pathway (a length, velocity or force term, the PD's kp or kd, a
constant), pooled over legs.  For each we report the share of its group's time it is active (clipped terms:
above threshold; the others: non-zero), its mean and peak contribution to the target's stimulation while its
group is active, and its share of everything the target received (Σ|contribution| over the run).  A term that
is never active is *silent*; a residual slot whose terms are all silent (or active less than a stated share of
their group's time) cannot modulate anything.  Nor can a slot whose terms are active while their muscle's summed
stimulation sits clamped at an output bound (a signed length term below its threshold pulls the sum under the
0.01 floor): the *reaching* share counts only the time the target is inside the output range, and a slot active
often enough but reaching too rarely is *clamped*.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from reflexdsl.lang.backend.activity import AUTHORITY_AMPLITUDE, TermTrace, active_share, slot_terms

SILENT_SHARE = 0.0  # a term active in no step of its group is silent
SLOT_MIN_SHARE = 0.2  # a slot whose terms are active less than this share of group time is flagged
KIND_ORDER = ("const", "length", "velocity", "force", "kp", "kd")


@dataclass
class TermActivity:
    group: str
    target: str
    source: str
    kind: str  # length | velocity | force | kp | kd | const
    gain: str  # the parameter that scales it
    slot: str | None  # the residual slot that scales its gain or threshold
    active_share: float  # of its group's time
    mean: float  # mean contribution while its group is active
    peak: float  # largest |contribution|
    target_share: float  # Σ|contribution| / Σ|all contributions to the target|
    silent: bool
    reaching_share: float  # of its group's time: active with the target's stimulation not clamped


@dataclass
class SlotActivity:
    slot: str
    param: str
    active_share: float
    terms: int
    silent: bool
    weak: bool  # active, but less than SLOT_MIN_SHARE of its group's time
    reaching_share: float
    clamped: bool  # active often enough, but its target clamped at an output bound all but < SLOT_MIN_SHARE
    authority: float | None  # mean |Δ stimulation| of its muscles at a = ±AUTHORITY_AMPLITUDE, open loop


def term_activity(plan, trace: TermTrace) -> list[TermActivity]:
    """One row per (group, target, source, kind), legs pooled, in the plan's pathway order."""
    slot_of_index = {plan.table.index[p]: name for name, p in zip(plan.residual_names, plan.residual_params,
                                                                  strict=True)}
    keys: dict[tuple[str, str, str, str], list[int]] = {}
    for k, term in enumerate(plan.terms):
        info = plan.pathways[term.pathway]
        keys.setdefault((info.group, info.target, info.source, term.kind), []).append(k)
    magnitude = np.abs(trace.contribution).sum(axis=0)
    per_target: dict[str, float] = {}
    for (_g, target, _s, _k), cols in keys.items():
        per_target[target] = per_target.get(target, 0.0) + float(magnitude[cols].sum())
    rows = []
    order = {kind: i for i, kind in enumerate(KIND_ORDER)}
    by_pathway = sorted(keys.items(), key=lambda item: (min(plan.terms[c].pathway for c in item[1]),
                                                        order.get(item[0][3], len(order))))
    for (group, target, source, kind), cols in by_pathway:
        term = plan.terms[cols[0]]
        in_group = trace.in_group[:, cols]
        steps = int(in_group.sum())
        values = trace.contribution[:, cols][in_group]
        slot = slot_of_index.get(term.gain) or slot_of_index.get(term.threshold)
        share = active_share(trace, cols)
        total = per_target.get(target, 0.0)
        rows.append(TermActivity(
            group=group, target=target, source=source, kind=kind, gain=term.gain_name, slot=slot,
            active_share=share, mean=float(values.mean()) if steps else 0.0,
            peak=float(np.abs(values).max()) if steps else 0.0,
            target_share=float(magnitude[cols].sum() / total) if total > 0 else 0.0,
            silent=share <= SILENT_SHARE, reaching_share=active_share(trace, cols, reaching=True)))
    return rows


def slot_activity(plan, trace: TermTrace, authority: list[float] | None = None) -> list[SlotActivity]:
    """One row per residual slot; `authority` from `activity.slot_authority` (None: not computed)."""
    out = []
    authority = authority if authority is not None else [None] * len(plan.residual_names)
    for name, param, cols, moves in zip(plan.residual_names, plan.residual_params, slot_terms(plan), authority,
                                        strict=True):
        share = active_share(trace, cols)
        reaching = active_share(trace, cols, reaching=True)
        out.append(SlotActivity(slot=name, param=param, active_share=share, terms=len(cols),
                                silent=share <= SILENT_SHARE, weak=SILENT_SHARE < share < SLOT_MIN_SHARE,
                                reaching_share=reaching, clamped=share >= SLOT_MIN_SHARE and reaching < SLOT_MIN_SHARE,
                                authority=moves))
    return out


def warnings(terms: list[TermActivity], slots: list[SlotActivity]) -> list[str]:
    out = [f"silent residual slot {s.slot} = {s.param}: its pathway is never active, so the policy cannot "
           f"modulate anything through it" for s in slots if s.silent]
    out += [f"weak residual slot {s.slot} = {s.param}: active in {100 * s.active_share:.1f} % of its group's time "
            f"(< {100 * SLOT_MIN_SHARE:.0f} %)" for s in slots if s.weak]
    out += [f"clamped residual slot {s.slot} = {s.param}: its pathway is active in {100 * s.active_share:.1f} % of "
            f"its group's time, but its muscle's stimulation is clamped at an output bound all but "
            f"{100 * s.reaching_share:.1f} %, so the policy changes little through it" for s in slots if s.clamped]
    out += [f"silent pathway term {t.group}.{t.target} <- {t.source} {t.kind} (gain {t.gain})"
            for t in terms if t.silent]
    return out


def markdown(terms: list[TermActivity], slots: list[SlotActivity], title: str) -> str:
    lines = [f"# Pathway activity: {title}", "",
             "Legs pooled. *active*: share of the group's time the term is active (clipped terms above threshold); "
             "*mean*/*peak*: contribution to the target's stimulation while the group is active; "
             "*of target*: share of everything the target received.", "",
             "| group | target | source | term | gain | slot | active | mean | peak | of target | |",
             "|---|---|---|---|---|---|---:|---:|---:|---:|---|"]
    for t in terms:
        flag = "**silent**" if t.silent else ""
        lines.append(f"| {t.group} | {t.target} | {t.source} | {t.kind} | `{t.gain}` | {t.slot or ''} | "
                     f"{100 * t.active_share:.1f} % | {t.mean:+.4f} | {t.peak:.4f} | {100 * t.target_share:.1f} % | "
                     f"{flag} |")
    if slots:
        lines += ["", "## Residual slots", "",
                  "*reaching*: active while the target's stimulation is inside the output range (not clamped). "
                  f"*authority*: mean |Δ stimulation| of the slot's muscles over its group's time when a = "
                  f"±{AUTHORITY_AMPLITUDE} on it, the recorded inputs replayed (open loop).", "",
                  "| slot | parameter | terms | active | reaching | authority | |", "|---|---|---:|---:|---:|---:|---|"]
        for s in slots:
            flag = ("**silent**" if s.silent else "**weak**" if s.weak else "**clamped**" if s.clamped else "")
            moves = "" if s.authority is None else f"{s.authority:.3f}"
            lines.append(f"| {s.slot} | `{s.param}` | {s.terms} | {100 * s.active_share:.1f} % | "
                         f"{100 * s.reaching_share:.1f} % | {moves} | {flag} |")
    return "\n".join(lines) + "\n"


def as_json(terms: list[TermActivity], slots: list[SlotActivity], meta: dict) -> str:
    payload = {"meta": meta, "terms": [asdict(t) for t in terms], "slots": [asdict(s) for s in slots],
               "warnings": warnings(terms, slots)}
    return json.dumps(payload, indent=1, allow_nan=False) + "\n"


def heat_map(terms: list[TermActivity], path: str | Path, title: str) -> None:
    """Targets (rows, with their group) × terms (columns: source and kind), coloured by the term's share of its
    target's stimulation; silent terms are marked with ×, slot terms carry the slot's name."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    row_keys = list(dict.fromkeys((t.group, t.target) for t in terms))
    col_keys = list(dict.fromkeys((t.source, t.kind) for t in terms))
    grid = np.full((len(row_keys), len(col_keys)), np.nan)
    for t in terms:
        grid[row_keys.index((t.group, t.target)), col_keys.index((t.source, t.kind))] = 100 * t.target_share
    width = max(6.0, 0.32 * len(col_keys) + 2.5)
    height = max(3.0, 0.3 * len(row_keys) + 1.8)
    fig, ax = plt.subplots(figsize=(width, height), dpi=150)
    image = ax.imshow(np.ma.masked_invalid(grid), cmap="viridis", vmin=0, vmax=100, aspect="auto")
    for t in terms:
        r, c = row_keys.index((t.group, t.target)), col_keys.index((t.source, t.kind))
        if t.silent:
            ax.text(c, r, f"× {t.slot}" if t.slot else "×", ha="center", va="center", color="red", fontsize=8,
                    fontweight="bold")
        elif t.slot:
            ax.text(c, r, t.slot, ha="center", va="center", color="white" if t.target_share < 0.6 else "black",
                    fontsize=6)
    ax.set_xticks(range(len(col_keys)), [f"{s} {k}" for s, k in col_keys], rotation=70, ha="right", fontsize=7)
    ax.set_yticks(range(len(row_keys)), [f"{g}.{m}" for g, m in row_keys], fontsize=7)
    ax.set_xlabel("term (source, kind)", fontsize=8)
    ax.set_title(f"{title}\n(cells: the term's share of its target's stimulation; × silent term; aN residual slot)",
                 fontsize=8)
    bar = fig.colorbar(image, ax=ax, fraction=0.03, pad=0.01)
    bar.set_label("% of the target's stimulation", fontsize=7)
    bar.ax.tick_params(labelsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)

