"""Recording: one row per control step with the columns docs/TRAJECTORY.md lists, values that match the live
simulation, and exact (.npz) / 8-digit (.sto) round trips through reflexdsl.trajectory.Trajectory."""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from reflexdsl.envs.model import load_body
from reflexdsl.envs.recorder import Recorder
from reflexdsl.envs.walker import Push
from reflexdsl.trajectory import Trajectory

BODY = load_body("H0918")

COORDINATES, LEG_DOFS, MUSCLES = BODY.coordinates, BODY.leg_dofs, BODY.muscle_names

OBS_BLOCKS = BODY.observation.blocks

DOC = Path(__file__).resolve().parents[2] / "docs" / "TRAJECTORY.md"


def documented_columns(residual_names: tuple[str, ...]) -> set[str]:
    """Column names of the docs' table, with `<muscle>`, `<coordinate>`, `<dof>`, `<slot>` expanded."""
    text = DOC.read_text()
    table = text.split("## Columns", 1)[1].split("\n## ", 1)[0]
    names: set[str] = set()
    for line in table.splitlines():
        if not line.startswith("| `"):
            continue
        first_cell = line.split("|")[1]
        for token in re.findall(r"`([^`]+)`", first_cell):
            expansions = {"<muscle>": MUSCLES, "<coordinate>": COORDINATES, "<dof>": LEG_DOFS,
                          "<slot>": residual_names}
            for placeholder, values in expansions.items():
                if placeholder in token:
                    names.update(token.replace(placeholder, v) for v in values)
                    break
            else:
                names.add(token)
    return names


@pytest.fixture(scope="module")
def residual_run(make_env, rollout):
    """0.5 s in residual mode with a changing action, one control step per env step."""
    env = make_env("residual", duration_s=0.5, frame_skip=1, record=True)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.2, 1.2, (100, 4))  # beyond [-1, 1] on purpose: the env clips
    observations, _, infos, _, truncated = rollout(env, action=iter(actions).__next__)
    assert truncated
    return env, observations, infos, actions, env.trajectory({"name": "test_run"})


@pytest.mark.parametrize("mode", ["reflex", "residual", "direct"])
def test_columns_are_the_documented_ones(mode, make_env, rollout):
    env = make_env(mode, duration_s=0.05, record=True)
    rollout(env, action=np.full(env.action_space.shape, 0.1))
    traj = env.trajectory()
    slots = env.unwrapped.residual_names
    assert set(traj.names) | {"time"} == documented_columns(slots)
    assert len(traj.names) == 90 + len(slots)  # the count the docs give
    assert traj.names == Recorder(BODY, slots).names  # and the documented order
    assert len(traj) == 10 and np.allclose(traj.time, np.arange(10) * 0.005, atol=1e-12, rtol=0)
    assert traj.meta["mode"] == mode and traj.meta["body_weight_N"] == pytest.approx(730.90, abs=0.01)


def test_rows_match_the_live_simulation(residual_run):
    env, observations, infos, actions, traj = residual_run
    # row k is the state at t_k, i.e. what the observation after env step k − 1 shows
    for k in (1, 37, 99):
        obs = observations[k]
        coords = np.array([traj[c][k] for c in COORDINATES])
        assert coords[1] > 0  # the trajectory keeps the forward position the observation hides
        coords[1] = 0.0
        np.testing.assert_allclose(coords, obs[OBS_BLOCKS["dof_position"]], rtol=0, atol=1e-15)
        np.testing.assert_allclose([traj[f"{c}_u"][k] for c in COORDINATES], obs[OBS_BLOCKS["dof_velocity"]], rtol=0, atol=1e-15)
        np.testing.assert_allclose([traj[f"{m}.activation"][k] for m in MUSCLES], obs[OBS_BLOCKS["activation"]], rtol=0, atol=1e-15)
        assert traj["com_vel_x"][k] == pytest.approx(infos[k]["speed"], abs=1e-15)
        assert traj["com_pos_y"][k] == pytest.approx(infos[k]["com_height"], abs=1e-15)
        # info["phase"] is the walker's phase after the step: the one decided at the start of that step
        assert (traj["phase_r"][k - 1], traj["phase_l"][k - 1]) == infos[k]["phase"]
    # excitations of row k are those sent in step k, which the next observation reports
    for k in (0, 50, 99):
        np.testing.assert_array_equal([traj[f"{m}.excitation"][k] for m in MUSCLES], observations[k + 1][OBS_BLOCKS["excitation"]])
    # the residual columns hold the clipped action of each step
    np.testing.assert_array_equal(np.stack([traj[f"residual.a{i}"] for i in range(1, 5)], axis=1),
                                  np.clip(actions, -1, 1))


def test_muscle_forces_are_tendon_forces_in_newtons(residual_run):
    env, observations, _, _, traj = residual_run
    h = env.unwrapped.walker.h
    fmax = h.muscle_force_scale()
    for k in (1, 60):
        force = np.array([traj[f"{m}.force"][k] for m in MUSCLES])
        assert (force >= 0).all()
        np.testing.assert_allclose(force / fmax, observations[k][36:54], rtol=1e-12)  # the obs' F/Fmax


def test_grf_balances_momentum(residual_run):
    """∫(GRF_y − body weight) dt = m Δv_com,y: the recorded forces are the ones that moved the body."""
    env, _, _, _, traj = residual_run
    h = env.unwrapped.walker.h
    dt = traj.meta["control_dt"]
    fy = traj["grf_r_y"] + traj["grf_l_y"]
    impulse = float(np.sum(fy[:-1] - h.body_weight) * dt)
    momentum = h.total_mass * (traj["com_vel_y"][-1] - traj["com_vel_y"][0])
    assert abs(impulse - momentum) < 0.03 * h.body_weight * (traj.time[-1] - traj.time[0])
    assert (traj["grf_r_y"] >= 0).all() and (traj["grf_l_y"] >= 0).all()
    assert fy[20:].mean() > 0.5 * h.body_weight  # the walker stands on the ground


def test_phases_are_gait_phase_codes(residual_run):
    *_, traj = residual_run
    for leg in ("phase_r", "phase_l"):
        assert set(np.unique(traj[leg])) <= {0.0, 1.0, 2.0, 3.0, 4.0}
    assert traj["phase_l"][0] in (3.0, 4.0)  # the initial state swings the left leg


def test_push_force_column_follows_the_pulse(make_env, rollout):
    env = make_env(duration_s=0.4, record=True, pushes=[Push(80.0, start_s=0.2, duration_s=0.1)])
    rollout(env)
    traj = env.trajectory()
    on = (traj.time >= 0.2 - 1e-9) & (traj.time < 0.3 - 1e-9)
    assert (traj["push_force"][on] == 80.0).all() and (traj["push_force"][~on] == 0.0).all() and on.sum() == 20


def test_limit_torque_sign_is_the_coordinates(make_env):
    env = make_env(duration_s=0.05, record=True)
    env.reset(seed=0)
    w = env.unwrapped.walker
    # push the right knee past its soft extension limit (−5°) and the left hip past its flexion limit (120°)
    w.data.qpos[w.h.qpos_index[COORDINATES.index("knee_angle_r")]] = 0.0
    w.data.qpos[w.h.qpos_index[COORDINATES.index("hip_flexion_l")]] = np.radians(125)
    w.data.qvel[:] = 0.0
    mujoco.mj_forward(w.model, w.data)
    w.recorder.record(w, None)
    row = w.recorder.trajectory()
    assert row["limit_torque.knee_angle_r"][-1] < 0  # pushes the knee back toward flexion (−)
    assert row["limit_torque.hip_flexion_l"][-1] < 0  # pushes the hip back toward extension
    assert row["limit_torque.ankle_angle_r"][-1] == 0.0


def test_reset_clears_the_recording(make_env, rollout, zero_action):
    env = make_env(duration_s=0.1, record=True)
    rollout(env)
    assert len(env.trajectory()) == 20
    env.reset(seed=0)
    assert len(env.trajectory()) == 0
    env.step(zero_action(env))
    assert len(env.trajectory()) == 5


def test_trajectory_needs_record_true(make_env):
    env = make_env()
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match="record=True"):
        env.trajectory()


# ---------------------------------------------------------------------------------------------- files
def test_npz_round_trip_is_exact(residual_run, tmp_path):
    *_, traj = residual_run
    path = traj.save(tmp_path / "run.npz")
    back = Trajectory.load(path)
    assert back.names == traj.names
    np.testing.assert_array_equal(back.time, traj.time)
    for name in traj.names:
        np.testing.assert_array_equal(back[name], traj[name], err_msg=name)
    assert {k: back.meta[k] for k in traj.meta} == traj.meta
    assert back.meta["source"] == str(path)
    with np.load(path, allow_pickle=False) as z:  # the documented arrays
        assert set(z.files) == {"time", "column_names", "data", "meta_keys", "meta_values"}
        assert z["data"].shape == (len(traj), len(traj.names)) and z["data"].dtype == np.float64


def test_sto_round_trip_keeps_eight_digits(residual_run, tmp_path):
    *_, traj = residual_run
    path = traj.save(tmp_path / "run.sto")
    back = Trajectory.load(path)
    assert back.names == traj.names
    np.testing.assert_allclose(back.time, traj.time, rtol=1e-8, atol=1e-12)
    for name in traj.names:
        scale = max(1.0, float(np.abs(traj[name]).max()))
        np.testing.assert_allclose(back[name], traj[name], rtol=1e-7, atol=1e-7 * scale, err_msg=name)
    assert back.meta["name"] == "test_run" and back.meta["mode"] == "residual"
    assert back.meta["body_weight_N"] == pytest.approx(traj.meta["body_weight_N"])
    head, _, body = path.read_text().partition("endheader\n")
    lines = head.splitlines()
    assert lines[:5] == ["test_run", "version=1", f"nRows={len(traj)}", f"nColumns={len(traj.names) + 1}",
                         "inDegrees=no"]
    header = body.splitlines()[0].split("\t")
    assert header[:4] == ["time", "pelvis_tilt", "pelvis_tx", "pelvis_ty"] and len(header) == len(traj.names) + 1
    assert len(body.splitlines()) == len(traj) + 1


def test_sto_in_degrees_is_converted_on_load(residual_run, tmp_path):
    *_, traj = residual_run
    text = traj.to_sto().replace("inDegrees=no", "inDegrees=yes")
    head, _, body = text.partition("endheader\n")
    names = body.splitlines()[0].split("\t")
    rows = np.loadtxt(body.splitlines()[1:], delimiter="\t", ndmin=2)
    for i, name in enumerate(names):
        if name in COORDINATES and name not in ("pelvis_tx", "pelvis_ty"):
            rows[:, i] = np.degrees(rows[:, i])
    path = tmp_path / "deg.mot"
    path.write_text(head + "endheader\n" + "\t".join(names) + "\n"
                    + "\n".join("\t".join(f"{v:.10g}" for v in r) for r in rows) + "\n")
    back = Trajectory.load(path)
    np.testing.assert_allclose(back["knee_angle_r"], traj["knee_angle_r"], rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(back["pelvis_tx"], traj["pelvis_tx"], rtol=1e-7, atol=1e-9)


def test_a_broken_trajectory_file_is_a_user_error(tmp_path):
    from reflexdsl.errors import UserError

    bad = tmp_path / "bad.sto"
    bad.write_text("name\nversion=1\n")
    with pytest.raises(UserError, match="endheader") as info:
        Trajectory.load(bad)
    assert info.value.exit_code == 1
