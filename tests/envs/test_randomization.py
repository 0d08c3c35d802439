"""Scenario randomization (envs/randomization.py): per-episode muscle strength and pushes for training."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reflexdsl.envs.model import load_body
from reflexdsl.envs.randomization import Randomization

BODY = load_body("H0918")

MUSCLES = BODY.muscle_names

SOLEUS = [MUSCLES.index("soleus_r"), MUSCLES.index("soleus_l")]
SPEC = {"weakness": {"soleus": [0.75, 1.0]}, "weakness_probability": 0.5,
        "push_force_N": [50, 150], "push_probability": 0.5, "push_period_s": 5.0}


@given(seed=st.integers(0, 2**32 - 1), low=st.floats(0.05, 1.0), width=st.floats(0.0, 1.0))
@settings(max_examples=60, deadline=None)
def test_draws_stay_in_their_ranges_and_touch_only_the_named_muscles(seed, low, width):
    spec = Randomization.from_mapping({"weakness": {"soleus": [low, min(low + width, 2.0)]},
                                       "push_force_N": [10, 20], "push_probability": 1.0, "push_start_s": [1, 2]})
    strength, pushes = spec.draw(np.random.default_rng(seed), np.ones(18), MUSCLES)
    assert low <= strength[SOLEUS[0]] == strength[SOLEUS[1]] <= min(low + width, 2.0)
    assert np.all(np.delete(strength, SOLEUS) == 1.0)
    assert len(pushes) == 1 and 10 <= pushes[0].force_N <= 20 and 1 <= pushes[0].start_s <= 2
    assert pushes[0].period_s == 5.0 and pushes[0].duration_s == 0.1


def test_probabilities_choose_how_often_a_scenario_applies():
    spec = Randomization.from_mapping(SPEC)
    rng = np.random.default_rng(0)
    draws = [spec.draw(rng, np.ones(18), MUSCLES) for _ in range(2000)]
    weak = np.mean([s[SOLEUS[0]] < 1.0 for s, _ in draws])
    pushed = np.mean([bool(p) for _, p in draws])
    assert 0.45 < weak < 0.55 and 0.45 < pushed < 0.55


def test_the_base_strength_is_kept_for_muscles_not_named():
    spec = Randomization.from_mapping({"weakness": {"soleus_r": [0.5, 0.5]}})
    base = np.full(18, 0.9)
    strength, pushes = spec.draw(np.random.default_rng(1), base, MUSCLES)
    assert strength[SOLEUS[0]] == 0.5 and strength[SOLEUS[1]] == 0.9 and not pushes
    assert np.all(base == 0.9)  # the caller's array is not changed


def test_the_env_draws_a_scenario_per_episode_from_its_seed(make_env, zero_action):
    env = make_env("residual", randomize=SPEC, duration_s=0.5)
    seen = []
    for seed in range(6):
        _, info = env.reset(seed=seed)
        seen.append(info["scenario"])
        strength = env.walker.strength
        for name, scale in info["scenario"]["strength"].items():
            assert strength[MUSCLES.index(name)] == scale
        assert len(env.walker.pushes) == len(info["scenario"]["pushes"])
    assert len({str(s) for s in seen}) > 1
    _, again = env.reset(seed=3)
    assert again["scenario"] == seen[3]


def test_without_randomize_the_reset_info_has_no_scenario_and_the_rng_stream_is_unchanged(make_env, rollout):
    plain = make_env("residual", position_noise=0.01, velocity_noise=0.05)
    _, info = plain.reset(seed=4)
    assert "scenario" not in info
    a = rollout(plain, seed=4)[0]
    b = rollout(make_env("residual", position_noise=0.01, velocity_noise=0.05), seed=4)[0]
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_a_weakened_episode_walks_as_the_fixed_weakness_does(make_env, rollout):
    randomized = make_env("residual", randomize={"weakness": {"soleus": [0.8, 0.8]}})
    fixed = make_env("residual", weakness={"soleus_r": 0.8, "soleus_l": 0.8})
    a = rollout(randomized, seed=0)[0]
    b = rollout(fixed, seed=0)[0]
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize("bad, message", [
    ({"weaknes": {}}, "randomize has no key 'weaknes' (did you mean 'weakness'?)"),
    ({"weakness": {"solues": [0.8, 1.0]}}, "unknown muscle 'solues' (did you mean 'soleus'?)"),
    ({"weakness": {"soleus": 0.8}}, "weakness['soleus'] must be a range [low, high]"),
    ({"weakness": {"soleus": [0.9, 0.8]}}, "low <= high"),
    ({"weakness": {"soleus": [0.0, 0.8]}}, "must be in [0.05, 2]"),
    ({"push_force_N": [100, 50]}, "push_force_N must be [low, high] with low <= high"),
    ({"push_probability": 0.5}, "push_probability > 0 needs push_force_N above 0"),
    ({"push_probability": 1.5, "push_force_N": [1, 2]}, "push_probability must be in [0, 1]"),
    ({"push_period_s": 0.05}, "push_period_s must be longer than push_duration_s"),
    ({"weakness_probability": "half"}, "weakness_probability must be a finite number"),
    ([0.8], "randomize must be an object"),
])
def test_bad_randomize_values_name_the_key(bad, message, make_env):
    with pytest.raises(ValueError) as info:
        make_env("residual", randomize=bad)
    assert message in str(info.value)


def test_train_cli_refuses_a_bad_randomize_with_its_message(tmp_path):
    import subprocess
    import sys

    result = subprocess.run(
        [sys.executable, "-m", "reflexdsl", "train", "--mode", "residual", "--steps", "100",
         "--env-kwarg", 'randomize={"weakness": {"solues": [0.8, 1.0]}}', "--out", str(tmp_path / "run")],
        capture_output=True, text=True)
    assert result.returncode == 2, result.stderr
    assert "unknown muscle 'solues'" in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "run").exists()
