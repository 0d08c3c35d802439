"""Heel strikes, gait cycles, skipping and time normalization."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reflexdsl.analysis import cycles as cyc
from reflexdsl.analysis import gait_metrics
from reflexdsl.analysis.synthetic import synthetic_gait


def square_contacts(time: np.ndarray, intervals: list[tuple[float, float]], level: float = 1.0) -> np.ndarray:
    grf = np.zeros_like(time)
    for on, off in intervals:
        grf[(time >= on) & (time < off)] = level
    return grf


def test_crossings_are_interpolated_between_samples():
    time = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    signal = np.array([0.0, 0.0, 1.0, 1.0, 0.0])
    rising, falling = cyc.threshold_crossings(time, signal, 0.25)
    assert rising == pytest.approx([1.25])
    assert falling == pytest.approx([3.75])


def test_a_contact_under_way_at_the_start_is_not_a_heel_strike():
    time = np.linspace(0.0, 3.0, 3001)
    grf = square_contacts(time, [(0.0, 0.4), (1.0, 1.6), (2.0, 2.6)])
    assert [on for on, _ in cyc.contacts(time, grf)] == pytest.approx([1.0, 2.0], abs=1e-3)


def test_cycles_run_from_heel_strike_to_the_next_heel_strike():
    time = np.linspace(0.0, 4.0, 4001)
    grf = square_contacts(time, [(0.5, 1.1), (1.5, 2.1), (2.5, 3.1), (3.5, 4.1)])
    found = cyc.leg_cycles("right", time, grf)
    assert [(c.start_s, c.toe_off_s, c.end_s) for c in found] == [
        pytest.approx(t, abs=1e-3) for t in [(0.5, 1.1, 1.5), (1.5, 2.1, 2.5), (2.5, 3.1, 3.5)]]
    assert found[0].stance_percent == pytest.approx(60.0, abs=0.2)


def test_a_short_bump_in_swing_is_absorbed_into_the_previous_cycle():
    time = np.linspace(0.0, 4.0, 4001)
    grf = square_contacts(time, [(0.5, 1.1), (1.3, 1.33), (1.5, 2.1), (2.5, 3.1)])
    found = cyc.leg_cycles("right", time, grf)
    assert [(c.start_s, c.end_s) for c in found] == [pytest.approx(t, abs=1e-3) for t in [(0.5, 1.5), (1.5, 2.5)]]


def test_contact_chatter_does_not_split_a_stance():
    time = np.linspace(0.0, 4.0, 4001)
    grf = square_contacts(time, [(0.5, 0.8), (0.805, 1.1), (1.5, 2.1), (2.5, 3.1)])
    found = cyc.leg_cycles("right", time, grf)
    assert [(c.start_s, c.toe_off_s) for c in found] == [pytest.approx(t, abs=1e-3) for t in [(0.5, 1.1), (1.5, 2.1)]]


def test_skipping_counts_the_time_sorted_list_of_both_legs():
    listed = [cyc.GaitCycle("right" if i % 2 else "left", float(i), float(i) + 0.5, float(i) + 2) for i in range(6)]
    assert [c.start_s for c in cyc.skip_cycles(listed, 2, 1)] == [2.0, 3.0, 4.0]
    assert cyc.skip_cycles(listed, 3, 3) == []
    assert cyc.skip_cycles(listed, 0, 0) == listed


def test_normalization_samples_101_points_from_heel_strike_to_heel_strike():
    time = np.linspace(0.0, 2.0, 201)
    cycle = cyc.GaitCycle("left", 0.5, 1.0, 1.5)
    values = cyc.normalize_cycle(time, 10.0 * time, cycle)
    assert values.shape == (101,)
    assert values[0] == pytest.approx(5.0) and values[50] == pytest.approx(10.0) and values[-1] == pytest.approx(15.0)


def test_grf_with_a_known_number_of_heel_strikes():
    walk = synthetic_gait(n_strides=9)
    grf = {side: walk[f"grf_{cyc.SIDE_SUFFIX[side]}_y"] / walk.meta["body_weight_N"] for side in cyc.SIDES}
    found = cyc.extract_cycles(walk.time, grf)
    # right: 10 heel strikes in the record -> 9 cycles; left: its first is mid-stance at t=0 and its
    # last heel strike falls on the record's last sample -> 9 heel strikes -> 8 cycles
    assert [len(cyc.contacts(walk.time, grf[s])) for s in cyc.SIDES] == [9, 10]
    assert sum(c.side == "right" for c in found) == 9 and sum(c.side == "left" for c in found) == 8
    assert [c.start_s for c in found] == sorted(c.start_s for c in found)


def test_periodic_gait_gives_the_exact_stride_time_and_zero_cv():
    metrics = gait_metrics(synthetic_gait(stride_time_s=1.1, speed_m_s=1.25, n_strides=10))
    assert metrics["stride_time_s"] == pytest.approx(1.1, abs=1e-9)
    assert metrics["stride_length_m"] == pytest.approx(1.1 * 1.25, abs=1e-9)
    assert metrics["speed_m_s"] == pytest.approx(1.25, abs=1e-9)
    assert metrics["cv_stride_time_pct"] == pytest.approx(0.0, abs=1e-9)
    assert metrics["cv_stride_length_pct"] == pytest.approx(0.0, abs=1e-9)
    assert metrics["n_cycles"] == 10 + 9 - 3


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(0.8, 1.4), min_size=5, max_size=9))
def test_every_generated_stride_is_found_with_its_duration(strides):
    walk = synthetic_gait(stride_times_s=strides)
    grf = walk["grf_r_y"] / walk.meta["body_weight_N"]
    found = cyc.leg_cycles("right", walk.time, grf)
    assert len(found) == len(strides)
    durations = np.array([c.duration_s for c in found])
    assert np.max(np.abs(durations - np.array(strides))) < 1.0 / 200.0  # within one sample


@settings(max_examples=20, deadline=None)
@given(st.lists(st.floats(0.9, 1.3), min_size=6, max_size=8), st.floats(-5.0, 50.0))
def test_stride_cv_does_not_depend_on_where_the_clock_starts(strides, shift_s):
    walk = synthetic_gait(stride_times_s=strides)
    shifted = synthetic_gait(stride_times_s=strides)
    shifted.time = shifted.time + shift_s
    a, b = gait_metrics(walk), gait_metrics(shifted)
    for key in ("cv_stride_time_pct", "cv_stride_length_pct", "stride_time_s", "stride_length_m", "speed_m_s"):
        assert b[key] == pytest.approx(a[key], rel=1e-6, abs=1e-9), key
    assert b["n_cycles"] == a["n_cycles"]
