"""The speed-conditioned observation layout ("speed", envs/observation.py) and the per-episode target draw
(`speed_range`, `speed_changes`; envs/speed.py `SpeedDraw`) in the env and the vector env: short episodes only."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from reflexdsl.envs import make, make_vector
from reflexdsl.envs.model import load_body
from reflexdsl.envs.observation import LAYOUTS, SPEED_BLOCKS, ObservationLayout
from reflexdsl.envs.speed import SpeedDraw
from reflexdsl.resources import DEFAULT_BODY

REPO = Path(__file__).resolve().parents[2]
FAMILY = str(REPO / "topologies" / "h0918_rs2.speeds.params.json")
BODY = load_body(DEFAULT_BODY)
DRAWN = dict(params=FAMILY, speed_range=[0.8, 1.2], duration_s=2.0,
             speed_changes={"probability": 1.0, "ramp_s": [0.1, 0.3]})


def _speed_entries(obs: np.ndarray) -> tuple[float, float, float]:
    blocks = BODY.observation.with_kind("speed").blocks
    return tuple(float(obs[blocks[name].start]) for name, _ in SPEED_BLOCKS)


# ------------------------------------------------------------------------------------------------ the layout
def test_the_speed_layout_is_the_standard_one_and_three_entries():
    standard, speed = BODY.observation, BODY.observation.with_kind("speed")
    assert standard.kind == "standard" and LAYOUTS == ("standard", "speed")
    assert speed.dim == standard.dim + 3 and standard == ObservationLayout(BODY.n_muscles, len(BODY.coordinates))
    assert {k: v for k, v in speed.blocks.items() if k in standard.blocks} == standard.blocks  # a prefix
    assert [speed.blocks[n] for n, _ in SPEED_BLOCKS] == [slice(standard.dim + k, standard.dim + k + 1)
                                                          for k in range(3)]
    assert speed.blocks["target_speed"].start == standard.dim and speed.has_speed and not standard.has_speed
    with pytest.raises(ValueError, match="observation layout must be one of 'standard', 'speed'"):
        ObservationLayout(BODY.n_muscles, len(BODY.coordinates), "target")


def test_the_standard_layout_is_unchanged_and_the_prefix_of_the_speed_one():
    """The default env, one with observation="standard" and one with "speed": the same observations (the speed
    one's prefix) and rewards, bit for bit; the speed entries are v*, v* - the COM speed and, at a constant
    target, v* again."""
    common = dict(params=FAMILY, target_speed=1.0, duration_s=1.0, position_noise=0.01, velocity_noise=0.05,
                  random_swap=True)
    envs = [make("residual", **common), make("residual", observation="standard", **common),
            make("residual", observation="speed", **common)]
    assert [e.observation_space.shape[0] for e in envs] == [BODY.observation.dim] * 2 + [BODY.observation.dim + 3]
    rows = [e.reset(seed=7) for e in envs]
    action = np.array([0.2, -0.1, 0.05, 0.1])
    for _ in range(15):
        (o0, i0), (o1, _), (o2, _) = rows
        assert np.array_equal(o0, o1) and np.array_equal(o0, o2[:len(o0)])
        target, error, controller = _speed_entries(o2)
        assert target == 1.0 == controller and error == target - i0["speed"]
        steps = [e.step(action) for e in envs]
        assert steps[0][1] == steps[1][1] == steps[2][1]
        rows = [(s[0], s[4]) for s in steps]


def test_the_speed_entries_follow_a_schedule_and_the_familys_rate():
    env = make("residual", params=FAMILY, target_speed="0.8@0,1.2@0.25", duration_s=1.0, observation="speed")
    obs, _ = env.reset(seed=0)
    assert _speed_entries(obs)[0] == 0.8 == _speed_entries(obs)[2]
    seen = []
    for _ in range(30):
        obs, *_ = env.step(np.zeros(4))
        seen.append(_speed_entries(obs))
    target, _, controller = seen[-1]
    assert target == 1.2 == env.current_target() and controller == env.follower.speed
    assert controller == pytest.approx(0.8 + 0.2 * (0.75 - 0.25), abs=0.002)  # 0.5 s after the step at 0.2 m/s²


# ------------------------------------------------------------------------------------------------ the draw
def test_the_draw_is_seeded_deterministic_and_within_its_range():
    draw = SpeedDraw.of([0.8, 1.2], {"probability": 0.5, "count": 2, "ramp_s": [0.5, 3.0]}, 25.0)
    schedules = [draw.draw(np.random.default_rng(seed)) for seed in range(200)]
    assert schedules == [draw.draw(np.random.default_rng(seed)) for seed in range(200)]
    assert 60 < sum(not s.is_constant for s in schedules) < 140  # about half the episodes change speed
    assert len({s.initial for s in schedules}) > 150
    for s in schedules:
        assert 0.8 <= s.speeds[0] and s.speeds[1] <= 1.2 and s.end_s < 25.0
        assert len(s.changes) in (1, 3)
        for k, c in enumerate(s.changes[1:], start=1):
            assert abs(c.start_s - k * 25 / 3) <= 25 / 3 / 5 + 1e-9 and (c.ramp_s == 0 or 0.5 <= c.ramp_s <= 3.0)
    ramps = [c.ramp_s for s in schedules for c in s.changes[1:]]
    assert 0 < sum(r > 0 for r in ramps) < len(ramps)  # steps and ramps
    constant = SpeedDraw.of([1.0, 1.0], None, 25.0)
    assert constant.draw(np.random.default_rng(3)).changes[0].speed == 1.0


def test_a_drawn_target_starts_as_an_env_built_at_that_target():
    """Each reset draws the target first; the episode then is the one of an env built with that target
    (the family's parameters and initial state there), observation for observation."""
    env = make("residual", observation="speed", **{**DRAWN, "speed_changes": None})
    starts = {}
    for seed in (0, 1, 2):
        obs, info = env.reset(seed=seed)
        starts[seed] = env.target_speed
        assert 0.8 <= env.target_speed <= 1.2 and info["speed_profile"] == f"{env.target_speed:g}"
        assert _speed_entries(obs)[0] == env.target_speed
        fixed = make("residual", params=FAMILY, target_speed=env.target_speed, duration_s=2.0, observation="speed")
        expected, _ = fixed.reset(seed=seed)
        assert np.array_equal(obs, expected) and np.array_equal(env.kernel.params, fixed.kernel.params)
        for _ in range(5):
            a = env.step(np.full(4, 0.1))
            b = fixed.step(np.full(4, 0.1))
            assert np.array_equal(a[0], b[0]) and a[1] == b[1]
    assert len(set(starts.values())) == 3
    assert env.reset(seed=1)[1]["speed_profile"] == f"{starts[1]:g}"


def test_the_vector_env_draws_and_observes_as_the_env():
    venv = make_vector("residual", 3, observation="speed", position_noise=0.01, velocity_noise=0.05,
                       random_swap=True, **DRAWN)
    envs = [make("residual", observation="speed", position_noise=0.01, velocity_noise=0.05, random_swap=True,
                 **DRAWN) for _ in range(3)]
    obs, infos = venv.reset(seed=[10, 11, 12])
    for e, env in enumerate(envs):
        o, info = env.reset(seed=10 + e)
        assert np.array_equal(o, obs[e]) and info["speed_profile"] == infos["speed_profile"][e]
    rng = np.random.default_rng(0)
    for _ in range(40):
        actions = rng.uniform(-0.3, 0.3, (3, 4))
        obs, rewards, terminated, truncated, _ = venv.step(actions)
        for e, env in enumerate(envs):
            o, r, t, tr, _ = env.step(actions[e])
            assert np.array_equal(o, obs[e]) and r == rewards[e] and (t, tr) == (terminated[e], truncated[e])


# ------------------------------------------------------------------------------------------------ bad values
@pytest.mark.parametrize("kwargs, message", [
    ({"observation": "speeds"}, "observation must be one of 'standard', 'speed', got 'speeds'"),
    ({"speed_range": [1.2, 0.8]}, "speed_range must be [low, high] with 0 < low <= high <= 3 m/s"),
    ({"speed_range": 1.0}, "speed_range must be [low, high] in m/s, got 1.0"),
    ({"speed_range": [0.6, 1.2]}, "speed_range [0.6, 1.2] m/s lies outside the knots of the speed family"),
    ({"speed_changes": {"count": 2}}, "speed_changes draws changes of the target within speed_range"),
    ({"speed_range": [0.8, 1.2], "speed_changes": {"cuont": 2}}, "speed_changes: unknown key 'cuont'"),
    ({"speed_range": [0.8, 1.2], "speed_changes": {"probability": 2}}, "must be a probability in [0, 1]"),
    ({"speed_range": [0.8, 1.2], "speed_changes": {"count": 0}}, "must be a whole number in [1, 20]"),
    ({"speed_range": [0.8, 1.2], "speed_changes": {"ramp_s": [1, 5]}}, "ramps up to 5 s do not fit 2 changes"),
    ({"speed_range": [0.8, 1.2], "target_speed": "0.8@0,1.2@5"}, "give target_speed as a number"),
])
def test_bad_values_are_refused_with_a_message(kwargs, message):
    for build in (lambda: make("residual", **{"params": FAMILY, **kwargs}),
                  lambda: make_vector("residual", 2, **{"params": FAMILY, **kwargs})):
        with pytest.raises(ValueError) as caught:
            build()
        assert message in str(caught.value)
