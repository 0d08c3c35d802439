"""gait_metrics on synthetic walks with known answers, the angle conventions, and bad inputs."""

from __future__ import annotations

import numpy as np
import pytest

from reflexdsl.analysis import analyse, gait_metrics
from reflexdsl.analysis.synthetic import synthetic_gait
from reflexdsl.errors import UserError
from reflexdsl.trajectory import Trajectory


def oracle_score(profile, lower, upper) -> float:
    """The paper's equation written out once more, independent of reflexdsl.analysis.scores."""
    total = 0.0
    for y, lo, hi in zip(profile, lower, upper, strict=True):
        total += (max(lo - y, 0.0) + max(y - hi, 0.0)) / max(0.01, hi - lo)
    return 100.0 * min(max(1.0 - total / len(profile), 0.0), 1.0)


def constant_band(doc: dict, channel: str, low: float, high: float) -> dict:
    n = len(doc["cycle_percent"])
    doc["channels"][channel] = {"min": [low] * n, "max": [high] * n, "offset": 0.0}
    return doc


def test_profiles_inside_the_band_score_100():
    m = gait_metrics(synthetic_gait())
    assert (m["score_hip"], m["score_knee"], m["score_ankle"], m["score_avg"]) == (100.0, 100.0, 100.0, 100.0)
    # the cycle starts and ends where GRF crosses 0.001 BW while the band is [0, 0] there: two samples
    # each 0.001 / 0.01 out of 101
    assert m["score_grf"] == pytest.approx(100.0 * (1 - 0.2 / 101), abs=1e-9)
    assert m["grf_peak_bw"] == pytest.approx(1.14, abs=1e-3)
    assert 63.0 < m["stance_percent"] < 66.0


def test_identical_legs_have_zero_waveform_difference():
    m = gait_metrics(synthetic_gait(noise_deg=0.0))
    for key in ("dy_hip_deg", "dy_knee_deg", "dy_ankle_deg", "dy_grf_bw"):
        assert m[key] == pytest.approx(0.0, abs=1e-9), key


def test_a_left_leg_offset_shows_as_its_waveform_difference():
    m = gait_metrics(synthetic_gait(left_shift_deg={"ankle": 3.0}))
    assert m["dy_ankle_deg"] == pytest.approx(3.0, abs=1e-9)
    assert m["dy_hip_deg"] == pytest.approx(0.0, abs=1e-9)


def test_a_profile_shifted_out_by_half_a_band_width_scores_50(band_doc, write_band, with_columns):
    band = write_band(constant_band(band_doc, "hip_flexion_deg", 0.0, 10.0))
    walk = synthetic_gait()
    hip = np.full_like(walk.time, 15.0 / 57.3)
    m = gait_metrics(with_columns(walk, hip_flexion_r=hip, hip_flexion_l=hip), reference=band)
    assert m["score_hip"] == pytest.approx(50.0, abs=1e-9)
    assert m["score_avg"] == pytest.approx((50.0 + 200.0) / 3, abs=1e-9)


def test_a_shift_against_the_shipped_band_gives_the_oracle_score(band_doc):
    doc = band_doc["channels"]["hip_flexion_deg"]
    walked = np.array(doc["mean"]) + 12.0
    walked[100] = walked[0]  # a walk is periodic; the band's mean is not quite (33.0 vs 32.0 deg)
    expected = oracle_score(walked, doc["min"], doc["max"])
    m = gait_metrics(synthetic_gait(shift_deg={"hip": 12.0}))
    assert 10.0 < expected < 90.0
    assert m["score_hip"] == pytest.approx(expected, abs=0.02)  # within resampling of the piecewise mean


def test_knee_is_read_with_flexion_positive(band_doc, write_band, with_columns):
    walk = synthetic_gait()
    knee = np.full_like(walk.time, -0.5)  # the model's knee_angle is negative in flexion
    flexed = with_columns(walk, knee_angle_r=knee, knee_angle_l=knee)
    inside = write_band(constant_band(band_doc, "knee_flexion_deg", 28.6, 28.7), "flexion.json")
    assert gait_metrics(flexed, reference=inside)["score_knee"] == 100.0
    mirrored = write_band(constant_band(band_doc, "knee_flexion_deg", -28.7, -28.6), "mirrored.json")
    assert gait_metrics(flexed, reference=mirrored)["score_knee"] == 0.0


def test_the_ankle_is_compared_with_the_norm_plus_its_offset(band_doc, with_columns):
    raw = band_doc["channels"]["ankle_dorsiflexion_deg"]
    walk = synthetic_gait()
    neutral = np.zeros_like(walk.time)
    m = gait_metrics(with_columns(walk, ankle_angle_r=neutral, ankle_angle_l=neutral))
    with_offset = oracle_score(np.zeros(101), np.array(raw["min"]) + 20.0, np.array(raw["max"]) + 20.0)
    without = oracle_score(np.zeros(101), raw["min"], raw["max"])
    assert m["score_ankle"] == pytest.approx(with_offset, abs=1e-9)
    assert abs(with_offset - without) > 10.0


def test_degrees_use_scones_57_3(band_doc, write_band, with_columns):
    walk = synthetic_gait()
    hip = np.full_like(walk.time, 0.5)  # 28.65 deg at 57.3 per rad; 28.648 at 180/pi
    band = write_band(constant_band(band_doc, "hip_flexion_deg", 28.649, 28.651))
    assert gait_metrics(with_columns(walk, hip_flexion_r=hip, hip_flexion_l=hip), reference=band)["score_hip"] == 100


def test_speed_error_and_the_target_speed_from_metadata(with_columns):
    walk = synthetic_gait(speed_m_s=1.05)
    m = gait_metrics(walk, target_speed=1.0)
    assert m["target_speed_m_s"] == 1.0 and m["speed_error_m_s"] == pytest.approx(0.05, abs=1e-9)
    assert gait_metrics(walk)["speed_error_m_s"] is None
    tagged = with_columns(walk, meta=walk.meta | {"target_speed_m_s": 1.2})
    assert gait_metrics(tagged)["speed_error_m_s"] == pytest.approx(0.15, abs=1e-9)


def test_residual_rms_per_channel(with_columns):
    walk = synthetic_gait()
    plain = gait_metrics(walk)
    assert "residual_rms" not in plain
    m = gait_metrics(with_columns(walk, **{"residual.a1": np.full_like(walk.time, 0.3),
                                           "residual.a3": np.full_like(walk.time, -0.6)}))
    assert m["residual_rms"] == pytest.approx({"a1": 0.3, "a3": 0.6})


def test_sto_and_npz_files_give_the_same_metrics(tmp_path):
    walk = synthetic_gait(stride_times_s=[1.0, 1.1, 1.05, 1.12, 1.0, 1.08, 1.1], noise_deg=0.5)
    from_npz = gait_metrics(Trajectory.load(walk.save(tmp_path / "walk.npz")))
    from_sto = gait_metrics(Trajectory.load(walk.save(tmp_path / "walk.sto")))
    for key in ("score_avg", "score_grf", "stride_time_s", "cv_stride_length_pct", "dy_knee_deg", "n_cycles"):
        assert from_sto[key] == pytest.approx(from_npz[key], rel=1e-5, abs=1e-6), key


def test_waveforms_are_kept_per_leg_for_the_figures():
    analysis = analyse(synthetic_gait(n_strides=8), label="walk")
    assert analysis.label == "walk"
    assert analysis.waveforms["knee"]["left"].shape == (len([c for c in analysis.analysed if c.side == "left"]), 101)
    assert analysis.pooled_mean("grf").shape == (101,)


# ------------------------------------------------------------------ bad inputs
def raises(traj, **kwargs) -> UserError:
    with pytest.raises(UserError) as err:
        gait_metrics(traj, **kwargs)
    return err.value


def test_no_heel_strike_is_a_clear_message(with_columns):
    walk = synthetic_gait()
    err = raises(with_columns(walk, grf_l_y=np.zeros_like(walk.time)))
    assert "no heel strike in synthetic: the left foot's vertical GRF (grf_l_y / body_weight_N)" in err.message
    assert err.exit_code == 1


def test_a_foot_that_never_lifts_has_no_heel_strike(with_columns):
    walk = synthetic_gait()
    err = raises(with_columns(walk, grf_r_y=np.full_like(walk.time, 700.0)))
    assert "no heel strike" in err.message and "right foot" in err.message and err.exit_code == 1


def test_too_few_cycles_after_skipping():
    walk = synthetic_gait(n_strides=2)
    err = raises(walk)
    assert "too few gait cycles in synthetic: 3 detected (left 1, right 2)" in err.message
    assert "without the first 2 and last 1, 0 remain" in err.message and "--skip-first" in err.hint
    assert err.exit_code == 1
    assert gait_metrics(walk, skip_first=0, skip_last=0)["n_cycles"] == 3


def test_missing_columns_are_named(with_columns):
    walk = synthetic_gait()
    err = raises(with_columns(walk, drop=("knee_angle_l", "com_pos_x")))
    assert "lacks column(s) knee_angle_l, com_pos_x" in err.message and err.exit_code == 1


def test_missing_body_weight(with_columns):
    walk = synthetic_gait()
    err = raises(with_columns(walk, meta={"source": "walk.sto"}))
    assert "walk.sto has no usable body_weight_N" in err.message and err.exit_code == 1


def test_non_finite_samples_and_time_going_backwards(with_columns):
    walk = synthetic_gait()
    hip = walk["hip_flexion_r"].copy()
    hip[300] = np.nan
    err = raises(with_columns(walk, hip_flexion_r=hip))
    assert "column hip_flexion_r is not finite at t = 1.5 s" in err.message and err.exit_code == 1
    backwards = with_columns(walk)
    backwards.time[10] = backwards.time[9]
    assert "must increase strictly" in raises(backwards).message


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"skip_first": -1}, "skip_first must be a whole number >= 0"),
    ({"skip_last": 1.5}, "skip_last must be a whole number >= 0"),
    ({"target_speed": -1.0}, "the target speed must be a positive number"),
])
def test_bad_options_are_usage_errors(kwargs, message):
    err = raises(synthetic_gait(), **kwargs)
    assert message in err.message and err.exit_code == 2
