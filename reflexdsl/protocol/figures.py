"""The report's figures, numbered as in the paper: Fig. 3 score bars, Figs. 4-6 gait profiles per speed,
Fig. 7 vertical GRF grid, Fig. 8 symmetry/variability bars, Fig. 9 gait-cycle snapshots, Figs. 10-11 speed and
residual RMS against soleus strength, Fig. 12 profiles across strength levels, Fig. 13 push filmstrip, and
side-by-side videos. Each returns the FigureEntry the report lists (file None, with the reason, when it
cannot be drawn)."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from reflexdsl.analysis import figures as af
from reflexdsl.analysis.cycles import N_POINTS
from reflexdsl.analysis.gait import BAND_CHANNEL, analyse
from reflexdsl.errors import UserError

from .episodes import Cache
from .groups import CURVES_TITLE, FigureEntry, Group, _experiment_groups, _nominal_condition
from .paper import level_key, paper_results, paper_speeds, speed_key
from .spec import METHOD_NAMES, METHOD_ORDER

DPI = 130


def _save(fig: Figure, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with matplotlib.rc_context({"svg.hashsalt": "reflexdsl"}):
        fig.savefig(path, dpi=DPI, metadata={"Software": None})


def _analysis(out: Path, g: Group):
    """The gait analysis of the group's first analysed start (the noise-free start where it has one)."""
    cache = Cache(out)
    for r in g.results:
        if r.get("metrics"):
            try:
                return analyse(cache.trajectory(r["key"]), target_speed=g.speed, label=g.label)
            except UserError:
                continue
    return None


def _nominal_groups(plan, groups, speed=None) -> list[Group]:
    condition = _nominal_condition(plan)
    found = [g for (i, name), g in groups.items() if condition is not None and name == condition.name
             and (speed is None or abs(g.speed - speed) < 1e-9)]
    return sorted(found, key=lambda g: (g.speed, METHOD_ORDER.index(g.method), g.rc.index))


def write_protocol_figures(plan, groups, out: Path, render: bool = True) -> list[FigureEntry]:
    folder = out / "figures"
    entries = [fig3(plan, groups, folder)]
    nominal = _nominal_groups(plan, groups)
    speeds = sorted({g.speed for g in nominal})
    analyses = {id(g): _analysis(out, g) for g in nominal}
    for number, speed in zip((4, 5, 6), paper_speeds(), strict=True):
        here = [analyses[id(g)] for g in nominal if abs(g.speed - speed) < 1e-9 and analyses[id(g)] is not None]
        title = f"Fig. {number}. Gait-cycle profiles at {speed:g} m/s"
        if not here:
            entries.append(FigureEntry(title, None, f"no controller at {speed:g} m/s walked long enough to analyse"))
            continue
        fig = af.profile_figure(here, measures=("hip", "knee", "ankle"))
        name = f"figures/fig{number:02d}_profiles_{speed_key(speed)}.png"
        _save(fig, out / name)
        entries.append(FigureEntry(title, name, "Left (blue) and right (red) cycles, their mean (black) and the human "
                                   "reference band (gray), one column per controller; S is the score."))
    entries.append(fig7(plan, nominal, analyses, speeds, out))
    entries.append(fig8(nominal, out))
    entries.append(_guard("Fig. 9. Gait-cycle snapshots", render, lambda: fig9(plan, nominal, analyses, out)))
    entries += fig10_11(plan, groups, out)
    entries.append(fig12(plan, groups, out))
    entries.append(_guard("Fig. 13. Push filmstrip", render, lambda: fig13(plan, groups, out)))
    for video in plan.protocol.report.videos:
        entries.append(_guard(f"Video: {video.condition} at {video.speed:g} m/s", render,
                              lambda v=video: side_by_side(plan, groups, v, out)))
    if any(r.controller.curve for r in plan.controllers):
        entries.append(learning_curves(plan, out))
    return entries


# ------------------------------------------------------------------ learning curves
MAX_CURVE_BYTES = 16 << 20  # an eval.csv holds one row per evaluation: a few kB


def read_curve(path: str) -> tuple[list[float], list[float], list[float]]:
    """(steps, survival s, speed m/s) of a training run's eval.csv; UserError naming the file otherwise."""
    import csv
    import io

    from reflexdsl.fileio import read_input

    text = read_input(path, "learning curve", MAX_CURVE_BYTES).decode("utf-8", errors="replace")
    rows = list(csv.DictReader(io.StringIO(text)))
    need = ("step", "survival_s", "speed")
    if not rows or not all(k in rows[0] for k in need):
        raise UserError(f"learning curve {path}: not an eval.csv of `reflexdsl train` (columns {', '.join(need)})")
    try:
        columns = [[float(r[k]) for r in rows] for k in need]
    except (TypeError, ValueError):
        raise UserError(f"learning curve {path}: a row whose step, survival_s or speed is not a number") from None
    return columns[0], columns[1], columns[2]


def learning_curves(plan, out: Path) -> FigureEntry:
    """Survival and speed of the greedy policy against env steps, for every controller that names its training
    run's eval.csv (`curve`): drawn whether or not the controller walks (a missing one is marked)."""
    curves, problems = [], []
    for r in plan.controllers:
        c = r.controller
        if not c.curve:
            continue
        try:
            curves.append((r, *read_curve(c.curve)))
        except UserError as exc:
            problems.append(exc.message)
    if not curves:
        return FigureEntry(CURVES_TITLE, None, "; ".join(problems))
    fig = Figure(figsize=(8, 6), constrained_layout=True)
    top, bottom = fig.subplots(2, 1, sharex=True)
    for r, steps, survival, speed in curves:
        c = r.controller
        label = f"{c.label} @ {c.speed:g} m/s" + (" (not shipped yet)" if r.missing else "")
        line, = top.plot(np.asarray(steps) / 1e6, survival, marker="o", markersize=3, label=label)
        bottom.plot(np.asarray(steps) / 1e6, speed, marker="o", markersize=3, color=line.get_color())
        bottom.axhline(c.speed, color=line.get_color(), linewidth=0.8, linestyle=":")
    top.axhline(plan.protocol.duration_s, color="black", linewidth=1, linestyle="--")
    top.set_ylabel("survival (s)")
    bottom.set_ylabel("mean speed (m/s)")
    bottom.set_xlabel("env steps (millions)")
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    top.legend(fontsize=8)
    name = "figures/learning_curves.png"
    _save(fig, out / name)
    caption = ("The greedy policy on its run's validation starts (eval.csv of `reflexdsl train`) against env steps: "
               "survival (dashed: the episode length) and mean speed (dotted: the target).")
    return FigureEntry(CURVES_TITLE, name, caption + (" Not drawn: " + "; ".join(problems) if problems else ""))


def _guard(title: str, render: bool, draw) -> FigureEntry:
    if not render:
        return FigureEntry(title, None, "rendering was turned off (--no-render)")
    try:
        return draw()
    except UserError as exc:
        return FigureEntry(title, None, exc.message)


# ------------------------------------------------------------------ Fig. 3
def fig3(plan, groups, folder: Path) -> FigureEntry:
    nominal = _nominal_groups(plan, groups)
    title = "Fig. 3. Human-reference kinematic scores"
    speeds = sorted({g.speed for g in nominal})
    if not nominal:
        return FigureEntry(title, None, "no nominal condition ran")
    fig = Figure(figsize=(2.3 * len(speeds) + 1.6, 3.3), layout="constrained")
    axes = fig.subplots(1, len(speeds), squeeze=False, sharey=True)[0]
    paper = paper_results()["table4"]["values"]
    for ax, speed in zip(axes, speeds, strict=True):
        runs = [g.mean_metrics() | {"label": g.label, "target_speed_m_s": None}
                for g in nominal if abs(g.speed - speed) < 1e-9]
        af.score_bars(ax, runs, af.KINEMATIC_SCORE_KEYS)
        width = 0.8 / len(af.KINEMATIC_SCORE_KEYS)
        for i, g in enumerate(g for g in nominal if abs(g.speed - speed) < 1e-9):
            values = paper.get(speed_key(speed), {}).get(g.method, {})
            for j, (key, _) in enumerate(af.KINEMATIC_SCORE_KEYS):
                if key in values:
                    x = i + (j - 1.5) * width
                    ax.plot([x - width / 2, x + width / 2], [values[key]] * 2, color="black", linewidth=2,
                            clip_on=False, solid_capstyle="butt")
        ax.set_title(f"$v^*$ = {speed:.1f} m/s", fontsize=9)
    axes[0].set_ylabel("Human-reference score (%)", fontsize=8)
    handles, labels = axes[0].get_legend_handles_labels()
    handles.append(matplotlib.lines.Line2D([], [], color="black", linewidth=1.2))
    labels.append("paper (Table 4)")
    fig.legend(handles, labels, loc="outside lower center", ncol=5, fontsize=7, frameon=False)
    name = "figures/fig03_scores.png"
    _save(fig, folder.parent / name)
    return FigureEntry(title, name, "Mean over the analysed starts; black ticks mark the paper's Table 4 value for "
                       "the same method and speed.")


# ------------------------------------------------------------------ Fig. 7
def fig7(plan, nominal, analyses, speeds, out: Path) -> FigureEntry:
    title = "Fig. 7. Vertical GRF morphology"
    labels = list(dict.fromkeys(g.label for g in nominal))
    if not speeds or not any(analyses.values()):
        return FigureEntry(title, None, "no nominal episode walked long enough to analyse")
    fig = Figure(figsize=(2.5 * len(labels) + 0.8, 1.9 * len(speeds) + 0.8), layout="constrained")
    axes = fig.subplots(len(speeds), len(labels), squeeze=False, sharex=True, sharey=True)
    x = np.linspace(0, 100, N_POINTS)
    for row, speed in enumerate(speeds):
        for col, label in enumerate(labels):
            ax = axes[row, col]
            g = next((g for g in nominal if g.label == label and abs(g.speed - speed) < 1e-9), None)
            a = analyses.get(id(g)) if g is not None else None
            if row == 0:
                ax.set_title(label, fontsize=9)
            if col == 0:
                ax.set_ylabel(f"{speed:g} m/s\nGRF (BW)", fontsize=8)
            if row == len(speeds) - 1:
                ax.set_xlabel("Gait cycle (%)", fontsize=8)
            ax.tick_params(labelsize=7)
            if a is None:
                ax.text(0.5, 0.5, "not run" if g is None else (g.why_no_gait() or "–"), ha="center", va="center",
                        transform=ax.transAxes, fontsize=7, wrap=True)
                continue
            band = a.reference[BAND_CHANNEL["grf"]]
            ax.fill_between(band.percent, band.lower, band.upper, color=af.BAND_COLOR, alpha=0.6, linewidth=0)
            for side in ("left", "right"):
                ax.plot(x, a.waveforms["grf"][side].T, color=af.SIDE_COLOR[side], linewidth=0.5, alpha=0.45)
            ax.plot(x, a.pooled_mean("grf"), color=af.MEAN_COLOR, linewidth=1.4)
            ax.text(0.97, 0.95, f"S = {a.metrics['score_grf']:.1f}", transform=ax.transAxes, ha="right", va="top",
                    fontsize=7, bbox={"boxstyle": "round,pad=0.2", "facecolor": "white", "edgecolor": "0.6"})
            ax.set_xlim(0, 100)
            ax.grid(True, linewidth=0.3, alpha=0.5)
    name = "figures/fig07_grf.png"
    _save(fig, out / name)
    return FigureEntry(title, name, "Vertical GRF per cycle (left blue, right red), mean (black), reference band "
                       "(gray); rows are target speeds, columns controllers.")


# ------------------------------------------------------------------ Fig. 8
def fig8(nominal, out: Path) -> FigureEntry:
    title = "Fig. 8. Left–right differences and stride variability"
    runs = [g.mean_metrics() for g in nominal if any(r.get("metrics") for r in g.results)]
    if not runs:
        return FigureEntry(title, None, "no nominal episode walked long enough to analyse")
    name = "figures/fig08_symmetry.png"
    _save(af.symmetry_figure(runs), out / name)
    return FigureEntry(title, name, "D_y per joint and for the vertical GRF, and stride time / length CV; means over "
                       "the analysed starts. Lower is more symmetric / repeatable.")


# ------------------------------------------------------------------ Figs. 10-12
def _weakness_by_controller(plan, groups) -> dict[int, list[Group]]:
    out: dict[int, list[Group]] = {}
    for g in _experiment_groups(plan, groups, "weakness"):
        if g.condition.sweep_level() is not None and g.results:
            out.setdefault(g.rc.index, []).append(g)
    return {k: sorted(v, key=lambda g: g.condition.sweep_level()) for k, v in out.items()}


def fig10_11(plan, groups, out: Path) -> list[FigureEntry]:
    by = _weakness_by_controller(plan, groups)
    t10, t11 = "Fig. 10. Speed adaptation under soleus weakness", "Fig. 11. Residual-action RMS under soleus weakness"
    if not by:
        return [FigureEntry(t10, None, "the protocol ran no weakness condition"),
                FigureEntry(t11, None, "the protocol ran no weakness condition")]
    paper8 = paper_results()["table8"]["values"]
    paper7 = paper_results()["table7"]["values"]
    fig = Figure(figsize=(6.4, 2.8), layout="constrained")
    ax_v, ax_t = fig.subplots(1, 2)
    for n, (_index, gs) in enumerate(sorted(by.items())):
        levels = [100 * g.condition.sweep_level() for g in gs]
        speed = [np.mean(g.outcome("speed_m_s")) for g in gs]
        sd = [np.std(g.outcome("speed_m_s")) for g in gs]
        full = [all(not r["fell"] for r in g.results) for g in gs]
        color = f"C{n}"
        ax_v.errorbar(levels, speed, yerr=sd, color=color, marker="o", markersize=3.5, linewidth=1.2, capsize=2,
                      label=gs[0].label)
        ax_v.scatter([lv for lv, f in zip(levels, full, strict=True) if not f],
                     [v for v, f in zip(speed, full, strict=True) if not f], s=40, facecolors="none",
                     edgecolors="red", zorder=3)
        ax_t.plot(levels, [np.mean(g.outcome("survived_s")) for g in gs], color=color, marker="o", markersize=3.5,
                  label=gs[0].label)
    lv = sorted(float(k) for k in paper8)
    ax_v.plot([100 * v for v in lv], [paper8[level_key(v)]["residual"]["speed_m_s"] for v in lv], color="0.4",
              linestyle="--", linewidth=1, label="paper: Residual-Reflex RL")
    lv7 = sorted(float(k) for k in paper7)
    for method, style in (("residual", "--"), ("cmaes", ":")):
        ax_t.plot([100 * v for v in lv7], [paper7[level_key(v)][method]["survived_s"] for v in lv7], color="0.4",
                  linestyle=style, linewidth=1, label=f"paper: {METHOD_NAMES[method]}")
    ax_v.set_ylabel("Realized speed (m/s)", fontsize=8)
    ax_t.set_ylabel("Time walked (s)", fontsize=8)
    for ax in (ax_v, ax_t):
        ax.set_xlabel("Soleus strength (% of nominal)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, linewidth=0.3, alpha=0.5)
        ax.legend(fontsize=6, frameon=False)
    ax_v.set_title("Realized speed (red ring: fell)", fontsize=9)
    ax_t.set_title("Survival", fontsize=9)
    name10 = "figures/fig10_weakness_speed.png"
    _save(fig, out / name10)
    entries = [FigureEntry(t10, name10, "Distance / time walked over the episode against soleus strength, mean ± sd "
                           "over the starts; dashed: the paper's values (Tables 7-8).")]
    residual = {k: v for k, v in by.items() if v[0].method == "residual" and v[0].slots()}
    if not residual:
        entries.append(FigureEntry(t11, None, "no residual controller ran the weakness conditions"))
    else:
        fig = Figure(figsize=(4.2 * len(residual), 3.0), layout="constrained")
        axes = fig.subplots(1, len(residual), squeeze=False)[0]
        for ax, gs in zip(axes, residual.values(), strict=True):
            levels = [100 * g.condition.sweep_level() for g in gs]
            params = next((r.get("residual_params") for g in gs for r in g.results if r.get("residual_params")), {})
            ours = []
            for i, slot in enumerate(gs[0].slots()):
                values = [float(np.mean(g.rms(slot))) for g in gs]
                ours += values
                ax.plot(levels, values, marker="o", markersize=3, color=f"C{i}",
                        label=f"a{i + 1}: {params.get(slot, slot)}")
            theirs = [paper8[level_key(v)]["residual"]["rms_a3"] for v in lv]
            ax.plot([100 * v for v in lv], theirs, color="C2", linestyle="--", linewidth=1, label="paper a3")
            if min(ours, default=1) > 0 and max(theirs) / min(ours) > 10:  # both visible: a log axis
                ax.set_yscale("log")
            ax.set_title(gs[0].label, fontsize=9)
            ax.set_xlabel("Soleus strength (% of nominal)", fontsize=8)
            ax.set_ylabel("RMS of residual action", fontsize=8)
            if ax.get_yscale() == "linear":
                ax.set_ylim(bottom=0)
            ax.tick_params(labelsize=7)
            ax.grid(True, linewidth=0.3, alpha=0.5)
            ax.legend(fontsize=6, frameon=False)
        name11 = "figures/fig11_weakness_rms.png"
        _save(fig, out / name11)
        entries.append(FigureEntry(t11, name11, "RMS of each residual channel over the episode, mean over the starts; "
                                   "dashed: the paper's RMS a3 (Table 8). A log axis when the two differ tenfold."))
    return entries


def fig12(plan, groups, out: Path) -> FigureEntry:
    title = "Fig. 12. Kinematic profiles across soleus strength"
    by = _weakness_by_controller(plan, groups)
    rows = []
    for gs in by.values():
        analysed = [(g, a) for g in gs if (a := _analysis(out, g)) is not None]
        if analysed:
            rows.append(analysed)
    if not rows:
        return FigureEntry(title, None, "no weakness episode walked long enough to analyse")
    fig = Figure(figsize=(7.0, 2.3 * len(rows) + 0.6), layout="constrained")
    axes = fig.subplots(len(rows), 3, squeeze=False)
    x = np.linspace(0, 100, N_POINTS)
    cmap = matplotlib.colormaps["viridis"]
    for r, analysed in enumerate(rows):
        levels = [g.condition.sweep_level() for g, _ in analysed]
        lo, hi = min(levels), max(levels)
        for c, measure in enumerate(("hip", "knee", "ankle")):
            ax = axes[r, c]
            band = analysed[0][1].reference[BAND_CHANNEL[measure]]
            ax.fill_between(band.percent, band.lower, band.upper, color=af.BAND_COLOR, alpha=0.6, linewidth=0)
            for g, a in analysed:
                level = g.condition.sweep_level()
                color = cmap(0.0 if hi == lo else (level - lo) / (hi - lo) * 0.9)
                ax.plot(x, a.pooled_mean(measure), color=color, linewidth=1.2,
                        label=f"{100 * level:.0f}% (S={a.metrics['score_avg']:.0f})" if c == 0 else None)
            ax.set_xlim(0, 100)
            ax.tick_params(labelsize=7)
            ax.grid(True, linewidth=0.3, alpha=0.5)
            ax.set_ylabel(af.ROW_LABEL[measure], fontsize=8)
            if r == 0:
                ax.set_title(measure.capitalize(), fontsize=9)
            if r == len(rows) - 1:
                ax.set_xlabel("Gait cycle (%)", fontsize=8)
        axes[r, 0].legend(fontsize=5.5, frameon=False, title=analysed[0][0].label, title_fontsize=6)
    name = "figures/fig12_weakness_profiles.png"
    _save(fig, out / name)
    return FigureEntry(title, name, "Mean cycle per soleus strength (color) and the reference band; S = kinematic "
                       "average score. Levels at which the controller fell before two analysable cycles are absent.")


# ------------------------------------------------------------------ rendered figures (Figs. 9, 13, videos)
def _frame_panel(ax, row: int, col: int, title: str, label: str, title_size: int) -> None:
    """A filmstrip panel: no ticks, the column's title on the top row, the controller's label on the left."""
    ax.set_xticks([])
    ax.set_yticks([])
    if row == 0:
        ax.set_title(title, fontsize=title_size)
    if col == 0:
        ax.set_ylabel(label, fontsize=7)


def fig9(plan, nominal, analyses, out: Path) -> FigureEntry:
    from .render import TrajectoryRenderer, crop_aspect

    title = "Fig. 9. Gait-cycle snapshots"
    speed = plan.protocol.report.snapshot_speed
    here = [(g, analyses[id(g)]) for g in nominal if abs(g.speed - speed) < 1e-9 and analyses.get(id(g))]
    if not here:
        return FigureEntry(title, None, f"no controller at {speed:g} m/s walked long enough to analyse")
    w, h = plan.protocol.report.frame_size
    cache = Cache(out)
    aspect = crop_aspect(w, h)
    fig = Figure(figsize=(7.0, len(here) * (1.4 * aspect + 0.15) + 0.4), layout="constrained")
    axes = fig.subplots(len(here), 5, squeeze=False)
    with TrajectoryRenderer(w, h) as renderer:
        for r, (g, a) in enumerate(here):
            traj = cache.trajectory(next(x["key"] for x in g.results if x.get("metrics")))
            cycle = next(c for c in a.analysed if c.side == "right") if any(c.side == "right" for c in a.analysed) \
                else a.analysed[0]
            for c, pct in enumerate((0, 25, 50, 75, 100)):
                t = cycle.start_s + pct / 100 * (cycle.end_s - cycle.start_s)
                ax = axes[r, c]
                ax.imshow(renderer.frame(traj, t, crop=True))
                _frame_panel(ax, r, c, f"{pct}%", g.label, title_size=8)
    name = "figures/fig09_snapshots.png"
    _save(fig, out / name)
    return FigureEntry(title, name, f"Frames at 0/25/50/75/100 % of one analysed {cycle.side} gait cycle (heel strike "
                       f"to heel strike) at {speed:g} m/s, one row per controller.")


def fig13(plan, groups, out: Path) -> FigureEntry:
    from .render import TrajectoryRenderer, crop_aspect

    title = "Fig. 13. Push filmstrip"
    name_ = plan.protocol.report.filmstrip_condition
    if name_ is None:
        return FigureEntry(title, None, "the protocol names no report.filmstrip_condition")
    here = sorted((g for (i, n), g in groups.items() if n == name_ and g.results),
                  key=lambda g: (("cmaes", "residual", "e2e", "dep").index(g.method), g.rc.index))
    if not here:
        return FigureEntry(title, None, f"no episode of condition {name_!r} finished")
    times = plan.protocol.report.filmstrip_times
    w, h = plan.protocol.report.frame_size
    cache = Cache(out)
    panel_w = 7.0 / len(times)
    aspect = crop_aspect(w, h)
    fig = Figure(figsize=(7.0, len(here) * (panel_w * aspect + 0.2) + 0.3), layout="constrained")
    axes = fig.subplots(len(here), len(times), squeeze=False)
    with TrajectoryRenderer(w, h) as renderer:
        for r, g in enumerate(here):
            result = g.results[0]
            traj = cache.trajectory(result["key"])
            for c, t in enumerate(times):
                ax = axes[r, c]
                _frame_panel(ax, r, c, f"{t:g} s", g.label, title_size=7)
                if t > traj.time[-1] + 1e-9:
                    ax.set_facecolor("0.92")
                    ax.text(0.5, 0.5, f"fell at\n{result['survived_s']:.2f} s", ha="center", va="center",
                            transform=ax.transAxes, fontsize=7)
                else:
                    ax.imshow(renderer.frame(traj, t, arrow=True, crop=True))
    name = "figures/fig13_push_filmstrip.png"
    _save(fig, out / name)
    return FigureEntry(title, name, f"Condition {name_!r}, the first start of each controller, frames at the same "
                       "times; the red arrow is the push while it acts.")


def side_by_side(plan, groups, video, out: Path) -> FigureEntry:
    from reflexdsl.envs.render import VideoWriter

    from .render import TrajectoryRenderer, label_frame

    title = f"Video: {video.condition} at {video.speed:g} m/s"
    here = sorted((g for (i, n), g in groups.items() if n == video.condition and abs(g.speed - video.speed) < 1e-9
                   and g.results), key=lambda g: (("residual", "cmaes", "e2e", "dep").index(g.method), g.rc.index))
    if len(here) < 1:
        return FigureEntry(title, None, f"no episode of condition {video.condition!r} at {video.speed:g} m/s finished")
    w, h = plan.protocol.report.frame_size
    cache = Cache(out)
    trajs = [(g, cache.trajectory(g.results[0]["key"])) for g in here]
    safe = "".join(ch if ch.isalnum() else "_" for ch in video.condition)
    name = f"videos/{safe}_{speed_key(video.speed)}.mp4"
    writer = VideoWriter(out / name, fps=video.fps)
    try:
        with TrajectoryRenderer(w, h) as renderer:
            for t in np.arange(0.0, video.seconds, 1.0 / video.fps):
                frames = []
                for g, traj in trajs:
                    if t > traj.time[-1]:
                        frame = np.full((h, w, 3), 235, dtype=np.uint8)
                        frame = label_frame(frame, f"{g.label}: fell at {traj.time[-1]:.2f} s")
                    else:
                        frame = label_frame(renderer.frame(traj, t, arrow=True), f"{g.label}  t = {t:.2f} s")
                    frames.append(frame)
                writer.add(np.hstack(frames))
    finally:
        writer.close()
    return FigureEntry(title, name, f"The first start of each controller under {video.condition!r}, side by side, "
                       f"the first {video.seconds:g} s at {video.fps} frames/s.", video=True)
