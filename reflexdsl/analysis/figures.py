"""Figures in the paper's style, as PNG and SVG: gait-cycle profiles against the reference band,
score bars, symmetry/variability bars and residual-action RMS bars. Several runs sit side by side.

matplotlib's object API (`Figure`, no pyplot) keeps this free of global backend state.
"""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from reflexdsl.analysis.cycles import N_POINTS, SIDES
from reflexdsl.analysis.gait import BAND_CHANNEL, MEASURES, GaitAnalysis
from reflexdsl.fileio import atomic_write

LEFT_COLOR, RIGHT_COLOR, MEAN_COLOR, BAND_COLOR = "tab:blue", "tab:red", "black", "0.75"
SIDE_COLOR = {"left": LEFT_COLOR, "right": RIGHT_COLOR}
ROW_LABEL = {"hip": "Hip flexion (deg)", "knee": "Knee flexion (deg)", "ankle": "Ankle dorsiflexion (deg)",
             "grf": "Vertical GRF (BW)"}
KINEMATIC_SCORE_KEYS = (("score_avg", "Avg."), ("score_hip", "Hip"), ("score_knee", "Knee"),
                        ("score_ankle", "Ankle"))
SCORE_KEYS = (*KINEMATIC_SCORE_KEYS, ("score_grf", "GRF"))
FORMATS = ("png", "svg")


def write_figures(analyses: list[GaitAnalysis], out_dir: Path) -> list[Path]:
    """All figures for these runs; returns the files written."""
    runs = [a.metrics | {"label": a.label} for a in analyses]
    written = _save(profile_figure(analyses), out_dir / "gait_profiles")
    written += _save(score_figure(runs), out_dir / "scores")
    written += _save(symmetry_figure(runs), out_dir / "symmetry")
    if any("residual_rms" in r for r in runs):
        written += _save(residual_figure(runs), out_dir / "residual_rms")
    return written


def profile_figure(analyses: list[GaitAnalysis], measures: tuple[str, ...] = MEASURES,
                   title: str | None = None) -> Figure:
    """Rows: hip, knee, ankle, vertical GRF (or `measures`); one column per run. Thin left (blue) and right
    (red) cycles, their pooled mean (black), the reference band (gray), the score in each panel."""
    n = len(analyses)
    fig = Figure(figsize=(2.9 * n + 0.6, 2.15 * len(measures) + 0.5), layout="constrained")
    axes = fig.subplots(len(measures), n, squeeze=False, sharex=True, sharey="row")
    if title:
        fig.suptitle(title, fontsize=10)
    x = np.linspace(0.0, 100.0, N_POINTS)
    for col, analysis in enumerate(analyses):
        metrics = analysis.metrics
        title = analysis.label
        if metrics.get("target_speed_m_s") is not None:
            title += f"\n$v^*$ = {_speed_text(metrics['target_speed_m_s'])} m/s, $\\hat v$ = {metrics['speed_m_s']:.2f} m/s"
        else:
            title += f"\n$\\hat v$ = {metrics['speed_m_s']:.2f} m/s"
        axes[0, col].set_title(title, fontsize=9)
        for row, measure in enumerate(measures):
            ax = axes[row, col]
            band = analysis.reference[BAND_CHANNEL[measure]]
            ax.fill_between(band.percent, band.lower, band.upper, color=BAND_COLOR, alpha=0.6, linewidth=0,
                            label="reference")
            for side in SIDES:
                cycles = analysis.waveforms[measure][side]
                ax.plot(x, cycles.T, color=SIDE_COLOR[side], linewidth=0.5, alpha=0.45)
            ax.plot(x, analysis.pooled_mean(measure), color=MEAN_COLOR, linewidth=1.6)
            ax.text(0.97, 0.95, f"S = {metrics[f'score_{measure}']:.1f}", transform=ax.transAxes,
                    ha="right", va="top", fontsize=8,
                    bbox={"boxstyle": "round,pad=0.2", "facecolor": "white", "edgecolor": "0.6", "alpha": 0.85})
            ax.set_xlim(0, 100)
            ax.grid(True, linewidth=0.3, alpha=0.5)
            ax.tick_params(labelsize=7)
            if col == 0:
                ax.set_ylabel(ROW_LABEL[measure], fontsize=8)
            if row == len(measures) - 1:
                ax.set_xlabel("Gait cycle (%)", fontsize=8)
    handles = [
        Line2D([], [], color=LEFT_COLOR, linewidth=1, label="left cycles"),
        Line2D([], [], color=RIGHT_COLOR, linewidth=1, label="right cycles"),
        Line2D([], [], color=MEAN_COLOR, linewidth=1.6, label="mean"),
        Patch(color=BAND_COLOR, alpha=0.6, label=f"reference ({analyses[0].reference.name})"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=min(4, 2 * n), fontsize=8, frameon=False)
    return fig


def score_figure(runs: list[dict]) -> Figure:
    """Grouped bars of the kinematic average, hip, knee and ankle scores (left) and, in its own panel, the GRF
    score (right); both on the scores' 0-100 range, with value labels."""
    fig = Figure(figsize=(max(5.0, 1.6 * len(runs) + 2.6), 3.4), layout="constrained")
    ax, ax_grf = fig.subplots(1, 2, width_ratios=[4, max(1.2, 0.6 * len(runs) + 0.6)])
    score_bars(ax, runs, KINEMATIC_SCORE_KEYS)
    ax.set_ylabel("Human-reference score (%)", fontsize=8)
    ax.set_title("Kinematic scores", fontsize=9)
    fig.legend(*ax.get_legend_handles_labels(), fontsize=7, ncol=len(KINEMATIC_SCORE_KEYS),
               loc="outside lower center", frameon=False)
    score_bars(ax_grf, runs, (("score_grf", "GRF"),), colors=["tab:purple"])
    ax_grf.set_title("Vertical GRF score", fontsize=9)
    return fig


def score_bars(ax, runs: list[dict], keys, colors=None) -> list:
    """Grouped score bars on a 0-100 axis: the value inside the bar's top (above it when the bar is short)."""
    bars = _grouped_bars(ax, runs, keys, None, colors=colors)
    for container, (key, _) in zip(bars, keys, strict=True):
        for rect, run in zip(container, runs, strict=True):
            value = run.get(key)
            x = rect.get_x() + rect.get_width() / 2
            if value is None:
                ax.text(x, 2, "–", ha="center", va="bottom", fontsize=6)
            elif value >= 22:
                ax.text(x, value - 2, f"{value:.1f}", ha="center", va="top", fontsize=5.5, rotation=90,
                        color="white")
            else:
                ax.text(x, value + 2, f"{value:.1f}", ha="center", va="bottom", fontsize=5.5, rotation=90)
    ax.set_ylim(0, 100)
    ax.set_yticks(range(0, 101, 20))
    ax.margins(y=0)
    return bars


def symmetry_figure(runs: list[dict]) -> Figure:
    """Left-right waveform differences D_y (joints in deg, GRF in BW) and stride-time/length CV (%), one
    panel above the other so the runs share one row of tick labels at any count."""
    n = len(runs)
    fig = Figure(figsize=(max(4.6, 1.25 * n + 1.6), 6.4), layout="constrained")
    ax_joint, ax_grf, ax_cv = fig.subplots(3, 1, sharex=True)
    _grouped_bars(ax_joint, runs, (("dy_hip_deg", "Hip"), ("dy_knee_deg", "Knee"), ("dy_ankle_deg", "Ankle")),
                  "{:.2f}")
    ax_joint.set_ylabel("$D_y$ (deg)", fontsize=8)
    ax_joint.set_title("Left-right difference, joints", fontsize=9)
    _grouped_bars(ax_grf, runs, (("dy_grf_bw", "GRF"),), "{:.3f}", colors=["tab:purple"])
    ax_grf.set_ylabel("$D_y$ (BW)", fontsize=8)
    ax_grf.set_title("Left-right difference, vertical GRF", fontsize=9)
    _grouped_bars(ax_cv, runs, (("cv_stride_time_pct", "Time CV"), ("cv_stride_length_pct", "Length CV")), "{:.2f}",
                  colors=["tab:gray", "tab:olive"])
    ax_cv.set_ylabel("CV (%)", fontsize=8)
    ax_cv.set_title("Stride variability", fontsize=9)
    for ax in (ax_joint, ax_grf):
        ax.tick_params(axis="x", labelbottom=False)
    for ax in (ax_joint, ax_cv):
        ax.legend(fontsize=7, frameon=False, ncol=3, loc="upper right")
        ax.margins(y=0.3)
    return fig


def residual_figure(runs: list[dict]) -> Figure:
    """RMS of each residual channel per run. A run whose residual is zero throughout (a = 0) is marked once
    ("a = 0"), not with a 0.000 label per channel."""
    slots = list(dict.fromkeys(slot for r in runs for slot in r.get("residual_rms", {})))
    fig = Figure(figsize=(max(5.0, 1.4 * len(runs) + 2.0), 3.4), layout="constrained")
    ax = fig.subplots()
    rows = [r | {f"rms:{s}": r.get("residual_rms", {}).get(s) for s in slots} for r in runs]
    keys = tuple((f"rms:{s}", s) for s in slots)
    _grouped_bars(ax, rows, keys, "{:.3f}", skip_zero=True)
    top = max([v for r in rows for k, _ in keys if (v := r.get(k)) is not None] + [0.0])
    for i, r in enumerate(rows):
        if all(not r.get(k) for k, _ in keys):
            ax.text(i, 0.02 * (top or 1.0), "a = 0" if r.get("residual_rms") else "no residual", ha="center",
                    va="bottom", fontsize=7, color="0.3")
    ax.set_ylabel("Residual-action RMS", fontsize=8)
    ax.set_title("Residual-action RMS per channel", fontsize=9)
    ax.legend(fontsize=7, frameon=False)
    return fig


def _grouped_bars(ax, runs: list[dict], keys, fmt: str | None, colors=None, skip_zero: bool = False) -> list:
    """One group of bars per run, one bar per key; `fmt` labels each bar (None: no labels; a missing value
    reads "–", a zero nothing when `skip_zero`). Tick labels turn when they would collide."""
    n_keys = len(keys)
    width = 0.8 / n_keys
    x = np.arange(len(runs))
    colors = colors or [f"C{i}" for i in range(n_keys)]
    containers = []
    for i, (key, name) in enumerate(keys):
        values = [r.get(key) for r in runs]
        heights = [v if v is not None else 0.0 for v in values]
        bars = ax.bar(x + (i - (n_keys - 1) / 2) * width, heights, width, label=name, color=colors[i % len(colors)])
        containers.append(bars)
        if fmt is not None:
            labels = ["–" if v is None else "" if skip_zero and v == 0 else fmt.format(v) for v in values]
            ax.bar_label(bars, labels=labels, fontsize=6, padding=1, rotation=90 if n_keys > 3 else 0)
    names = [_run_name(r) for r in runs]
    longest = max((max(len(line) for line in name.split("\n")) for name in names), default=0)
    # about 1.6 characters of 7-pt text per 0.1 inch; turn the labels when a run's share of the axes is less
    width_in = ax.get_position().width * ax.figure.get_figwidth()
    crowded = len(runs) > 1 and longest * 0.065 > width_in / len(runs)
    ax.set_xticks(x, names, fontsize=7, rotation=25 if crowded or len(runs) > 3 else 0,
                  ha="right" if crowded or len(runs) > 3 else "center", rotation_mode="anchor")
    ax.tick_params(axis="y", labelsize=7)
    ax.grid(True, axis="y", linewidth=0.3, alpha=0.5)
    ax.set_axisbelow(True)
    ax.margins(y=0.15)
    return containers


def _run_name(run: dict) -> str:
    speed = run.get("target_speed_m_s")
    return run["label"] if speed is None else f"{run['label']}\n{_speed_text(speed)} m/s"


def _speed_text(speed: float) -> str:
    return f"{speed:.1f}" if round(speed, 1) == speed else f"{speed:.2f}"


def _save(fig: Figure, stem: Path) -> list[Path]:
    written = []
    with matplotlib.rc_context({"svg.hashsalt": "reflexdsl", "svg.fonttype": "none"}):
        for fmt in FORMATS:
            buffer = io.BytesIO()
            metadata = {"Date": None} if fmt == "svg" else {"Software": None}
            fig.savefig(buffer, format=fmt, dpi=150, metadata=metadata)
            path = stem.with_suffix(f".{fmt}")
            atomic_write(path, buffer.getvalue())
            written.append(path)
    return written
