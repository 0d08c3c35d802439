"""The Gymnasium environment: API conformance, determinism, observation layout, reward, termination, and the
paper's perturbations (docs/ENV.md). Episodes are short; with the test parameter file the walker stays upright
for about 2 s."""

from __future__ import annotations

import math
import re
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st

from reflexdsl.envs import ENV_IDS
from reflexdsl.envs.env import MODES
from reflexdsl.envs.model import load_body
from reflexdsl.envs.reward import TERMS, RewardWeights, speed_reward
from reflexdsl.envs.walker import Push

BODY = load_body("H0918")

COORDINATES, MUSCLES = BODY.coordinates, BODY.muscle_names

OBS_BLOCKS, OBS_DIM = BODY.observation.blocks, BODY.observation.dim

REPO = Path(__file__).resolve().parents[2]
POSITION, VELOCITY, ACTIVATION = (OBS_BLOCKS[b] for b in ("dof_position", "dof_velocity", "activation"))


def coordinate(obs: np.ndarray, name: str) -> float:
    return obs[POSITION][COORDINATES.index(name)]


# The observation is unbounded by design (force and velocity sensors have no hard range); the checker warns.
UNBOUNDED_OBS_WARNINGS = ("observation space minimum value is -infinity", "observation space maximum value is infinity")


# ---------------------------------------------------------------------------------------------- API
@pytest.mark.parametrize("mode", MODES)
def test_check_env_passes_for_every_mode(mode, make_env):
    env = make_env(mode, duration_s=0.5)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    unexpected = [str(w.message) for w in caught if not any(s in str(w.message) for s in UNBOUNDED_OBS_WARNINGS)]
    assert unexpected == []


def test_action_spaces_per_mode(make_env):
    assert make_env("reflex").action_space.shape == (0,)
    residual = make_env("residual")
    assert residual.action_space.shape == (4,)  # h0918_rs2 declares four residual slots
    assert (residual.action_space.low == -1).all() and (residual.action_space.high == 1).all()
    direct = make_env("direct")
    assert direct.action_space.shape == (18,)
    assert (direct.action_space.low == 0).all() and (direct.action_space.high == 1).all()


@pytest.mark.parametrize("mode", MODES)
def test_registered_ids_build_the_same_env(mode, topology_path, params_path):
    env = gym.make(ENV_IDS[mode], topology=str(topology_path), params=str(params_path), duration_s=0.2)
    assert env.unwrapped.mode == mode
    obs, _ = env.reset(seed=0)
    assert obs.shape == (OBS_DIM,)
    env.close()


def test_the_registered_env_builds_with_its_defaults_from_any_directory(tmp_path):
    """The default topology is the shipped file (reflexdsl/resources.py), not a path relative to the repository:
    a fresh interpreter in an empty folder (nothing of the checkout on its path) builds and steps the env."""
    code = ("import gymnasium, numpy, reflexdsl.envs\n"
            "env = gymnasium.make('reflexdsl/H0918Residual-v0', duration_s=0.1)\n"
            "obs, _ = env.reset(seed=0)\n"
            "obs, *_ = env.step(numpy.zeros(env.action_space.shape))\n"
            "print(env.unwrapped.kernel.plan.name, env.action_space.shape, obs.shape)")
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["h0918_rs2", "(4,)", "(121,)"]


def test_bad_constructor_arguments_are_value_errors(make_env):
    with pytest.raises(ValueError, match="unknown mode 'walk'"):
        make_env("walk")
    with pytest.raises(ValueError, match="target speed"):
        make_env(target_speed=0.0)
    with pytest.raises(ValueError, match="render_mode"):
        make_env(render_mode="human")
    with pytest.raises(ValueError, match="unknown muscle 'soleus'"):
        make_env(weakness={"soleus": 0.8})  # the env wants full names; the CLI expands stems


def test_wrong_action_shape_is_a_value_error(make_env):
    env = make_env("residual")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="4 values"):
        env.step(np.zeros(3))
    env = make_env("direct")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="18 excitations"):
        env.step(np.zeros(17))


# ---------------------------------------------------------------------------------------------- determinism
def test_same_seed_gives_the_same_trajectory(make_env, rollout):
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


def test_a_fresh_env_with_the_same_seed_matches(make_env, rollout):
    a, b = (make_env(duration_s=0.3, position_noise=0.02) for _ in range(2))
    assert np.array_equal(rollout(a, seed=5)[0], rollout(b, seed=5)[0])


def test_different_noise_seeds_differ_and_no_noise_ignores_the_seed(make_env, rollout):
    noisy = make_env(duration_s=0.3, position_noise=0.02, velocity_noise=0.1)
    o1, o2 = rollout(noisy, seed=1)[0], rollout(noisy, seed=2)[0]
    assert not np.allclose(o1[0], o2[0])  # the initial states already differ
    # the noise never touches the pelvis translations: forward speed is the target, height "feet just touching"
    quiet = make_env(duration_s=0.3)
    assert np.array_equal(rollout(quiet, seed=1)[0], rollout(quiet, seed=2)[0])


def test_random_swap_draws_the_stance_leg_from_the_seed(make_env):
    env = make_env(duration_s=0.1, random_swap=True)
    hips = {seed: coordinate(env.reset(seed=seed)[0], "hip_flexion_r") for seed in range(12)}
    assert len({round(v, 9) for v in hips.values()}) == 2  # both legs drawn across seeds
    assert coordinate(env.reset(seed=4)[0], "hip_flexion_r") == hips[4]


# ---------------------------------------------------------------------------------------------- observation
def test_the_observation_layout_is_the_documented_one():
    """docs/ENV.md's table of slices, read independently of the code, is envs/observation.py's layout."""
    table = (REPO / "docs" / "ENV.md").read_text().split("## Observation", 1)[1].split("\n## ", 1)[0]
    documented = [slice(int(a), int(b)) for a, b in re.findall(r"^\| (\d+):(\d+) \|", table, flags=re.M)]
    assert documented == list(OBS_BLOCKS.values()) and documented[-1].stop == OBS_DIM == 121


def test_observation_blocks_hold_what_the_docs_say(make_env, zero_action):
    env = make_env(duration_s=1.0)
    env.reset(seed=0)
    for _ in range(12):  # 0.3 s into the walk
        obs, *_ = env.step(zero_action(env))
    w = env.unwrapped.walker
    h, d = w.h, w.data
    assert obs.shape == (OBS_DIM,) and obs.dtype == np.float64
    assert env.observation_space.contains(obs)
    block = {name: obs[where] for name, where in OBS_BLOCKS.items()}
    np.testing.assert_array_equal(block["fiber_length"], w.sensors["length"][0])
    np.testing.assert_array_equal(block["fiber_velocity"], w.sensors["velocity"][0])
    np.testing.assert_array_equal(block["muscle_force"], w.sensors["force"][0])
    assert ((block["fiber_length"] > 0.3) & (block["fiber_length"] < 1.7)).all()  # within MuJoCo's muscle range
    assert ((block["muscle_force"] >= 0) & (block["muscle_force"] < 2)).all()  # muscles pull, never push
    np.testing.assert_array_equal(block["excitation"], w.excitation)
    quat = block["torso_orientation_quat"]
    assert np.linalg.norm(quat) == pytest.approx(1.0, abs=1e-12)
    tilt = d.qpos[h.tilt_q]
    assert 2 * math.atan2(quat[3], quat[0]) == pytest.approx(tilt, abs=1e-12) and quat[1] == quat[2] == 0
    np.testing.assert_array_equal(block["torso_angular_velocity"], [0.0, 0.0, d.qvel[h.tilt_v]])
    # feet relative to the pelvis COM, figure frame (x forward, y up, z right) = MuJoCo (x, z, −y)
    feet = block["feet_relative_position"].reshape(2, 3)
    for k, body in enumerate(("calcn_l", "calcn_r")):
        rel = d.xipos[h.model.body(body).id] - d.xipos[h.body["pelvis"]]
        np.testing.assert_allclose(feet[k], [rel[0], rel[2], -rel[1]], atol=1e-12)
    assert feet[0, 2] < 0 < feet[1, 2]  # left foot on the left (−z), right foot on the right
    assert feet[0, 1] < -0.6 and feet[1, 1] < -0.6  # both feet well below the pelvis
    coords = d.qpos[h.qpos_index].copy()
    assert coords[1] > 0.2  # the walker has moved forward ...
    coords[1] = 0.0  # ... and the observation hides it
    np.testing.assert_array_equal(block["dof_position"], coords)
    np.testing.assert_array_equal(block["dof_velocity"], d.qvel[h.qvel_index])
    np.testing.assert_array_equal(block["activation"], d.act[:18])


def test_observation_is_a_fresh_array_every_step(make_env, zero_action):
    env = make_env()
    obs0, _ = env.reset(seed=0)
    kept = obs0.copy()
    obs1, *_ = env.step(zero_action(env))
    assert np.array_equal(obs0, kept) and not np.array_equal(obs0, obs1)


def test_reset_state_is_the_walking_initial_state(make_env):
    env = make_env(target_speed=1.4)
    obs, info = env.reset(seed=0)
    w = env.unwrapped.walker
    state = w.h.figures["init_state_H0918Gait10ActA"]
    offsets = env.unwrapped.param_extra["init_offsets"]  # the parameter file's initial-pose offsets
    assert set(offsets) == set(COORDINATES) - {"pelvis_tx", "pelvis_ty"}
    for k, name in enumerate(COORDINATES):
        if name in offsets:
            assert obs[POSITION][k] == pytest.approx(state["values"][name] + offsets[name], abs=1e-12), name
    literal = make_env(params=None)  # no parameter file: the figures' pose exactly
    lobs, _ = literal.reset(seed=0)
    assert coordinate(lobs, "hip_flexion_r") == state["values"]["hip_flexion_r"]
    override = make_env(init_offsets={"knee_angle_l": -0.1})  # the keyword replaces the file's offsets
    oobs, _ = override.reset(seed=0)
    assert coordinate(oobs, "knee_angle_l") == pytest.approx(state["values"]["knee_angle_l"] - 0.1, abs=1e-12)
    assert coordinate(oobs, "hip_flexion_r") == state["values"]["hip_flexion_r"]
    assert obs[VELOCITY][COORDINATES.index("pelvis_tx")] == 1.4  # forward speed = target speed
    np.testing.assert_allclose(obs[ACTIVATION], [state["activations"][m] for m in MUSCLES])
    assert w.h.lowest_contact_height(w.data) == pytest.approx(0.0, abs=1e-9)  # feet just touching
    raised = make_env(pelvis_height_offset=0.02)
    raised.reset(seed=0)
    rw = raised.unwrapped.walker
    assert rw.h.lowest_contact_height(rw.data) == pytest.approx(0.02, abs=1e-9)
    assert info["time"] == 0.0 and info["distance"] == 0.0


def test_swap_legs_mirrors_the_initial_state(make_env):
    normal, swapped = make_env(), make_env(swap_legs=True)
    o, s = normal.reset(seed=0)[0], swapped.reset(seed=0)[0]
    for side, other in (("_r", "_l"), ("_l", "_r")):
        for name in ("hip_flexion", "knee_angle", "ankle_angle"):
            assert coordinate(s, name + side) == coordinate(o, name + other)
    np.testing.assert_array_equal(s[ACTIVATION][:9], o[ACTIVATION][9:])  # right leg's muscles first


# ---------------------------------------------------------------------------------------------- reward
@pytest.mark.parametrize("mode", MODES)
def test_reward_is_the_papers_formula_recomputed_from_the_state(mode, make_env):
    """Oracle: docs/ENV.md's reward with its default coefficients, recomputed term by term from the observation
    and the walker's state after every step; the reward is the sum of the terms."""
    env = make_env(mode, duration_s=0.5)
    action = np.full(env.action_space.shape, 0.3 if mode == "residual" else 0.1)
    u = env.unwrapped
    w, kernel, target = u.walker, u.kernel, u.target_speed
    d_a = action.size or 18  # reflex mode has no action: the muscle count is over the 18 muscles
    delta_p = np.zeros(action.size if mode == "residual" else 0)  # δp = λ p0 ⊙ a, 0 before the first step
    obs, _ = env.reset(seed=0)
    steps = 0
    while True:
        before = obs
        obs, reward, terminated, truncated, info = env.step(action)
        block = {name: obs[where] for name, where in OBS_BLOCKS.items()}
        (fx_r, fy_r), (fx_l, fy_l) = w.foot_force
        load = (math.hypot(fx_r, fy_r) + math.hypot(fx_l, fy_l)) / w.h.body_weight
        quat = block["torso_orientation_quat"]
        pitch = 2 * math.atan2(quat[3], quat[0])
        vx, vy = w.com()[1]
        new_delta_p = kernel.residual_scale * np.asarray(kernel.residual_nominal) * action if delta_p.size else delta_p
        expected = {
            "speed": 10.0 * (1.0 if vx >= target else math.exp(-((vx - target) ** 2))),
            "grf": -0.07281 * max(0.0, load - 1.2),
            "excitation_change": -0.097 * np.sum((block["excitation"] - before[OBS_BLOCKS["excitation"]]) ** 2) / 18,
            "muscle_count": -1.57929 * np.count_nonzero(block["activation"] > 0.15) / d_a,
            "joint_limit": -0.1307 * np.mean(np.abs(w.h.limit_torques(w.data))),
            "pitch": -10.0 * (pitch + 0.105) ** 2,
            "pitch_rate": -0.5 * block["torso_angular_velocity"][2] ** 2,
            "vertical_com_velocity": -2.0 * vy**2,
            "residual_change": -5.0 * np.sum((new_delta_p - delta_p) ** 2) / 4,
        }
        delta_p = new_delta_p
        assert set(expected) == set(TERMS)
        for term, value in expected.items():
            assert info[f"reward/{term}"] == pytest.approx(value, rel=1e-9, abs=1e-12), (steps, term)
        assert reward == pytest.approx(sum(expected.values()), rel=1e-9, abs=1e-12)
        steps += 1
        if terminated or truncated:
            break
    assert steps == 20


def test_reward_coefficients_are_configurable(rollout, make_env):
    base = rollout(make_env(duration_s=0.25))[2][1:]
    changed = rollout(make_env(duration_s=0.25, reward={"speed": 3.0, "pitch": 0.0, "joint_limit": 2.0}))[2][1:]
    for b, c in zip(base, changed, strict=True):
        assert c["reward/speed"] == pytest.approx(b["reward/speed"] * 3.0 / 10.0)
        assert c["reward/pitch"] == 0.0 and b["reward/pitch"] < 0
        assert c["reward/joint_limit"] == pytest.approx(b["reward/joint_limit"] * 2.0 / RewardWeights().joint_limit)
        assert c["reward/grf"] == b["reward/grf"]  # the physics is the same: only the weights differ


def test_unknown_reward_coefficient_is_a_value_error(make_env):
    with pytest.raises(ValueError, match="unknown reward coefficient.*velocity"):
        make_env(reward={"velocity": 1.0})


def test_residual_action_zero_is_the_reflex_controller(make_env, rollout):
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
def test_a_fall_terminates_with_a_stop_reason(make_env, rollout, fall_time_s):
    env = make_env(duration_s=4.0)
    _, _, infos, terminated, truncated = rollout(env)
    assert terminated and not truncated
    info = infos[-1]
    assert info["stop_reason"].startswith("fell: ")
    w = env.unwrapped.walker
    assert w.fallen() and "error" not in info
    assert fall_time_s - 0.5 < info["time"] < 4.0
    assert all("stop_reason" not in i for i in infos[:-1])


def test_nan_state_terminates_cleanly_with_an_error(tmp_path, monkeypatch, make_env, zero_action):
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


def test_runaway_state_terminates_cleanly_with_an_error(tmp_path, monkeypatch, make_env, zero_action):
    monkeypatch.chdir(tmp_path)
    env = make_env()
    env.reset(seed=0)
    env.unwrapped.walker.data.qvel[:] = 5e3  # finite but far beyond any walking speed
    obs, reward, terminated, _, info = env.step(zero_action(env))
    assert terminated and reward == 0.0 and "error" in info
    assert np.isfinite(obs).all()


def test_truncation_at_the_duration(make_env, rollout):
    env = make_env(duration_s=0.1)  # 4 env steps of 25 ms
    _, rewards, infos, terminated, truncated = rollout(env)
    assert truncated and not terminated and len(rewards) == 4
    assert infos[-1]["time"] == pytest.approx(0.1) and "stop_reason" not in infos[-1]


# ---------------------------------------------------------------------------------------------- pushes
def test_push_changes_the_trajectory_only_after_its_start(make_env, rollout):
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


def test_push_force_is_applied_exactly_during_the_pulse(make_env, zero_action):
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


def test_periodic_pushes_repeat(make_env, rollout):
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
def test_weakness_scales_fmax_of_the_named_muscles_only(make_env, rollout):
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


def test_weakness_does_not_leak_into_other_envs(make_env):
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
    assert speed_reward(vx, target, k, two_sided=True) == pytest.approx(math.exp(-k * (vx - target) ** 2))


def test_two_sided_speed_term_is_a_training_option_that_charges_overshoot():
    assert RewardWeights().speed_two_sided == 0.0  # the paper's reward by default
    w = RewardWeights.from_mapping({"speed_sharpness": 4, "speed_two_sided": 1})
    assert w.speed_two_sided == 1.0 and speed_reward(1.3, 1.2, 4, True) == pytest.approx(math.exp(-0.04))
