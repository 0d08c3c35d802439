"""Gait metrics of one recorded trajectory: cycles, normalized waveforms, reference scores, symmetry.

The model's coordinates are read into the band convention exactly as SCONE Studio's template does:
hip = hip_flexion x 57.3, knee = knee_angle x -57.3 (the model's knee is negative in flexion),
ankle = ankle_angle x 57.3 (the band carries the ankle's +20 deg norm offset, not the model), GRF in
body weights = grf_<side>_y / body_weight_N. Stride length and realized speed come from the COM:
stride length = com_pos_x(next heel strike) - com_pos_x(heel strike); realized speed = COM
displacement from the first analysed heel strike to the last analysed cycle's end, over that time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from reflexdsl.analysis import cycles as cyc
from reflexdsl.analysis import scores
from reflexdsl.analysis.reference import DEFAULT_REFERENCE, ReferenceBands, load_reference
from reflexdsl.errors import UserError
from reflexdsl.trajectory import Trajectory

# SCONE's template multiplies by 57.3, not 180/pi (0.007 % apart); we match it so scores agree with SCONE.
SCONE_DEG_PER_RAD = 57.3

# measure -> (band channel, column pattern, multiplier)
KINEMATICS = {
    "hip": ("hip_flexion_deg", "hip_flexion_{s}", SCONE_DEG_PER_RAD),
    "knee": ("knee_flexion_deg", "knee_angle_{s}", -SCONE_DEG_PER_RAD),
    "ankle": ("ankle_dorsiflexion_deg", "ankle_angle_{s}", SCONE_DEG_PER_RAD),
}
MEASURES = ("hip", "knee", "ankle", "grf")
BAND_CHANNEL = {**{m: spec[0] for m, spec in KINEMATICS.items()}, "grf": "grf_vertical_bw"}
UNITS = {"hip": "deg", "knee": "deg", "ankle": "deg", "grf": "BW"}
TARGET_SPEED_META_KEYS = ("target_speed_m_s", "target_speed")


@dataclass
class GaitAnalysis:
    """Everything the tables and figures need about one trajectory."""

    label: str
    source: str
    reference: ReferenceBands
    detected: list[cyc.GaitCycle]
    analysed: list[cyc.GaitCycle]
    waveforms: dict[str, dict[str, np.ndarray]]  # measure -> side -> (n_cycles, 101)
    metrics: dict[str, Any] = field(default_factory=dict)

    def pooled_mean(self, measure: str) -> np.ndarray:
        """Mean over all analysed cycles, left and right pooled (the profile that is scored)."""
        return np.vstack([self.waveforms[measure][s] for s in cyc.SIDES]).mean(axis=0)

    def side_mean(self, measure: str, side: str) -> np.ndarray:
        return self.waveforms[measure][side].mean(axis=0)


def required_columns() -> list[str]:
    names = [spec[1].format(s=cyc.SIDE_SUFFIX[side]) for spec in KINEMATICS.values() for side in cyc.SIDES]
    return names + [f"grf_{cyc.SIDE_SUFFIX[side]}_y" for side in cyc.SIDES] + ["com_pos_x"]


def gait_metrics(traj: Trajectory, reference: str | Path | ReferenceBands = DEFAULT_REFERENCE,
                 target_speed: float | None = None, skip_first: int = 2, skip_last: int = 1) -> dict[str, Any]:
    """The paper's metrics for one trajectory (a JSON-ready dict; docs/ANALYSIS.md lists the keys)."""
    return analyse(traj, reference, target_speed, skip_first, skip_last).metrics


def analyse(traj: Trajectory, reference: str | Path | ReferenceBands = DEFAULT_REFERENCE,
            target_speed: float | None = None, skip_first: int = 2, skip_last: int = 1,
            label: str | None = None) -> GaitAnalysis:
    bands = load_reference(reference)
    source = str(traj.meta.get("source", "the trajectory"))
    _check_options(skip_first, skip_last, target_speed)
    if target_speed is None:
        target_speed = _meta_target_speed(traj)
    traj.require(*required_columns())
    time = traj.time
    _check_samples(traj, source)
    body_weight = _body_weight(traj, source)

    grf_bw = {side: traj[f"grf_{cyc.SIDE_SUFFIX[side]}_y"] / body_weight for side in cyc.SIDES}
    detected = cyc.extract_cycles(time, grf_bw)
    _check_heel_strikes(time, grf_bw, source)
    analysed = cyc.skip_cycles(detected, skip_first, skip_last)
    per_side = {side: [c for c in analysed if c.side == side] for side in cyc.SIDES}
    if not all(per_side.values()):
        raise _too_few_cycles(source, detected, analysed, skip_first, skip_last)

    signals = {m: {side: traj[pattern.format(s=cyc.SIDE_SUFFIX[side])] * multiply for side in cyc.SIDES}
               for m, (_, pattern, multiply) in KINEMATICS.items()}
    signals["grf"] = grf_bw
    waveforms = {m: {side: np.array([cyc.normalize_cycle(time, signals[m][side], c) for c in per_side[side]])
                     for side in cyc.SIDES} for m in MEASURES}
    result = GaitAnalysis(label or Path(source).stem, source, bands, detected, analysed, waveforms)
    result.metrics = _metrics(result, traj, target_speed, skip_first, skip_last)
    return result


def _metrics(result: GaitAnalysis, traj: Trajectory, target_speed: float | None, skip_first: int,
             skip_last: int) -> dict[str, Any]:
    time, com_x = traj.time, traj["com_pos_x"]
    analysed = result.analysed
    starts = np.array([c.start_s for c in analysed])
    ends = np.array([c.end_s for c in analysed])
    stride_time = ends - starts
    stride_length = np.interp(ends, time, com_x) - np.interp(starts, time, com_x)
    t0, t1 = float(starts.min()), float(ends.max())
    speed = float((np.interp(t1, time, com_x) - np.interp(t0, time, com_x)) / (t1 - t0))

    bands = result.reference
    score = {}
    for m in MEASURES:
        band = bands[BAND_CHANNEL[m]]
        profile = np.interp(band.percent, _percent_grid(), result.pooled_mean(m))
        score[m] = scores.reference_score(profile, band.lower, band.upper)
    dy = {m: scores.waveform_difference(result.side_mean(m, "left"), result.side_mean(m, "right"))
          for m in MEASURES}

    metrics: dict[str, Any] = {
        "source": result.source,
        "reference": bands.name,
        "target_speed_m_s": target_speed,
        "speed_m_s": speed,
        "speed_error_m_s": None if target_speed is None else abs(speed - target_speed),
        "stride_length_m": float(stride_length.mean()),
        "stride_time_s": float(stride_time.mean()),
        "n_cycles": len(analysed),
        "n_cycles_left": sum(c.side == "left" for c in analysed),
        "n_cycles_right": sum(c.side == "right" for c in analysed),
        "n_cycles_detected": len(result.detected),
        "stance_percent": float(np.mean([c.stance_percent for c in analysed])),
        "score_hip": score["hip"],
        "score_knee": score["knee"],
        "score_ankle": score["ankle"],
        "score_avg": (score["hip"] + score["knee"] + score["ankle"]) / 3.0,
        "score_grf": score["grf"],
        "grf_peak_bw": float(result.pooled_mean("grf").max()),
        "dy_hip_deg": dy["hip"],
        "dy_knee_deg": dy["knee"],
        "dy_ankle_deg": dy["ankle"],
        "dy_grf_bw": dy["grf"],
        "cv_stride_time_pct": scores.coefficient_of_variation(stride_time),
        "cv_stride_length_pct": scores.coefficient_of_variation(stride_length),
        "analysed_window_s": [t0, t1],
        "skip_first": skip_first,
        "skip_last": skip_last,
    }
    metrics.update(_stance_knee_limit(traj, analysed))
    residual = {name.removeprefix("residual."): scores.rms(traj[name])
                for name in traj.names if name.startswith("residual.")}
    if residual:
        metrics["residual_rms"] = residual
    return metrics


def _stance_knee_limit(traj: Trajectory, analysed: list[cyc.GaitCycle]) -> dict[str, float]:
    """How much the stance knee leans on its limit: the mean |limit torque| (N·m) over stance and the share of
    stance time the knee is at or past its −5° soft limit. Needs the walker's limit_torque and knee columns."""
    limit_deg = -5.0
    torque, on_limit, total = [], 0, 0
    for c in analysed:
        suffix = "r" if c.side == "right" else "l"
        t_col, q_col = f"limit_torque.knee_angle_{suffix}", f"knee_angle_{suffix}"
        if t_col not in traj or q_col not in traj:
            return {}
        inside = (traj.time >= c.start_s) & (traj.time < c.toe_off_s)
        torque.append(np.abs(traj[t_col][inside]))
        on_limit += int(np.count_nonzero(np.degrees(traj[q_col][inside]) >= limit_deg))
        total += int(np.count_nonzero(inside))
    if not torque or total == 0:
        return {}
    return {"stance_knee_limit_torque_Nm": float(np.concatenate(torque).mean()),
            "stance_knee_on_limit_percent": 100.0 * on_limit / total}


def _percent_grid() -> np.ndarray:
    return np.linspace(0.0, 100.0, cyc.N_POINTS)


def _check_options(skip_first: int, skip_last: int, target_speed: float | None) -> None:
    for name, value in (("skip_first", skip_first), ("skip_last", skip_last)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise UserError(f"{name} must be a whole number >= 0 (got {value!r})", exit_code=2)
    if target_speed is not None and not (isinstance(target_speed, int | float) and math.isfinite(target_speed)
                                         and target_speed > 0):
        raise UserError(f"the target speed must be a positive number of m/s (got {target_speed!r})", exit_code=2)


def _meta_target_speed(traj: Trajectory) -> float | None:
    for key in TARGET_SPEED_META_KEYS:
        value = traj.meta.get(key)
        if isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value) and value > 0:
            return float(value)
    return None


def _check_samples(traj: Trajectory, source: str) -> None:
    time = traj.time
    if len(time) < 2:
        raise UserError(f"{source} has {len(time)} sample(s); a gait analysis needs a recorded walk", exit_code=1)
    if not np.all(np.isfinite(time)) or np.any(np.diff(time) <= 0):
        raise UserError(f"{source}: the time column must increase strictly", exit_code=1)
    for name in required_columns():
        bad = np.flatnonzero(~np.isfinite(traj[name]))
        if bad.size:
            raise UserError(f"{source}: column {name} is not finite at t = {time[bad[0]]:g} s", exit_code=1)


def _body_weight(traj: Trajectory, source: str) -> float:
    value = traj.meta.get("body_weight_N")
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
        raise UserError(
            f"{source} has no usable body_weight_N in its metadata (found {value!r})",
            hint="the walker writes it; for a hand-made file add a header line `body_weight_N=<newtons>`",
            exit_code=1,
        )
    return float(value)


def _check_heel_strikes(time: np.ndarray, grf_bw: dict[str, np.ndarray], source: str) -> None:
    for side in cyc.SIDES:
        touch_downs = cyc.contacts(time, grf_bw[side])
        if not touch_downs:
            column = f"grf_{cyc.SIDE_SUFFIX[side]}_y"
            raise UserError(
                f"no heel strike in {source}: the {side} foot's vertical GRF ({column} / body_weight_N) never "
                f"rises past {cyc.FORCE_THRESHOLD_BW:g} body weights after a flight phase",
                hint="the model may have fallen or stood still; check the walk's duration and the GRF columns",
                exit_code=1,
            )


def _too_few_cycles(source: str, detected: list[cyc.GaitCycle], analysed: list[cyc.GaitCycle],
                    skip_first: int, skip_last: int) -> UserError:
    def count(cycles: list[cyc.GaitCycle], side: str) -> int:
        return sum(c.side == side for c in cycles)

    return UserError(
        f"too few gait cycles in {source}: {len(detected)} detected (left {count(detected, 'left')}, right "
        f"{count(detected, 'right')}); without the first {skip_first} and last {skip_last}, {len(analysed)} remain "
        f"(left {count(analysed, 'left')}, right {count(analysed, 'right')}); each leg needs at least one",
        hint="record a longer walk, or lower --skip-first / --skip-last",
        exit_code=1,
    )
