"""The Gymnasium environment: API conformance, determinism, observation layout, reward, termination, and the
paper's perturbations (docs/ENV.md). Episodes are short; with the test parameter file the walker stays upright
for about 2 s."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from envs_support import FALL_TIME_S, PARAMS, TOPOLOGY, make_env, rollout, zero_action
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st
from reflexdsl.envs import ENV_IDS
from reflexdsl.envs.env import MODES, OBS_DIM, OBS_LAYOUT
from reflexdsl.envs.model import COORDINATES, MUSCLES
from reflexdsl.envs.reward import TERMS, RewardWeights, speed_reward
from reflexdsl.envs.walker import Push

# The observation is unbounded by design (force and velocity sensors have no hard range); the checker warns.
UNBOUNDED_OBS_WARNINGS = ("observation space minimum value is -infinity", "observation space maximum value is infinity")


# ---------------------------------------------------------------------------------------------- API
@pytest.mark.parametrize("mode", MODES)
def test_check_env_passes_for_every_mode(mode):
    env = make_env(mode, duration_s=0.5)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    unexpected = [str(w.message) for w in caught if not any(s in str(w.message) for s in UNBOUNDED_OBS_WARNINGS)]
    assert unexpected == []


def test_action_spaces_per_mode():
    assert make_env("reflex").action_space.shape == (0,)
    residual = make_env("residual")
    assert residual.action_space.shape == (4,)  # h0918_rs2 declares four residual slots
    assert (residual.action_space.low == -1).all() and (residual.action_space.high == 1).all()
    direct = make_env("direct")
    assert direct.action_space.shape == (18,)
    assert (direct.action_space.low == 0).all() and (direct.action_space.high == 1).all()


@pytest.mark.parametrize("mode", MODES)
def test_registered_ids_build_the_same_env(mode):
    env = gym.make(ENV_IDS[mode], topology=str(TOPOLOGY), params=str(PARAMS), duration_s=0.2)
    assert env.unwrapped.mode == mode
    obs, _ = env.reset(seed=0)
    assert obs.shape == (OBS_DIM,)
    env.close()


def test_bad_constructor_arguments_are_value_errors():
    with pytest.raises(ValueError, match="unknown mode 'walk'"):
        make_env("walk")
    with pytest.raises(ValueError, match="target speed"):
        make_env(target_speed=0.0)
    with pytest.raises(ValueError, match="render_mode"):
        make_env(render_mode="human")
    with pytest.raises(ValueError, match="unknown muscle 'soleus'"):
        make_env(weakness={"soleus": 0.8})  # the env wants full names; the CLI expands stems


def test_wrong_action_shape_is_a_value_error():
    env = make_env("residual")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="4 values"):
        env.step(np.zeros(3))
    env = make_env("direct")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="18 excitations"):
        env.step(np.zeros(17))


# ---------------------------------------------------------------------------------------------- determinism
def test_same_seed_gives_the_same_trajectory():
    env = make_env("residual", duration_s=0.5, position_noise=0.02, velocity_noise=0.1, record=True)
    rng = np.random.default_rng(3)
    actions = rng.uniform(-1, 1, (20, 4))
    runs = []
    for _ in range(2):
        obs, rewards, _, _, _ = rollout(env, seed=11, action=iter(actions).__next__)
        runs.append((obs, rewards, env.trajectory()))
    (o1, r1, t1), (o2, r2, t2) = runs
    assert np.array_equal(o1, o2) and np.array_equal(r1, r2)
    assert t1.names == t2.names and len(t1) == 100
    for name in t1.names:
        assert np.array_equal(t1[name], t2[name]), name


def test_a_fresh_env_with_the_same_seed_matches():
    a, b = (make_env(duration_s=0.3, position_noise=0.02) for _ in range(2))
    assert np.array_equal(rollout(a, seed=5)[0], rollout(b, seed=5)[0])


def test_different_noise_seeds_differ_and_no_noise_ignores_the_seed():
    noisy = make_env(duration_s=0.3, position_noise=0.02, velocity_noise=0.1)
    o1, o2 = rollout(noisy, seed=1)[0], rollout(noisy, seed=2)[0]
    assert not np.allclose(o1[0], o2[0])  # the initial states already differ
    # the noise never touches the pelvis translations: forward speed is the target, height "feet just touching"
    quiet = make_env(duration_s=0.3)
    assert np.array_equal(rollout(quiet, seed=1)[0], rollout(quiet, seed=2)[0])


def test_random_swap_draws_the_stance_leg_from_the_seed():
    env = make_env(duration_s=0.1, random_swap=True)
    hips = {seed: env.reset(seed=seed)[0][85 + COORDINATES.index("hip_flexion_r")] for seed in range(12)}
    assert len({round(v, 9) for v in hips.values()}) == 2  # both legs drawn across seeds
    assert env.reset(seed=4)[0][88] == hips[4]


# ---------------------------------------------------------------------------------------------- observation
def test_observation_blocks_hold_what_the_docs_say():
    env = make_env(duration_s=1.0)
    env.reset(seed=0)
    for _ in range(12):  # 0.3 s into the walk
        obs, *_ = env.step(zero_action(env))
    w = env.unwrapped.walker
    h, d = w.h, w.data
    assert obs.shape == (OBS_DIM,) == (121,) and obs.dtype == np.float64
    assert sum(n for _, n in OBS_LAYOUT) == OBS_DIM
    assert env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs[0:18], w.sensors["length"][0])
    np.testing.assert_array_equal(obs[18:36], w.sensors["velocity"][0])
    np.testing.assert_array_equal(obs[36:54], w.sensors["force"][0])
    assert ((obs[0:18] > 0.3) & (obs[0:18] < 1.7)).all()  # fibre lengths within MuJoCo's muscle range
    assert ((obs[36:54] >= 0) & (obs[36:54] < 2)).all()  # muscles pull, never push
    np.testing.assert_array_equal(obs[54:72], w.excitation)
    quat = obs[72:76]
    assert np.linalg.norm(quat) == pytest.approx(1.0, abs=1e-12)
    tilt = d.qpos[h.tilt_q]
    assert 2 * math.atan2(quat[3], quat[0]) == pytest.approx(tilt, abs=1e-12) and quat[1] == quat[2] == 0
    np.testing.assert_array_equal(obs[76:79], [0.0, 0.0, d.qvel[h.tilt_v]])
    # feet relative to the pelvis COM, figure frame (x forward, y up, z right) = MuJoCo (x, z, −y)
    for k, body in enumerate(("calcn_l", "calcn_r")):
        rel = d.xipos[h.body[body]] - d.xipos[h.body["pelvis"]]
        np.testing.assert_allclose(obs[79 + 3 * k:82 + 3 * k], [rel[0], rel[2], -rel[1]], atol=1e-12)
    assert obs[81] < 0 < obs[84]  # left foot on the left (−z), right foot on the right
    assert obs[80] < -0.6 and obs[83] < -0.6  # both feet well below the pelvis
    coords = d.qpos[h.qpos_index].copy()
    assert coords[1] > 0.2  # the walker has moved forward ...
    coords[1] = 0.0  # ... and the observation hides it
    np.testing.assert_array_equal(obs[85:94], coords)
    np.testing.assert_array_equal(obs[94:103], d.qvel[h.qvel_index])
    np.testing.assert_array_equal(obs[103:121], d.act[:18])


def test_observation_is_a_fresh_array_every_step():
    env = make_env()
    obs0, _ = env.reset(seed=0)
    kept = obs0.copy()
    obs1, *_ = env.step(zero_action(env))
    assert np.array_equal(obs0, kept) and not np.array_equal(obs0, obs1)


def test_reset_state_is_the_walking_initial_state():
    env = make_env(target_speed=1.4)
    obs, info = env.reset(seed=0)
    w = env.unwrapped.walker
    state = w.h.figures["init_state_H0918Gait10ActA"]
    offsets = env.unwrapped.param_extra["init_offsets"]  # the parameter file's initial-pose offsets
    assert set(offsets) == set(COORDINATES) - {"pelvis_tx", "pelvis_ty"}
    for k, name in enumerate(COORDINATES):
        if name in offsets:
            assert obs[85 + k] == pytest.approx(state["values"][name] + offsets[name], abs=1e-12), name
    literal = make_env(params=None)  # no parameter file: the figures' pose exactly
    lobs, _ = literal.reset(seed=0)
    assert lobs[85 + 3] == state["values"]["hip_flexion_r"]
    override = make_env(init_offsets={"knee_angle_l": -0.1})  # the keyword replaces the file's offsets
    oobs, _ = override.reset(seed=0)
    assert oobs[85 + 7] == pytest.approx(state["values"]["knee_angle_l"] - 0.1, abs=1e-12)
    assert oobs[85 + 3] == state["values"]["hip_flexion_r"]
    assert obs[94 + 1] == 1.4  # forward speed = target speed
    np.testing.assert_allclose(obs[103:121], [state["activations"][m] for m in MUSCLES])
    assert w.h.lowest_contact_height(w.data) == pytest.approx(0.0, abs=1e-9)  # feet just touching
    raised = make_env(pelvis_height_offset=0.02)
    raised.reset(seed=0)
    rw = raised.unwrapped.walker
    assert rw.h.lowest_contact_height(rw.data) == pytest.approx(0.02, abs=1e-9)
    assert info["time"] == 0.0 and info["distance"] == 0.0


def test_swap_legs_mirrors_the_initial_state():
    normal, swapped = make_env(), make_env(swap_legs=True)
    o, s = normal.reset(seed=0)[0], swapped.reset(seed=0)[0]
    for side, other in (("_r", "_l"), ("_l", "_r")):
        for name in ("hip_flexion", "knee_angle", "ankle_angle"):
            assert s[85 + COORDINATES.index(name + side)] == o[85 + COORDINATES.index(name + other)]
    np.testing.assert_array_equal(s[103:112], o[112:121])


# ---------------------------------------------------------------------------------------------- reward
@pytest.mark.parametrize("mode", MODES)
def test_reward_is_the_sum_of_the_reported_terms(mode):
    env = make_env(mode, duration_s=0.5)
    action = np.full(env.action_space.shape, 0.3 if mode == "residual" else 0.1)
    _, rewards, infos, _, _ = rollout(env, action=action)
    for reward, info in zip(rewards, infos[1:], strict=True):
        terms = [info[f"reward/{t}"] for t in TERMS]
        assert reward == pytest.approx(sum(terms), abs=1e-12)
    assert infos[1]["reward/speed"] > 0 and all(info["reward/grf"] <= 0 for info in infos[1:])
    if mode == "residual":  # the action jumps from 0 to 0.3 in the first step, then holds
        assert infos[1]["reward/residual_change"] < 0 and infos[2]["reward/residual_change"] == 0
    else:
        assert all(info["reward/residual_change"] == 0 for info in infos[1:])


def test_reward_coefficients_are_configurable():
    base = rollout(make_env(duration_s=0.25))[2][1:]
    changed = rollout(make_env(duration_s=0.25, reward={"speed": 3.0, "pitch": 0.0, "joint_limit": 2.0}))[2][1:]
    for b, c in zip(base, changed, strict=True):
        assert c["reward/speed"] == pytest.approx(b["reward/speed"] * 3.0 / 10.0)
        assert c["reward/pitch"] == 0.0 and b["reward/pitch"] < 0
        assert c["reward/joint_limit"] == pytest.approx(b["reward/joint_limit"] * 2.0 / RewardWeights().joint_limit)
        assert c["reward/grf"] == b["reward/grf"]  # the physics is the same: only the weights differ


def test_unknown_reward_coefficient_is_a_value_error():
    with pytest.raises(ValueError, match="unknown reward coefficient.*velocity"):
        make_env(reward={"velocity": 1.0})


def test_residual_action_zero_is_the_reflex_controller():
    reflex, residual = make_env("reflex", record=True), make_env("residual", record=True)
    o_reflex, o_residual = rollout(reflex)[0], rollout(residual)[0]
    assert np.array_equal(o_reflex, o_residual)
    t_reflex, t_residual = reflex.trajectory(), residual.trajectory()
    for name in t_reflex.names:
        assert np.array_equal(t_reflex[name], t_residual[name]), name
    assert all((t_residual[f"residual.{s}"] == 0).all() for s in residual.unwrapped.residual_names)
    pushed = rollout(make_env("residual"), action=np.full(4, 0.8))[0]
    assert not np.allclose(pushed[-1], o_reflex[-1])  # a nonzero action does change the walk


# ---------------------------------------------------------------------------------------------- termination
def test_a_fall_terminates_with_a_stop_reason():
    env = make_env(duration_s=4.0)
    _, _, infos, terminated, truncated = rollout(env)
    assert terminated and not truncated
    info = infos[-1]
    assert info["stop_reason"].startswith("fell: ")
    w = env.unwrapped.walker
    assert w.fallen() and "error" not in info
    assert FALL_TIME_S - 0.5 < info["time"] < 4.0
    assert all("stop_reason" not in i for i in infos[:-1])


def test_nan_state_terminates_cleanly_with_an_error(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT into the working directory on a warning
    env = make_env()
    env.reset(seed=0)
    good, *_ = env.step(zero_action(env))
    env.unwrapped.walker.data.qvel[:] = np.nan
    obs, reward, terminated, truncated, info = env.step(zero_action(env))
    assert terminated and not truncated and reward == 0.0
    assert "unstable" in info["error"] and info["stop_reason"] == info["error"]
    assert np.array_equal(obs, good) and np.isfinite(obs).all()  # the last good observation
    assert all(info[f"reward/{t}"] == 0.0 for t in TERMS)
    obs, *_ = env.reset(seed=0)  # and the env is usable again
    assert np.isfinite(obs).all() and env.unwrapped.walker.error is None


def test_runaway_state_terminates_cleanly_with_an_error(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    env = make_env()
    env.reset(seed=0)
    env.unwrapped.walker.data.qvel[:] = 5e3  # finite but far beyond any walking speed
    obs, reward, terminated, _, info = env.step(zero_action(env))
    assert terminated and reward == 0.0 and "error" in info
    assert np.isfinite(obs).all()


def test_truncation_at_the_duration():
    env = make_env(duration_s=0.1)  # 4 env steps of 25 ms
    _, rewards, infos, terminated, truncated = rollout(env)
    assert truncated and not terminated and len(rewards) == 4
    assert infos[-1]["time"] == pytest.approx(0.1) and "stop_reason" not in infos[-1]


# ---------------------------------------------------------------------------------------------- pushes
def test_push_changes_the_trajectory_only_after_its_start():
    start = 0.3
    plain = make_env(duration_s=0.6, record=True)
    pushed = make_env(duration_s=0.6, record=True, pushes=[Push(250.0, start_s=start, duration_s=0.1)])
    rollout(plain)
    rollout(pushed)
    a, b = plain.trajectory(), pushed.trajectory()
    before = a.time < start - 1e-9
    at = np.isclose(a.time, start)
    after = a.time > start + 1e-9
    for name in a.names:
        assert np.array_equal(a[name][before], b[name][before]), name
        if name != "push_force":  # the row at the start is the state the push begins to act on
            assert np.array_equal(a[name][at], b[name][at]), name
    assert (b["push_force"][~before][:20] == 250.0).all()
    assert not np.allclose(a["pelvis_tx_u"][after], b["pelvis_tx_u"][after])
    assert b["com_vel_x"][-1] < a["com_vel_x"][-1]  # backward push, slower walker


def test_push_force_is_applied_exactly_during_the_pulse():
    push = Push(120.0, start_s=0.1, duration_s=0.05)
    env = make_env(duration_s=0.3, frame_skip=1, pushes=[push])
    env.reset(seed=0)
    w = env.unwrapped.walker
    on_steps = 0
    while True:
        t0 = w.time  # the force set for a control step acts on its physics steps
        _, _, terminated, truncated, _ = env.step(zero_action(env))
        expected = np.zeros_like(w.data.xfrc_applied)
        if 0.1 - 1e-9 <= t0 < 0.15 - 1e-9:
            expected[w.torso, 0] = -120.0
            on_steps += 1
        np.testing.assert_array_equal(w.data.xfrc_applied, expected)
        assert w.push_active == bool(expected.any())
        if terminated or truncated:
            break
    assert on_steps == 10  # 50 ms of 5 ms control steps


def test_periodic_pushes_repeat():
    env = make_env(duration_s=0.75, record=True, pushes=[Push(100.0, start_s=0.1, duration_s=0.05, period_s=0.2)])
    rollout(env)
    t = env.trajectory()
    on = t["push_force"] > 0
    starts = t.time[1:][on[1:] & ~on[:-1]]
    np.testing.assert_allclose(starts, [0.1, 0.3, 0.5, 0.7], atol=1e-9)
    assert on.sum() == 10 * 3 + 10  # three whole pulses of 10 steps and the fourth up to the end (0.7-0.75)


@given(start_steps=st.integers(0, 2000), length_steps=st.integers(1, 40), gap_steps=st.one_of(
    st.none(), st.integers(1, 200)))
def test_push_pulses_fall_on_whole_control_steps(start_steps, length_steps, gap_steps):
    """Oracle in integer control steps: a pulse starting at step s of length n is on at steps s..s+n−1."""
    dt = 0.005
    period = None if gap_steps is None else (length_steps + gap_steps) * dt
    push = Push(1.0, start_s=start_steps * dt, duration_s=length_steps * dt, period_s=period)
    for k in range(max(0, start_steps - 2), start_steps + 3 * (length_steps + (gap_steps or 0)) + 2):
        since = k - start_steps
        if period is None:
            expected = 0 <= since < length_steps
        else:
            expected = since >= 0 and since % (length_steps + gap_steps) < length_steps
        assert push.active(k * dt) == expected, k


def test_bad_push_values_are_value_errors():
    with pytest.raises(ValueError, match="non-negative"):
        Push(-10.0)
    with pytest.raises(ValueError, match="period"):
        Push(10.0, duration_s=0.1, period_s=0.1)
    with pytest.raises(ValueError, match="duration"):
        Push(10.0, duration_s=0.0)


# ---------------------------------------------------------------------------------------------- weakness
def test_weakness_scales_fmax_of_the_named_muscles_only():
    weak = make_env(weakness={"soleus_r": 0.83, "soleus_l": 0.83})
    nominal = make_env()
    w, n = weak.unwrapped.walker, nominal.unwrapped.walker
    scale = w.h.muscle_force_scale() / n.h.muscle_force_scale()
    expected = np.array([0.83 if m.startswith("soleus") else 1.0 for m in MUSCLES])
    np.testing.assert_allclose(scale, expected, rtol=1e-12)
    np.testing.assert_allclose(w.h.muscle_force_scale(), w.h.nominal_force * expected, rtol=1e-12)
    # same state, same activation: every soleus force (active + passive) is 83 %, every other muscle unchanged
    weak.reset(seed=0)
    nominal.reset(seed=0)
    ratio = w.data.actuator_force[:18] / n.data.actuator_force[:18]
    np.testing.assert_allclose(ratio, expected, rtol=1e-9)
    # the force sensor reads F / (current Fmax): equal at equal state
    np.testing.assert_allclose(w.sensors["force"][0], n.sensors["force"][0], rtol=1e-9)
    assert not np.allclose(rollout(weak)[0][-1], rollout(nominal)[0][-1])


def test_weakness_does_not_leak_into_other_envs():
    make_env(weakness={"vasti_r": 0.5})
    fresh = make_env()
    h = fresh.unwrapped.walker.h
    np.testing.assert_allclose(h.muscle_force_scale(), h.nominal_force, rtol=1e-12)
    assert h.model.actuator_gainprm[h.model.actuator("vasti_r").id, 2] == pytest.approx(
        h.nominal_force[MUSCLES.index("vasti_r")] * math.cos(h.muscles.pennation_angle[MUSCLES.index("vasti_r")]))


@settings(max_examples=50, deadline=None)
@given(vx=st.floats(-1, 3), target=st.floats(0.5, 1.5), k=st.floats(0.1, 100))
def test_speed_reward_is_the_papers_below_target_and_one_above(vx, target, k):
    assert speed_reward(vx, target) == (1.0 if vx >= target else pytest.approx(math.exp(-((vx - target) ** 2))))
    sharp = speed_reward(vx, target, k)
    assert sharp == (1.0 if vx >= target else pytest.approx(math.exp(-k * (vx - target) ** 2)))


def test_mean_speed_term_penalizes_the_windowed_mean_speed():
    """The training-only mean_speed term is −c |v̄ − v*| with v̄ the COM's displacement over the last window
    (or since the reset) divided by its duration; the oracle is the env's own `distance` in info."""
    c, window_s, target = 3.0, 0.5, 1.2
    env = make_env("reflex", reward={"mean_speed": c, "mean_speed_window_s": window_s}, target_speed=target,
                   duration_s=1.5)
    plain = make_env("reflex", target_speed=target, duration_s=1.5)
    _, info = env.reset(seed=3)
    plain.reset(seed=3)
    dt = env.unwrapped.step_dt
    window = round(window_s / dt)
    distances = [info["distance"]]
    for t in range(1, 60):
        _, reward, terminated, _, info = env.step(zero_action(env))
        _, plain_reward, _, _, plain_info = plain.step(zero_action(plain))
        distances.append(info["distance"])
        span = min(t, window)
        expected = -c * abs((distances[t] - distances[t - span]) / (span * dt) - target)
        assert info["reward/mean_speed"] == pytest.approx(expected, rel=1e-9, abs=1e-12)
        assert plain_info["reward/mean_speed"] == 0.0  # off by default (the paper's reward)
        assert reward - info["reward/mean_speed"] == pytest.approx(plain_reward, abs=1e-9)  # nothing else changes
        if terminated:
            break
    with pytest.raises(ValueError, match="mean_speed_window_s must be a positive time"):
        make_env("reflex", reward={"mean_speed": 1.0, "mean_speed_window_s": 0})
