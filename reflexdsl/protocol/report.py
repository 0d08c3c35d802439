"""The protocol's report: the paper's Tables 3-9 with the paper's value beside each of ours, its Figs. 3-13
and side-by-side videos, as report.md and one self-contained report.html (figures embedded), plus
results.json (every aggregate) under the run folder.

A cell is the mean ± sd over the starts that yield the number (survival as k/N); the paper's value follows
in parentheses. Rows for the paper's methods this run lacks say that they are missing and why.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from reflexdsl.fileio import write_json_atomic, write_text_atomic

from .cache import CACHE_FOLDER, Cache, CacheState
from .episodes import Plan
from .groups import CURVES_TITLE, FigureEntry, Group, _experiment_groups, _nominal_condition, collect
from .paper import level_key, paper_push, paper_speeds, paper_title, paper_value, speed_key
from .spec import METHOD_NAMES, METHOD_ORDER

REPORT_MD, REPORT_HTML, RESULTS_JSON, FIGURES = "report.md", "report.html", "results.json", "figures"


# ------------------------------------------------------------------ cells
def stat(values: Sequence[float], digits: int) -> str:
    values = [v for v in values if v is not None and math.isfinite(v)]
    if not values:
        return "–"
    mean = float(np.mean(values))
    if len(values) == 1:
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {float(np.std(values)):.{digits}f}"


def beside(ours: str, paper, digits: int) -> str:
    if paper is None:
        return ours
    text = ("Yes" if paper else "No") if isinstance(paper, bool) else f"{paper:.{digits}f}" if digits else str(paper)
    return f"{ours} ({text})"


@dataclass
class Table:
    title: str
    caption: str
    header: list[str]
    rows: list[list[str]]
    notes: list[str] = field(default_factory=list)
    anchor: str = ""


# ------------------------------------------------------------------ the tables
def _speeds(plan: Plan) -> list[float]:
    return sorted(set(paper_speeds()) | {c.speed for c in plan.protocol.controllers})


def _missing_reason(plan: Plan, method: str, speed: float) -> str:
    listed = [r for r in plan.controllers if r.controller.method == method and abs(r.controller.speed - speed) < 1e-9]
    if listed:
        return "; ".join(f"{r.label}: {r.missing}" for r in listed if r.missing) or "not run"
    return f"no {METHOD_NAMES[method]} controller at {_v(speed)} m/s in this protocol"


def _nominal_rows(plan: Plan, groups, table: str):
    """(speed, method, group or None, missing reason) in the paper's row order; CMA-ES rows (not in the paper's
    nominal tables) after the paper's three methods."""
    condition = _nominal_condition(plan)
    out = []
    for speed in _speeds(plan):
        for method in METHOD_ORDER:
            found = [g for (i, name), g in groups.items() if condition is not None and name == condition.name
                     and g.method == method and abs(g.speed - speed) < 1e-9]
            if found:
                out += [(speed, method, g, None) for g in found]
            elif paper_value(table, speed_key(speed), method, _first_key(table)) is not None:
                out.append((speed, method, None, _missing_reason(plan, method, speed)))
    return out


def _first_key(table: str) -> str:
    return {"table3": "speed_m_s", "table4": "score_avg", "table5": "score_grf", "table6": "dy_hip_deg"}[table]


def _row_label(method: str, g: Group | None) -> str:
    return METHOD_NAMES[method] if g is None else g.label


def _v(speed: float) -> str:
    return f"{speed:.1f}" if round(speed, 1) == speed else f"{speed:g}"


def _gait_table(plan, groups, table: str, title: str, caption: str, columns, extra_first=None) -> Table:
    rows, notes = [], []
    last_speed = None
    for speed, method, g, _missing in _nominal_rows(plan, groups, table):
        cells = [_v(speed) if speed != last_speed else "", _row_label(method, g)]
        last_speed = speed
        if extra_first:
            cells.append(g.survived() if g is not None else "missing")
        for key, digits in columns:
            paper = paper_value(table, speed_key(speed), method, key)
            ours = stat(g.metric(key), digits) if g is not None else "missing"
            cells.append(beside(ours, paper, digits))
        rows.append(cells)
        if g is not None and (why := g.why_no_gait()) is not None:
            notes.append(f"{g.label} at {_v(speed)} m/s has no gait metrics: {why}.")
    return Table(title, caption, ["v* (m/s)", "Method", *(["walked"] if extra_first else []),
                                  *(h for h, _ in columns_headers(columns, table))], rows, notes)


HEADERS = {"speed_m_s": "v̂ (m/s)", "speed_error_m_s": "|Δv| (m/s)", "stride_length_m": "L (m)",
           "stride_time_s": "T (s)", "n_cycles": "N", "score_avg": "Avg.", "score_hip": "Hip", "score_knee": "Knee",
           "score_ankle": "Ankle", "dy_hip_deg": "Hip (deg)", "dy_knee_deg": "Knee (deg)",
           "dy_ankle_deg": "Ankle (deg)", "dy_grf_bw": "GRF (BW)", "cv_stride_time_pct": "Time CV (%)",
           "cv_stride_length_pct": "Length CV (%)"}


def columns_headers(columns, table):
    return [(HEADERS[k], d) for k, d in columns]


def table3(plan, groups) -> Table:
    return _gait_table(plan, groups, "table3", "Table 3. Speed tracking and stride measures",
                       "Nominal walking. v* target and v̂ realized speed (gait analysis: COM over the analysed "
                       "cycles), |Δv| the speed error, L stride length, T stride time, N analysed cycles; walked = "
                       "starts that completed the episode.",
                       [("speed_m_s", 2), ("speed_error_m_s", 2), ("stride_length_m", 2), ("stride_time_s", 2),
                        ("n_cycles", 0)], extra_first=True)


def table4(plan, groups) -> Table:
    return _gait_table(plan, groups, "table4", "Table 4. Human-reference kinematic scores",
                       "Scores (%) of the mean hip, knee and ankle cycle against the human reference band; Avg. is "
                       "the mean of the three.",
                       [("speed_m_s", 2), ("score_avg", 1), ("score_hip", 1), ("score_knee", 1), ("score_ankle", 1)])


def table5(plan, groups) -> Table:
    speeds = _speeds(plan)
    rows_by_label: dict[tuple[str, str], list[str]] = {}
    for speed, method, g, _ in _nominal_rows(plan, groups, "table5"):
        name = _row_label(method, g)
        row = rows_by_label.setdefault((method, name), [name] + ["–"] * len(speeds))
        paper = paper_value("table5", speed_key(speed), method, "score_grf")
        row[1 + speeds.index(speed)] = beside(stat(g.metric("score_grf"), 1) if g else "missing", paper, 1)
    ordered = sorted(rows_by_label.items(), key=lambda item: METHOD_ORDER.index(item[0][0]))
    return Table("Table 5. Vertical GRF human-reference scores",
                 "Score (%) of the mean vertical GRF cycle (body weights) against the human reference band.",
                 ["Method", *(f"{_v(v)} m/s" for v in speeds)], [row for _, row in ordered])


def table6(plan, groups) -> tuple[Table, Table]:
    a = _gait_table(plan, groups, "table6", "Table 6a. Left–right waveform differences D_y",
                    "RMS difference between the mean left and mean right cycle; lower is more symmetric.",
                    [("dy_hip_deg", 2), ("dy_knee_deg", 2), ("dy_ankle_deg", 2), ("dy_grf_bw", 2)])
    b = _gait_table(plan, groups, "table6", "Table 6b. Stride variability",
                    "Coefficient of variation 100 σ/μ of stride time and stride length over the analysed cycles.",
                    [("cv_stride_time_pct", 2), ("cv_stride_length_pct", 2)])
    b.notes = []  # said once, under (a)
    return a, b


def _by_method(groups: list[Group]) -> list[tuple[int, str]]:
    """The controllers among `groups`, residual first, then the CMA-ES baseline, then the others."""
    order = ("residual", "cmaes", "e2e", "dep")
    seen = {(g.rc.index, g.label): g.method for g in groups}
    return sorted(seen, key=lambda k: (order.index(seen[k]), k[0]))


def table7(plan, groups) -> Table:
    weak = _experiment_groups(plan, groups, "weakness")
    levels = sorted({g.condition.sweep_level() for g in weak if g.condition.sweep_level() is not None})
    controllers = _by_method(weak)
    header = ["Soleus"]
    for _, label in controllers:
        header += [f"{label} duration (s)", f"{label} full"]
    rows = []
    for level in levels:
        row = [f"{100 * level:.0f}%"]
        for index, _ in controllers:
            g = next((g for g in weak if g.rc.index == index and g.condition.sweep_level() == level), None)
            paper = (plan_paper_row("table7", level, g.method) if g else {}) or {}
            row.append(beside(stat(g.outcome("survived_s"), 2), paper.get("survived_s"), 2) if g else "–")
            row.append(beside(g.survived(), paper.get("full"), 0) if g else "–")
        rows.append(row)
    notes = _missing_methods(plan, weak, ("residual", "cmaes"), "the weakness conditions")
    return Table("Table 7. Survival under soleus weakness",
                 f"Time walked (s, of {plan.protocol.duration_s:g}) and starts that completed the episode (k/N), "
                 "per soleus strength (Fmax of both soleus muscles scaled).", header, rows, notes)


def plan_paper_row(table: str, level: float, method: str) -> dict | None:
    from .paper import paper_results

    return paper_results()[table]["values"].get(level_key(level), {}).get(method)


def _missing_methods(plan, groups, methods, where: str) -> list[str]:
    present = {g.method for g in groups}
    return [f"{METHOD_NAMES[m]} is missing from {where}: {_missing_reason(plan, m, 1.2)}." for m in methods
            if m not in present]


def missing_table(plan) -> Table:
    """Every (method, speed) of the paper's tables that this run lacks, and why: said once for all tables."""
    rows = []
    for speed in paper_speeds():
        for method in METHOD_ORDER:
            have = [r for r in plan.controllers if r.controller.method == method and not r.missing
                    and abs(r.controller.speed - speed) < 1e-9]
            if method == "cmaes" and speed != 1.2 or have:
                continue
            tables = "3-6" + (", 7-9" if method in ("residual", "cmaes") and speed == 1.2 else "")
            curve = any(r.controller.curve for r in plan.controllers if r.controller.method == method
                        and abs(r.controller.speed - speed) < 1e-9)
            rows.append([METHOD_NAMES[method], _v(speed), tables, _missing_reason(plan, method, speed)
                         + (f"; its training so far: figure '{CURVES_TITLE}'" if curve else "")])
    return Table("Missing controllers", "The paper's rows this run has no controller for; their cells read "
                 "'missing' beside the paper's value.", ["Method", "v* (m/s)", "Tables", "Why"], rows)


def table8(plan, groups) -> Table:
    weak = [g for g in _experiment_groups(plan, groups, "weakness") if g.method == "residual"]
    levels = sorted({g.condition.sweep_level() for g in weak if g.condition.sweep_level() is not None})
    slots = list(dict.fromkeys(s for g in weak for s in g.slots()))
    several = len({g.rc.index for g in weak}) > 1
    header = ["Soleus", *(["Controller"] if several else []), "Realized speed (m/s)", "Speed error (m/s)",
              *(f"RMS a{i + 1}" for i in range(len(slots)))]
    rows = []
    for level in levels:
        for g in sorted((g for g in weak if g.condition.sweep_level() == level), key=lambda g: g.rc.index):
            paper = plan_paper_row("table8", level, "residual") or {}
            row = [f"{100 * level:.0f}%", *([g.label] if several else []),
                   beside(stat(g.outcome("speed_m_s"), 3), paper.get("speed_m_s"), 3),
                   beside(stat(g.speed_errors(), 3), paper.get("speed_error_m_s"), 3)]
            row += [beside(stat(g.rms(s), 3), paper.get("rms_a3") if i == 2 else None, 3) for i, s in enumerate(slots)]
            rows.append(row)
    params = next((r.get("residual_params") for g in weak for r in g.results if r.get("residual_params")), {})
    notes = [f"a{i + 1} = {params.get(s, s)}" for i, s in enumerate(slots)]
    notes += ["Realized speed here is distance / time walked over the whole episode (as in the paper's Table 8); "
              "the paper reports RMS for a3 only."] if weak else []
    notes += _missing_methods(plan, weak, ("residual",), "the weakness conditions")
    return Table("Table 8. Residual-Reflex RL under soleus weakness",
                 "Realized speed, speed error and the RMS of each residual channel over the episode, per soleus "
                 "strength.", header, rows, ["; ".join(notes[: len(slots)])] + notes[len(slots):] if slots else notes)


def table9(plan, groups) -> Table:
    push = _experiment_groups(plan, groups, "push")
    rows = []
    for index, label in _by_method(push):
        mine = sorted((g for g in push if g.rc.index == index),
                      key=lambda g: (g.condition.pushes[0].period is not None, g.condition.pushes[0].force))
        for g in mine:
            p = g.condition.pushes[0]
            kind = "single" if p.period is None else f"every {p.period:g} s"
            paper = paper_push(g.method, kind, p.force) or {}
            rows.append([label, kind, " + ".join(f"{q.force:g}" for q in g.condition.pushes),
                         beside(stat(g.outcome("survived_s"), 1), paper.get("survived_s"), 1), g.survived(),
                         beside(stat(g.outcome("speed_m_s"), 3), paper.get("speed_m_s"), 3)])
    first = push[0].condition.pushes[0] if push else None
    caption = "Backward torso pushes" + (f" of {first.duration:g} s from t = {first.start:g} s" if first else "")
    return Table("Table 9. External backward push perturbation",
                 caption + "; time walked (s), starts that completed the episode, speed = distance / time walked.",
                 ["Method", "Perturbation", "Force (N)", "Duration (s)", "full", "Speed (m/s)"], rows,
                 _missing_methods(plan, push, ("residual", "cmaes"), "the push conditions"))


def overview(plan, groups, damaged: dict[str, str] | None = None) -> Table:
    rows, notes = [], []
    damaged = damaged or {}
    for r in plan.controllers:
        c = r.controller
        mine = [g for g in groups.values() if g.rc.index == r.index]
        done = sum(len(g.results) for g in mine)
        planned = sum(len(g.keys) for g in mine)
        bad = len({k for g in mine for k in g.keys if k in damaged})
        source = c.policy or c.params or ""
        status = f"missing: {r.missing}" + (f"; its training so far: figure '{CURVES_TITLE}'" if c.curve else "") \
            if r.missing else f"{done}/{planned} episodes" + (
            f" ({bad} damaged in the cache)" if bad else "")
        rows.append([c.label, _v(c.speed), METHOD_NAMES[c.method], source, status])
    if damaged:
        notes.append(f"{len(damaged)} cached episode record(s) are damaged and count as not run (results.json "
                     "'damaged' says why); rerun the protocol without --report-only to run them again.")
    return Table("Controllers", "Every controller of the protocol and what ran.",
                 ["Label", "v* (m/s)", "Method", "Source", "Status"], rows, notes)


def all_tables(plan, groups, damaged: dict[str, str] | None = None) -> list[Table]:
    a, b = table6(plan, groups)
    return [overview(plan, groups, damaged), missing_table(plan), table3(plan, groups), table4(plan, groups),
            table5(plan, groups), a, b, table7(plan, groups), table8(plan, groups), table9(plan, groups)]


# ------------------------------------------------------------------ rendering the report
def _md_table(t: Table) -> str:
    def row(cells):
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"

    lines = [f"### {t.title}", "", t.caption, "", row(t.header), row([":---"] * 2 + ["---:"] * (len(t.header) - 2))]
    lines += [row(r) for r in t.rows] or [row(["(no rows: the protocol has no such condition)"] + [""] * (len(t.header) - 1))]
    lines += [""] + [f"- {n}" for n in t.notes if n] if t.notes else []
    return "\n".join(lines) + "\n"


def markdown(plan, tables: list[Table], figures: list[FigureEntry], stats_text: str) -> str:
    p = plan.protocol
    out = [f"# {p.title or p.name}", "", p.description.strip(), "",
           f"Reproducing §4 of {paper_title()}. Each cell: our mean ± sd over the starts (one value: one start), "
           "the paper's value in parentheses; survival as k/N starts.", "", stats_text, ""]
    out += [_md_table(t) for t in tables]
    out += ["## Figures", ""]
    for f in figures:
        if f.file is None:
            out += [f"**{f.title}** — not drawn: {f.caption}", ""]
        elif f.video:
            out += [f"**{f.title}** — [{f.file}]({f.file}). {f.caption}", ""]
        else:
            out += [f"**{f.title}.** {f.caption}", "", f"![{f.title}]({f.file})", ""]
    return "\n".join(out)


_CSS = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0 1.5em;font-size:13px}th,td{border:1px solid #ccc;padding:3px 7px}
td{text-align:right}td.t,th{text-align:left}th{background:#f2f2f2}caption{text-align:left;
caption-side:top;font-size:13px;color:#444;padding:4px 0}figure{margin:1.5em 0}img{max-width:100%;height:auto;
border:1px solid #eee}figcaption{font-size:13px;color:#444}.notes{font-size:12px;color:#555}video{max-width:100%}"""

_CHECK = """<script>
window.addEventListener('load',function(){var imgs=document.images,ok=0;for(var i=0;i<imgs.length;i++)
{if(imgs[i].complete&&imgs[i].naturalWidth>0)ok++;}document.body.setAttribute('data-images',ok+'/'+imgs.length);});
</script>"""


def _align(cell) -> str:
    """Numbers (and the cells that stand for one) right-aligned, words left."""
    text = str(cell)
    return "" if not text or text[0] in "0123456789-–" or text.startswith("missing (") else " class='t'"


def page(plan, tables: list[Table], figures: list[FigureEntry], out_dir: Path, stats_text: str) -> str:
    p = plan.protocol
    e = html.escape
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{e(p.title or p.name)}</title>"
             f"<style>{_CSS}</style>{_CHECK}</head><body>", f"<h1>{e(p.title or p.name)}</h1>",
             f"<p>{e(p.description.strip())}</p>",
             f"<p>Reproducing §4 of {e(paper_title())}. Each cell: our mean ± sd over the starts (one value: one "
             "start), the paper's value in parentheses; survival as k/N starts.</p>", f"<p>{e(stats_text)}</p>"]
    for t in tables:
        parts.append(f"<h3>{e(t.title)}</h3><table><caption>{e(t.caption)}</caption><tr>"
                     + "".join(f"<th>{e(h)}</th>" for h in t.header) + "</tr>")
        for r in t.rows:
            parts.append("<tr>" + "".join(f"<td{_align(c)}>{e(str(c))}</td>" for c in r) + "</tr>")
        parts.append("</table>")
        if t.notes:
            parts.append("<ul class='notes'>" + "".join(f"<li>{e(n)}</li>" for n in t.notes if n) + "</ul>")
    parts.append("<h2>Figures</h2>")
    for f in figures:
        if f.file is None:
            parts.append(f"<p><b>{e(f.title)}</b> — not drawn: {e(f.caption)}</p>")
        elif f.video:
            parts.append(f"<figure><video controls src='{e(f.file)}'></video><figcaption><b>{e(f.title)}.</b> "
                         f"{e(f.caption)} (<a href='{e(f.file)}'>{e(f.file)}</a>)</figcaption></figure>")
        else:
            data = base64.b64encode((out_dir / f.file).read_bytes()).decode()
            parts.append(f"<figure><img alt='{e(f.title)}' src='data:image/png;base64,{data}'>"
                         f"<figcaption><b>{e(f.title)}.</b> {e(f.caption)}</figcaption></figure>")
    parts.append("</body></html>")
    return "\n".join(parts)


def aggregates(plan, groups) -> dict:
    out = []
    for (_index, condition), g in sorted(groups.items()):
        out.append({"controller": g.label, "method": g.method, "speed": g.speed, "condition": condition,
                    "experiment": g.condition.experiment, "level": g.condition.sweep_level(),
                    "episodes": len(g.keys), "finished": len(g.results), "survived": g.survived(),
                    "survived_s": g.outcome("survived_s"), "speed_m_s": g.outcome("speed_m_s"),
                    "residual_rms": {s: g.rms(s) for s in g.slots()},
                    "metrics": g.mean_metrics(), "episode_keys": g.keys})
    return {"protocol": plan.protocol.model_dump(), "groups": out,
            "missing": {r.label + f" @ {r.controller.speed:g}": r.missing for r in plan.controllers if r.missing}}


def write_report(plan: Plan, out_dir, stats_text: str = "", render: bool = True,
                 state: CacheState | None = None) -> list[Path]:
    """report.md, report.html and results.json from the verified records of the cache (`state`, a scan of it);
    a damaged record counts as not run, and the overview says how many each controller has."""
    from .figures import write_protocol_figures

    out = Path(out_dir)
    if state is None:
        state = Cache(out).scan(plan.episodes)
    groups = collect(plan, out, state)
    tables = all_tables(plan, groups, state.damaged)
    figures = write_protocol_figures(plan, groups, out, render=render)
    results = aggregates(plan, groups)
    results["damaged"] = dict(sorted(state.damaged.items()))
    written = [write_text_atomic(out / REPORT_MD, markdown(plan, tables, figures, stats_text)),
               write_text_atomic(out / REPORT_HTML, page(plan, tables, figures, out, stats_text)),
               write_json_atomic(out / RESULTS_JSON, results)]
    return written


def output_problems(out_dir) -> list[str]:
    """What stands where the report's files and folders go (a folder named report.html, a file named figures):
    found before any episode runs, not after."""
    out = Path(out_dir)
    problems = [f"{out / name} is a folder; the report writes a file there"
                for name in (REPORT_MD, REPORT_HTML, RESULTS_JSON) if (out / name).is_dir()]
    problems += [f"{out / name} is not a folder; the report writes its {name} there"
                 for name in (FIGURES, "videos", CACHE_FOLDER) if (out / name).exists() and not (out / name).is_dir()]
    return problems
