"""Synthetic walking trajectories with known answers, for tests, examples and checking the analysis.

Each leg follows a reference band's mean waveforms (hip, knee, ankle, vertical GRF) over its own gait
phase; the left leg runs half a stride behind the right. The heel strikes of the right leg are at
`first_strike_s`, then every stride time (one per stride, jitter optional); each left heel strike lies
halfway between two right ones. The COM moves forward at `speed_m_s` with a within-step ripple that
vanishes at every heel strike, so stride length = speed x stride time exactly. The joint angles are
written in the model's convention (knee negative in flexion; ankle without the band's norm offset),
the inverse of what the analysis reads.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from reflexdsl.analysis.gait import KINEMATICS
from reflexdsl.analysis.reference import DEFAULT_REFERENCE, ReferenceBands, load_reference
from reflexdsl.trajectory import Trajectory


def synthetic_gait(
    *,
    stride_times_s: Sequence[float] | None = None,
    stride_time_s: float = 1.1,
    n_strides: int = 12,
    speed_m_s: float = 1.2,
    sample_rate_hz: float = 200.0,
    first_strike_s: float = 0.25,
    body_weight_N: float = 735.0,
    reference: str | ReferenceBands = DEFAULT_REFERENCE,
    shift_deg: Mapping[str, float] | None = None,
    left_shift_deg: Mapping[str, float] | None = None,
    grf_scale: float = 1.0,
    noise_deg: float = 0.0,
    residual_amplitudes: Mapping[str, float] | None = None,
    seed: int = 0,
    name: str = "synthetic",
) -> Trajectory:
    """A walking trajectory. `shift_deg` adds a constant (band convention, deg) to a joint of both legs,
    `left_shift_deg` to the left leg only; `residual_amplitudes` adds `residual.<slot>` = amplitude
    x sin(2 pi right-leg phase)."""
    bands = load_reference(reference)
    strides = np.asarray(stride_times_s if stride_times_s is not None else [stride_time_s] * n_strides, float)
    if strides.ndim != 1 or strides.size < 1 or np.any(strides <= 0):
        raise ValueError("stride times must be a non-empty list of positive numbers")
    right_strikes = first_strike_s + np.concatenate([[0.0], np.cumsum(strides)])
    duration = right_strikes[-1] + 0.5 * strides[-1]
    time = np.arange(0.0, duration + 0.5 / sample_rate_hz, 1.0 / sample_rate_hz)
    rng = np.random.default_rng(seed)

    # rounding keeps a heel strike on a sample at exactly 0 % for both legs (no float residue near 1.0)
    phase_r = np.round(_phase(time, right_strikes), 9)
    phase_l = phase_r - 0.5
    percent = {"r": 100.0 * np.mod(phase_r, 1.0), "l": 100.0 * np.mod(phase_l, 1.0)}
    columns: dict[str, np.ndarray] = {}
    shift_deg, left_shift_deg = dict(shift_deg or {}), dict(left_shift_deg or {})
    for measure, (channel, pattern, multiply) in KINEMATICS.items():
        band = bands[channel]
        for s in ("r", "l"):
            deg = _periodic(band.percent, _band_mean(band), percent[s]) + shift_deg.get(measure, 0.0)
            if s == "l":
                deg = deg + left_shift_deg.get(measure, 0.0)
            if noise_deg:
                deg = deg + rng.normal(0.0, noise_deg, size=deg.shape)
            columns[pattern.format(s=s)] = deg / multiply
    grf_band = bands["grf_vertical_bw"]
    for s in ("r", "l"):
        grf = grf_scale * _periodic(grf_band.percent, _band_mean(grf_band), percent[s])
        columns[f"grf_{s}_y"] = body_weight_N * np.maximum(grf, 0.0)
        columns[f"grf_{s}_x"] = 0.1 * body_weight_N * grf * np.sin(2 * np.pi * percent[s] / 64.0)

    ripple = 0.01 * np.sin(4 * np.pi * phase_r)  # zero at every heel strike of either leg
    com_x = speed_m_s * time + ripple
    columns["com_pos_x"] = com_x
    columns["com_pos_y"] = 0.95 + 0.02 * np.cos(4 * np.pi * phase_r)
    columns["com_vel_x"] = np.gradient(com_x, time)
    columns["com_vel_y"] = np.gradient(columns["com_pos_y"], time)
    columns["pelvis_tilt"] = np.full_like(time, -0.1)
    columns["pelvis_tx"] = com_x
    columns["pelvis_ty"] = columns["com_pos_y"] + 0.05
    for name_ in [n for n in columns if n.startswith(("hip_", "knee_", "ankle_", "pelvis_"))]:
        columns[f"{name_}_u"] = np.gradient(columns[name_], time)
    for slot, amplitude in (residual_amplitudes or {}).items():
        columns[f"residual.{slot}"] = amplitude * np.sin(2 * np.pi * phase_r)
    meta = {"name": name, "body_weight_N": float(body_weight_N), "source": name}
    return Trajectory(time, columns, meta)


def _phase(time: np.ndarray, strikes: np.ndarray) -> np.ndarray:
    """Gait phase in strides: k at the k-th strike, linear in between, extrapolated at both ends."""
    index = np.arange(len(strikes), dtype=float)
    phase = np.interp(time, strikes, index)
    first_rate = 1.0 / (strikes[1] - strikes[0])
    last_rate = 1.0 / (strikes[-1] - strikes[-2])
    phase = np.where(time < strikes[0], (time - strikes[0]) * first_rate, phase)
    return np.where(time > strikes[-1], index[-1] + (time - strikes[-1]) * last_rate, phase)


def _periodic(percent: np.ndarray, values: np.ndarray, at_percent: np.ndarray) -> np.ndarray:
    """Linear interpolation of a 0..100 % waveform, closed over 100 % so every stride joins the next."""
    if percent[-1] < 100.0:
        percent = np.append(percent, 100.0)
        values = np.append(values, values[0])
    return np.interp(at_percent, percent, values)


def _band_mean(band) -> np.ndarray:
    return band.mean if band.mean is not None else 0.5 * (band.lower + band.upper)
