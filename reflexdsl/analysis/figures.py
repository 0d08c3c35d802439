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
SCORE_KEYS = (("score_avg", "Avg."), ("score_hip", "Hip"), ("score_knee", "Knee"), ("score_ankle", "Ankle"),
              ("score_grf", "GRF"))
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


def profile_figure(analyses: list[GaitAnalysis]) -> Figure:
    """Rows: hip, knee, ankle, vertical GRF; one column per run. Thin left (blue) and right (red) cycles,
    their pooled mean (black), the reference band (gray), the score in each panel."""
    n = len(analyses)
    fig = Figure(figsize=(2.9 * n + 0.6, 8.6), layout="constrained")
    axes = fig.subplots(len(MEASURES), n, squeeze=False, sharex=True, sharey="row")
    x = np.linspace(0.0, 100.0, N_POINTS)
    for col, analysis in enumerate(analyses):
        metrics = analysis.metrics
        title = analysis.label
        if metrics.get("target_speed_m_s") is not None:
            title += f"\n$v^*$ = {_speed_text(metrics['target_speed_m_s'])} m/s, $\\hat v$ = {metrics['speed_m_s']:.2f} m/s"
        else:
            title += f"\n$\\hat v$ = {metrics['speed_m_s']:.2f} m/s"
        axes[0, col].set_title(title, fontsize=9)
        for row, measure in enumerate(MEASURES):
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
            if row == len(MEASURES) - 1:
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
    """Grouped bars of the kinematic average, hip, knee, ankle and GRF scores, with value labels."""
    fig = Figure(figsize=(max(5.0, 1.6 * len(runs) + 2.0), 3.6), layout="constrained")
    ax = fig.subplots()
    _grouped_bars(ax, runs, SCORE_KEYS, "{:.1f}")
    ax.set_ylim(0, 128)
    ax.set_ylabel("Human-reference score (%)", fontsize=8)
    ax.set_title("Human-reference scores", fontsize=9)
    ax.legend(fontsize=7, ncol=len(SCORE_KEYS), loc="upper center", frameon=False)
    return fig


def symmetry_figure(runs: list[dict]) -> Figure:
    """Left-right waveform differences D_y (joints in deg, GRF in BW) and stride-time/length CV (%)."""
    fig = Figure(figsize=(max(8.0, 2.4 * len(runs) + 3.0), 3.4), layout="constrained")
    ax_joint, ax_grf, ax_cv = fig.subplots(1, 3, width_ratios=[3, 1.4, 2])
    _grouped_bars(ax_joint, runs, (("dy_hip_deg", "Hip"), ("dy_knee_deg", "Knee"), ("dy_ankle_deg", "Ankle")),
                  "{:.2f}")
    ax_joint.set_ylabel("$D_y$ (deg)", fontsize=8)
    ax_joint.set_title("Left-right difference, joints", fontsize=9)
    _grouped_bars(ax_grf, runs, (("dy_grf_bw", "GRF"),), "{:.3f}", colors=["tab:purple"])
    ax_grf.set_ylabel("$D_y$ (BW)", fontsize=8)
    ax_grf.set_title("Left-right difference, GRF", fontsize=9)
    _grouped_bars(ax_cv, runs, (("cv_stride_time_pct", "Time CV"), ("cv_stride_length_pct", "Length CV")), "{:.2f}",
                  colors=["tab:gray", "tab:olive"])
    ax_cv.set_ylabel("CV (%)", fontsize=8)
    ax_cv.set_title("Stride variability", fontsize=9)
    for ax in (ax_joint, ax_cv):
        ax.legend(fontsize=7, frameon=False)
    return fig


def residual_figure(runs: list[dict]) -> Figure:
    slots = list(dict.fromkeys(slot for r in runs for slot in r.get("residual_rms", {})))
    fig = Figure(figsize=(max(5.0, 1.4 * len(runs) + 2.0), 3.4), layout="constrained")
    ax = fig.subplots()
    rows = [r | {f"rms:{s}": r.get("residual_rms", {}).get(s) for s in slots} for r in runs]
    _grouped_bars(ax, rows, tuple((f"rms:{s}", s) for s in slots), "{:.3f}")
    ax.set_ylabel("Residual-action RMS", fontsize=8)
    ax.set_title("Residual-action RMS per channel", fontsize=9)
    ax.legend(fontsize=7, frameon=False)
    return fig


def _grouped_bars(ax, runs: list[dict], keys, fmt: str, colors=None) -> None:
    n_keys = len(keys)
    width = 0.8 / n_keys
    x = np.arange(len(runs))
    colors = colors or [f"C{i}" for i in range(n_keys)]
    for i, (key, name) in enumerate(keys):
        values = [r.get(key) for r in runs]
        heights = [v if v is not None else 0.0 for v in values]
        bars = ax.bar(x + (i - (n_keys - 1) / 2) * width, heights, width, label=name, color=colors[i % len(colors)])
        labels = [fmt.format(v) if v is not None else "–" for v in values]
        ax.bar_label(bars, labels=labels, fontsize=6, padding=1, rotation=90 if n_keys > 3 else 0)
    ax.set_xticks(x, [_run_name(r) for r in runs], fontsize=7, rotation=20 if len(runs) > 3 else 0)
    ax.tick_params(axis="y", labelsize=7)
    ax.grid(True, axis="y", linewidth=0.3, alpha=0.5)
    ax.set_axisbelow(True)
    ax.margins(y=0.15)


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
