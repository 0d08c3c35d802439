"""Replay buffer: n-step returns against a hand-computed oracle, ring-buffer order, state round trip."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reflexdsl.agents.replay import ReplayBuffer

GAMMA = 0.9


def oracle(rewards, terminated, truncated, n_step):
    """Stored transitions of one env, by hand: (obs id t, R, next id, discount).

    Within an episode, step t gets k = min(n, steps left in the episode) rewards; the bootstrap is
    gamma^k, or 0 when the k-th step is a fall. In the last, unfinished episode only transitions
    with a full n-step horizon have left the window yet.
    """
    rows, start = [], 0
    ends = [t for t in range(len(rewards)) if terminated[t] or truncated[t]]
    segments = [(s, e + 1, True) for s, e in zip([0] + [e + 1 for e in ends], ends, strict=False)]
    start = ends[-1] + 1 if ends else 0
    if start < len(rewards):
        segments.append((start, len(rewards), False))
    for begin, end, finished in segments:
        for t in range(begin, end):
            k = min(n_step, end - t)
            if not finished and k < n_step:
                continue
            ret = sum(GAMMA**i * rewards[t + i] for i in range(k))
            fell = finished and t + k == end and terminated[end - 1]
            rows.append((t, ret, t + k, 0.0 if fell else GAMMA**k))
    return rows


step = st.tuples(st.floats(-10, 10, allow_nan=False, width=32), st.sampled_from(["", "term", "trunc"]))


@settings(max_examples=80, deadline=None)
@given(n_step=st.integers(1, 4), n_envs=st.integers(1, 3), data=st.data())
def test_n_step_transitions_match_the_oracle(n_step, n_envs, data):
    length = data.draw(st.integers(1, 25))
    steps = [data.draw(st.lists(step, min_size=length, max_size=length)) for _ in range(n_envs)]
    rewards = np.array([[r for r, _ in env] for env in steps]).T  # (T, envs)
    terminated = np.array([[f == "term" for _, f in env] for env in steps]).T
    truncated = np.array([[f == "trunc" for _, f in env] for env in steps]).T
    buffer = ReplayBuffer(10_000, obs_dim=2, act_dim=1, n_envs=n_envs, n_step=n_step, discount=GAMMA)
    envs = np.arange(n_envs, dtype=np.float32)
    for t in range(length):
        # obs encodes (env, t); the "true next observation" is (env, t + 1) even at an episode end
        obs = np.stack([envs, np.full(n_envs, t, np.float32)], axis=1)
        next_obs = np.stack([envs, np.full(n_envs, t + 1, np.float32)], axis=1)
        actions = obs[:, 1:] * 10
        buffer.store(obs, actions, rewards[t], next_obs, terminated[t], terminated[t] | truncated[t])

    got = buffer.transitions()
    assert np.array_equal(got["actions"][:, 0], got["obs"][:, 1] * 10)  # actions travel with their obs
    rows = sorted((int(o[0]), int(o[1]), float(r), int(n[1]), float(d)) for o, r, n, d in
                  zip(got["obs"], got["rewards"], got["next_obs"], got["discounts"], strict=True))
    want = sorted((env, t, ret, nxt, disc) for env in range(n_envs)
                  for t, ret, nxt, disc in oracle(rewards[:, env], terminated[:, env], truncated[:, env], n_step))
    assert [r[:2] + r[3:4] for r in rows] == [w[:2] + w[3:4] for w in want]
    np.testing.assert_allclose([r[2] for r in rows], [w[2] for w in want], rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose([r[4] for r in rows], [w[4] for w in want], rtol=1e-6)


def test_a_fall_stops_the_bootstrap_and_a_time_limit_does_not():
    buffer = ReplayBuffer(10, obs_dim=1, act_dim=1, n_envs=2, n_step=1, discount=0.5)
    buffer.store(np.zeros((2, 1)), np.zeros((2, 1)), np.array([1.0, 2.0]), np.ones((2, 1)),
                 terminated=np.array([True, False]), ended=np.array([True, True]))
    assert buffer.transitions()["discounts"].tolist() == [0.0, 0.5]


def test_ring_buffer_keeps_the_newest_in_order():
    buffer = ReplayBuffer(5, obs_dim=1, act_dim=1, n_envs=1)
    for t in range(12):
        buffer.store(np.array([[t]]), np.zeros((1, 1)), np.array([float(t)]), np.array([[t + 1]]),
                     np.array([False]), np.array([False]))
    assert len(buffer) == 5
    assert buffer.transitions()["obs"][:, 0].tolist() == [7, 8, 9, 10, 11]
    batch = buffer.sample(64, np.random.default_rng(0))
    assert batch["obs"].shape == (64, 1) and set(batch["obs"][:, 0]) <= {7, 8, 9, 10, 11}
    assert np.array_equal(batch["rewards"], batch["obs"][:, 0])


def test_state_round_trip():
    rng = np.random.default_rng(1)
    buffer = ReplayBuffer(50, obs_dim=3, act_dim=2, n_envs=2, n_step=3)
    for _ in range(40):
        buffer.store(rng.normal(size=(2, 3)), rng.normal(size=(2, 2)), rng.normal(size=2), rng.normal(size=(2, 3)),
                     rng.random(2) < 0.1, rng.random(2) < 0.2)
    copy = ReplayBuffer(50, obs_dim=3, act_dim=2, n_envs=2, n_step=3)
    copy.load_state_dict(buffer.state_dict())
    for key, value in buffer.transitions().items():
        assert np.array_equal(copy.transitions()[key], value)
    assert np.array_equal(copy.sample(8, np.random.default_rng(5))["obs"], buffer.sample(8, np.random.default_rng(5))["obs"])
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(60, obs_dim=3, act_dim=2, n_envs=2).load_state_dict(buffer.state_dict())
