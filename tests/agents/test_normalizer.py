"""Observation normalizer: running statistics equal numpy's over everything recorded and committed."""

from __future__ import annotations

import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from reflexdsl.agents.normalizer import ObservationNormalizer

batches = st.lists(arrays(np.float64, st.tuples(st.integers(1, 20), st.just(3)),
                          elements=st.floats(-1e3, 1e3, allow_nan=False)), min_size=1, max_size=6)


@settings(max_examples=60, deadline=None)
@given(batches=batches)
def test_committed_statistics_equal_numpys(batches):
    normalizer = ObservationNormalizer(3, std_floor=1e-2, clip=1e9)
    for batch in batches:
        normalizer.record(batch)
    normalizer.commit()
    data = np.concatenate(batches)
    np.testing.assert_allclose(normalizer.mean, data.mean(axis=0), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(normalizer.std, np.maximum(data.std(axis=0), 1e-2), rtol=1e-7, atol=1e-9)
    obs = torch.tensor(data[:2], dtype=torch.float32)
    expected = (data[:2] - data.mean(axis=0)) / np.maximum(data.std(axis=0), 1e-2)
    np.testing.assert_allclose(normalizer(obs).numpy(), expected, rtol=1e-4, atol=1e-3)


def test_recorded_observations_count_only_after_commit_and_outputs_are_clipped():
    normalizer = ObservationNormalizer(2, clip=5.0)
    normalizer.record(np.array([[10.0, -4.0], [12.0, -2.0]]))
    assert np.array_equal(normalizer.mean, [0.0, 0.0]) and np.array_equal(normalizer.std, [1.0, 1.0])
    normalizer.commit()
    assert np.allclose(normalizer.mean, [11.0, -3.0])
    assert normalizer(torch.tensor([[1e6, -1e6]])).tolist() == [[5.0, -5.0]]


def test_state_round_trip_keeps_pending_statistics():
    rng = np.random.default_rng(0)
    normalizer = ObservationNormalizer(4)
    normalizer.record(rng.normal(size=(30, 4)))
    normalizer.commit()
    normalizer.record(rng.normal(size=(7, 4)) + 3)
    copy = ObservationNormalizer(4)
    copy.load_state_dict(normalizer.state_dict())
    normalizer.commit()
    copy.commit()
    assert np.array_equal(copy.mean, normalizer.mean) and np.array_equal(copy.std, normalizer.std)
