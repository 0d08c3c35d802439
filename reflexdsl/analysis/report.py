"""Analysis of one or more runs: metrics.json, markdown tables in the layout of the paper's Tables 3-6
(and Table 8's residual-action RMS when present), and figures.

Rows are grouped by target speed v* (ascending; runs without one last) and keep the given order within
a group; where a group holds several runs, the best value of each column is bold, as in the paper.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from reflexdsl.analysis.gait import analyse
from reflexdsl.analysis.reference import DEFAULT_REFERENCE, ReferenceBands, load_reference
from reflexdsl.errors import UserError
from reflexdsl.fileio import write_json_atomic, write_text_atomic
from reflexdsl.trajectory import Trajectory

METRICS_FILE, TABLE_FILE = "metrics.json", "table.md"


def run_analysis(trajectories: list[Trajectory], labels: list[str] | None = None,
                 reference: str | Path | ReferenceBands = DEFAULT_REFERENCE, out_dir: str | Path | None = None,
                 target_speed: float | Sequence[float | None] | None = None, skip_first: int = 2,
                 skip_last: int = 1, *, figures: bool = True) -> dict[str, Any]:
    """Metrics of every trajectory; with `out_dir`, also metrics.json, table.md and the figures.

    `target_speed` is one speed for all runs or one per run (None: the trajectory's `target_speed_m_s`
    metadata, if any). Returns {"reference", "skip_first", "skip_last", "runs": [metrics + label], "files"}.
    """
    trajectories = list(trajectories)
    if not trajectories:
        raise UserError("no trajectory to analyse", exit_code=2)
    if labels is not None and len(labels) != len(trajectories):
        raise UserError(f"{len(labels)} label(s) for {len(trajectories)} trajectories",
                        hint="give one label per trajectory", exit_code=2)
    speeds = _per_run_speeds(target_speed, len(trajectories))
    bands = load_reference(reference)
    analyses = [analyse(traj, bands, speeds[i], skip_first, skip_last, labels[i] if labels else None)
                for i, traj in enumerate(trajectories)]
    result: dict[str, Any] = {
        "reference": bands.describe(),
        "skip_first": skip_first,
        "skip_last": skip_last,
        "runs": [{"label": a.label, **a.metrics} for a in analyses],
    }
    if out_dir is not None:
        out = Path(out_dir)
        written: list[Path] = []
        if figures:
            from reflexdsl.analysis.figures import write_figures  # matplotlib only when drawing

            written += write_figures(analyses, out)
        written.append(write_text_atomic(out / TABLE_FILE, format_table(result)))
        result["files"] = [p.name for p in written] + [METRICS_FILE]
        write_json_atomic(out / METRICS_FILE, json_safe(result))
    return result


def json_safe(obj: Any) -> Any:
    """`obj` with every NaN or ±inf float replaced by None, so metrics.json is valid JSON (a metric that cannot
    be measured, e.g. a symmetry index of a walk with no cycles of one leg, is null)."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _per_run_speeds(target_speed, n: int) -> list[float | None]:
    if target_speed is None or isinstance(target_speed, int | float):
        return [target_speed] * n
    speeds = list(target_speed)
    if len(speeds) == 1:
        return speeds * n
    if len(speeds) != n:
        raise UserError(f"{len(speeds)} target speeds for {n} trajectories",
                        hint="give one speed for all runs or one per run", exit_code=2)
    return speeds


# ------------------------------------------------------------------ tables
@dataclass(frozen=True)
class Column:
    header: str
    key: str
    digits: int
    best: str | None = None  # "min" | "max" | None


SPEED_COLUMNS = (
    Column("v̂ (m/s)", "speed_m_s", 2), Column("\\|Δv\\| (m/s)", "speed_error_m_s", 2, "min"),
    Column("L (m)", "stride_length_m", 2), Column("T (s)", "stride_time_s", 2), Column("N", "n_cycles", 0),
)
KINEMATIC_COLUMNS = (
    Column("v̂ (m/s)", "speed_m_s", 2), Column("Avg.", "score_avg", 1, "max"), Column("Hip", "score_hip", 1, "max"),
    Column("Knee", "score_knee", 1, "max"), Column("Ankle", "score_ankle", 1, "max"),
)
SYMMETRY_COLUMNS = (
    Column("Hip (deg)", "dy_hip_deg", 2, "min"), Column("Knee (deg)", "dy_knee_deg", 2, "min"),
    Column("Ankle (deg)", "dy_ankle_deg", 2, "min"), Column("GRF (BW)", "dy_grf_bw", 2, "min"),
)
VARIABILITY_COLUMNS = (
    Column("Time CV (%)", "cv_stride_time_pct", 2, "min"), Column("Length CV (%)", "cv_stride_length_pct", 2, "min"),
)


def format_table(metrics: dict[str, Any] | list[dict[str, Any]]) -> str:
    """Markdown tables for `run_analysis`'s result (or one `gait_metrics` dict, or a list of them)."""
    if isinstance(metrics, list):
        runs, head = metrics, {}
    elif "runs" in metrics:
        runs, head = metrics["runs"], metrics
    else:
        runs, head = [metrics], {}
    runs = [{"label": r.get("label") or Path(str(r.get("source", f"run {i + 1}"))).stem, **r}
            for i, r in enumerate(runs)]
    lines = []
    if head:
        ref = head["reference"]
        lines += [f"Reference band: {ref['name']} ({ref['title']}). Cycles: heel strike to heel strike, left and "
                  f"right pooled, first {head['skip_first']} and last {head['skip_last']} dropped.", ""]
    lines += ["**Speed tracking and stride measures** (paper Table 3): v* target and v̂ realized speed, "
              "L stride length, T stride time, N analysed cycles.", ""]
    lines += _grouped_table(runs, SPEED_COLUMNS)
    lines += ["", "**Human-reference kinematic scores** (paper Table 4): Avg. is the mean of hip, knee and ankle.", ""]
    lines += _grouped_table(runs, KINEMATIC_COLUMNS)
    lines += ["", "**Vertical GRF human-reference score** (paper Table 5).", ""]
    lines += _pivot_table(runs, "score_grf", 1, "max")
    lines += ["", "Mean-cycle vertical GRF peak (BW).", ""]
    lines += _pivot_table(runs, "grf_peak_bw", 2, None)
    lines += ["", "**(a) Left-right waveform differences D_y** (paper Table 6a).", ""]
    lines += _grouped_table(runs, SYMMETRY_COLUMNS)
    lines += ["", "**(b) Stride variability** (paper Table 6b).", ""]
    lines += _grouped_table(runs, VARIABILITY_COLUMNS)
    slots = list(dict.fromkeys(s for r in runs for s in r.get("residual_rms", {})))
    if slots:
        rows = [r | {f"rms:{s}": r.get("residual_rms", {}).get(s) for s in slots} for r in runs]
        columns = (Column("v̂ (m/s)", "speed_m_s", 2), Column("\\|Δv\\| (m/s)", "speed_error_m_s", 3),
                   *(Column(f"RMS {s}", f"rms:{s}", 3) for s in slots))
        lines += ["", "**Residual-action RMS per channel** (paper Table 8).", ""]
        lines += _grouped_table(rows, columns)
    return "\n".join(lines) + "\n"


def _groups(runs: list[dict]) -> list[tuple[float | None, list[dict]]]:
    speeds = list(dict.fromkeys(r.get("target_speed_m_s") for r in runs))
    speeds.sort(key=lambda v: (v is None, v if v is not None else 0.0))
    return [(v, [r for r in runs if r.get("target_speed_m_s") == v]) for v in speeds]


def _grouped_table(runs: list[dict], columns: Sequence[Column]) -> list[str]:
    lines = [_row(["v* (m/s)", "Method", *(c.header for c in columns)]),
             _row(["---:", ":---", *("---:" for _ in columns)])]
    for speed, group in _groups(runs):
        best = {c.key: _best([r.get(c.key) for r in group], c.best) for c in columns if len(group) > 1}
        for i, run in enumerate(group):
            cells = [_speed(speed) if i == 0 else "", str(run["label"])]
            cells += [_cell(run.get(c.key), c.digits, best.get(c.key)) for c in columns]
            lines.append(_row(cells))
    return lines


def _pivot_table(runs: list[dict], key: str, digits: int, best_mode: str | None) -> list[str]:
    """Methods as rows, target speeds as columns (the paper's Table 5 layout)."""
    groups = _groups(runs)
    labels = list(dict.fromkeys(str(r["label"]) for r in runs))
    cells: dict[tuple[str, float | None], Any] = {}
    for speed, group in groups:
        for run in group:
            if (str(run["label"]), speed) in cells:  # the same label twice at one speed: no pivot possible
                return _grouped_table(runs, (Column("Value", key, digits, best_mode),))
            cells[(str(run["label"]), speed)] = run.get(key)
    speeds = [speed for speed, _ in groups]
    headers = [f"{_speed(v)} m/s" if v is not None else "no v*" for v in speeds]
    best = {v: _best([cells.get((lab, v)) for lab in labels], best_mode) for v in speeds}
    lines = [_row(["Method", *headers]), _row([":---", *("---:" for _ in speeds)])]
    for label in labels:
        lines.append(_row([label, *(_cell(cells.get((label, v)), digits, best[v]) if (label, v) in cells else "–"
                                    for v in speeds)]))
    return lines


def _best(values: list, mode: str | None) -> float | None:
    numbers = [v for v in values if isinstance(v, int | float) and math.isfinite(v)]
    if mode is None or len(numbers) < 2:
        return None
    return min(numbers) if mode == "min" else max(numbers)


def _cell(value, digits: int, best: float | None) -> str:
    if value is None:
        return "–"
    text = f"{value:.{digits}f}" if digits else str(int(value))
    if best is not None and round(value, digits) == round(best, digits):
        return f"**{text}**"
    return text


def _speed(speed: float | None) -> str:
    return "–" if speed is None else f"{speed:.1f}" if round(speed, 1) == speed else f"{speed:.2f}"


def _row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(str(c).replace("|", "\\|") if "\\|" not in str(c) else str(c) for c in cells) + " |"
