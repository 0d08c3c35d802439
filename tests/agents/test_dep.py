"""DEP: the batched controller against a literal reading of the update equations, shapes, behaviour,
and the StochSwitchDep mixing rule."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reflexdsl.agents.config import DEPConfig
from reflexdsl.agents.dep import DEP, DEPSwitch


def sensor_trace(steps, n_envs=2, n_motors=18, seed=0):
    """Fiber-length-like signals: phase-shifted oscillations around 1 with a little noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps)[:, None, None] * 0.025
    phase = rng.uniform(0, 2 * np.pi, size=(1, n_envs, n_motors))
    return 1.0 + 0.2 * np.sin(2 * np.pi * t + phase) + 0.01 * rng.normal(size=(steps, n_envs, n_motors))


def literal_dep(trace, config):
    """One env, written from the equations with Python lists; returns the action sequence."""
    n = trace.shape[1]
    lmin, lmax = np.full(n, 100.0), np.zeros(n)
    buffer, smoothed, bias, y_prev = [], None, np.zeros(n), np.zeros(n)
    controller = np.zeros((n, n))
    outputs = []
    for lengths in trace:
        lmax, lmin = np.maximum(lmax, lengths), np.minimum(lmin, lengths)
        x = 2 * ((lengths - lmin) / (lmax - lmin + 0.1) - 0.5)
        smoothed = x.copy() if smoothed is None else smoothed + (x - smoothed) / config.s4avg
        buffer = (buffer + [smoothed])[-config.buffer_size:]
        if len(buffer) > 2 + config.time_dist:
            c = np.zeros((n, n))
            for s in range(2, min(len(buffer) - config.time_dist, config.tau)):
                chi = buffer[-s] - buffer[-s - 1]
                v = buffer[-s - config.time_dist] - buffer[-s - 1 - config.time_dist]
                c += np.outer(-np.eye(n) @ chi, v)
            norms = np.linalg.norm(c @ -np.eye(n).T, axis=1, keepdims=True)
            controller = config.kappa * c / (norms + 10.0**-config.regularization)
        bias = bias - np.clip(config.bias_rate * y_prev, -0.05, 0.05) - 0.001 * bias
        q = controller @ smoothed
        y_prev = np.clip(np.tanh(config.kappa * q / (np.linalg.norm(q) + 10.0**-config.regularization) + bias), -1, 1)
        outputs.append(y_prev)
    return np.array(outputs)


@settings(max_examples=8, deadline=None)
@given(tau=st.integers(3, 12), time_dist=st.integers(0, 4), kappa=st.sampled_from([1.0, 20.0, 1000.0]),
       seed=st.integers(0, 100))
def test_batched_dep_equals_the_literal_equations_per_env(tau, time_dist, kappa, seed):
    config = DEPConfig(tau=tau, time_dist=time_dist, kappa=kappa, buffer_size=tau + time_dist + 3)
    trace = sensor_trace(40, n_envs=3, n_motors=5, seed=seed)
    dep = DEP(3, 5, config)
    batched = np.array([dep.step(lengths) for lengths in trace])
    for env in range(3):
        np.testing.assert_allclose(batched[:, env], literal_dep(trace[:, env], config), atol=1e-9)


def test_reference_values_give_bang_bang_actions_of_the_right_shape():
    config = DEPConfig()
    assert (config.kappa, config.tau, config.time_dist, config.buffer_size) == (1000.0, 40, 5, 200)
    assert (config.intervention_proba, config.intervention_length) == (0.00371, 8)
    dep = DEP(4, 18, config)
    outputs = np.array([dep.step(lengths) for lengths in sensor_trace(120, n_envs=4)])
    assert outputs.shape == (120, 4, 18)
    assert np.all(np.abs(outputs) <= 1)
    assert np.all(outputs[: 2 + config.time_dist] == 0)  # no controller before enough history
    learned = outputs[60:]
    assert np.mean(np.abs(learned) > 0.99) > 0.95  # kappa = 1000: essentially +-1
    assert np.all((learned > 0).any(axis=0) & (learned < 0).any(axis=0))  # every motor switches


def test_dep_tracks_running_sensor_extremes_across_episodes():
    dep = DEP(1, 2, DEPConfig())
    x = dep.sensor(np.array([[1.0, 2.0]]))
    assert np.allclose(x, 2 * (0 / 0.1 - 0.5))
    dep.sensor(np.array([[0.5, 2.5]]))
    x = dep.sensor(np.array([[1.0, 2.0]]))
    assert np.allclose(x, 2 * (np.array([0.5, 0.0]) / np.array([0.6, 0.6]) - 0.5))


def test_state_round_trip_continues_identically():
    trace = sensor_trace(80)
    dep = DEP(2, 18, DEPConfig())
    for lengths in trace[:50]:
        dep.step(lengths)
    copy = DEP(2, 18, DEPConfig())
    copy.load_state_dict(dep.state_dict())
    for lengths in trace[50:]:
        assert np.array_equal(dep.step(lengths), copy.step(lengths))


def test_switch_prefills_with_dep_then_alternates_as_specified():
    config = DEPConfig(steps_dep_only=100, intervention_proba=0.05, intervention_length=8, test_episode_every=3)
    switch = DEPSwitch(config, np.random.default_rng(0))
    assert {switch.choose(step, 1) for step in range(0, 101)} == {DEPSwitch.DEP}
    assert switch.choose(101, 3) == DEPSwitch.POLICY_ONLY  # greedy episode: no DEP
    choices = [switch.choose(200 + i, 1) for i in range(40_000)]
    runs, current = [], 0
    for choice in choices:
        if choice == DEPSwitch.DEP:
            current += 1
        elif current:
            runs.append(current)
            current = 0
    assert set(runs) == {8}  # every intervention lasts exactly intervention_length steps
    expected_share = 8 / (8 + 1 / 0.05)
    assert choices.count(DEPSwitch.DEP) / len(choices) == pytest.approx(expected_share, rel=0.1)


def test_switch_state_round_trip():
    config = dataclasses.replace(DEPConfig(), steps_dep_only=0, intervention_proba=0.3)
    switch = DEPSwitch(config, np.random.default_rng(1))
    for i in range(10):
        switch.choose(i + 1, 1)
    copy = DEPSwitch(config, np.random.default_rng(1))
    copy.load_state_dict(switch.state_dict())
    copy.rng.bit_generator.state = switch.rng.bit_generator.state
    assert [switch.choose(20 + i, 1) for i in range(50)] == [copy.choose(20 + i, 1) for i in range(50)]
