"""The paper's formulas: reference-range score, D_y, CV, RMS."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reflexdsl.analysis import scores

finite = st.floats(-1e3, 1e3, allow_nan=False)


def test_a_profile_inside_the_band_scores_100():
    lower, upper = np.zeros(101), np.full(101, 10.0)
    assert scores.reference_score(np.full(101, 5.0), lower, upper) == 100.0
    assert scores.reference_score(lower, lower, upper) == 100.0  # the bounds belong to the band


def test_a_profile_shifted_out_by_half_a_band_width_scores_50():
    lower, upper = np.zeros(101), np.full(101, 10.0)
    assert scores.reference_score(np.full(101, 15.0), lower, upper) == pytest.approx(50.0)
    assert scores.reference_score(np.full(101, -5.0), lower, upper) == pytest.approx(50.0)


def test_violation_is_averaged_over_the_samples():
    lower, upper = np.zeros(4), np.full(4, 2.0)
    profile = np.array([1.0, 3.0, 1.0, -1.0])  # violations 0, 1, 0, 1 over width 2
    assert scores.band_violation_error(profile, lower, upper) == pytest.approx(0.25)
    assert scores.reference_score(profile, lower, upper) == pytest.approx(75.0)


def test_a_profile_far_outside_scores_0_not_negative():
    assert scores.reference_score(np.full(5, 100.0), np.zeros(5), np.ones(5)) == 0.0


def test_a_zero_width_band_uses_the_0_01_floor():
    # GRF band is [0, 0] in swing: 0.001 BW above it costs 0.001 / 0.01 = 10 % at that sample
    assert scores.band_violation_error(np.array([0.001]), np.zeros(1), np.zeros(1)) == pytest.approx(0.1)


def test_waveform_difference_is_the_rms_of_left_minus_right():
    left = np.array([1.0, 2.0, 3.0, 4.0])
    assert scores.waveform_difference(left, left) == 0.0
    assert scores.waveform_difference(left + 3.0, left) == pytest.approx(3.0)
    assert scores.waveform_difference(np.array([1.0, -1.0]), np.zeros(2)) == pytest.approx(1.0)


def test_cv_is_100_sigma_over_mu():
    assert scores.coefficient_of_variation(np.array([1.0, 1.0, 1.0])) == 0.0
    assert scores.coefficient_of_variation(np.array([0.9, 1.1])) == pytest.approx(10.0)


def test_rms():
    assert scores.rms(np.array([3.0, -3.0, 3.0])) == pytest.approx(3.0)
    assert scores.rms(np.sin(np.linspace(0, 2 * np.pi, 100001))) == pytest.approx(1 / np.sqrt(2), rel=1e-4)


@st.composite
def band_and_profile(draw):
    n = draw(st.integers(2, 120))
    a = np.array(draw(st.lists(finite, min_size=n, max_size=n)))
    b = np.array(draw(st.lists(finite, min_size=n, max_size=n)))
    profile = np.array(draw(st.lists(finite, min_size=n, max_size=n)))
    return np.minimum(a, b), np.maximum(a, b), profile


@settings(max_examples=200, deadline=None)
@given(band_and_profile())
def test_score_lies_in_0_to_100(args):
    lower, upper, profile = args
    assert 0.0 <= scores.reference_score(profile, lower, upper) <= 100.0


@settings(max_examples=200, deadline=None)
@given(band_and_profile(), st.data())
def test_any_profile_inside_the_band_scores_100(args, data):
    lower, upper, _ = args
    u = np.array(data.draw(st.lists(st.floats(0.0, 1.0), min_size=len(lower), max_size=len(lower))))
    inside = np.clip(lower + u * (upper - lower), lower, upper)
    assert scores.reference_score(inside, lower, upper) == 100.0


@settings(max_examples=100, deadline=None)
@given(band_and_profile(), st.floats(0.0, 50.0), st.floats(0.0, 50.0))
def test_moving_further_out_never_raises_the_score(args, step, more):
    lower, upper, _ = args
    near = scores.reference_score(upper + step, lower, upper)
    far = scores.reference_score(upper + step + more, lower, upper)
    assert far <= near + 1e-9


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(0.1, 10.0), min_size=2, max_size=40), st.floats(0.01, 100.0))
def test_cv_is_scale_invariant(values, factor):
    values = np.array(values)
    assert scores.coefficient_of_variation(values * factor) == pytest.approx(
        scores.coefficient_of_variation(values), rel=1e-6, abs=1e-9)
