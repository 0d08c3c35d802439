"""The MuJoCo model against the figures (envs/assets/h0918_figures.json; their sources in docs/MODEL.md)."""

import math

import mujoco
import numpy as np
import pytest

from reflexdsl.envs.model import load_body, tendon_strain

MUSCLES = load_body("H0918").muscle_names


def H0918():
    return load_body("H0918")


@pytest.fixture(scope="module")
def h():
    return H0918()


def _at_pose(h, **angles):
    d = mujoco.MjData(h.model)
    for name, value in angles.items():
        d.qpos[h.model.joint(name).qposadr[0]] = value
    mujoco.mj_forward(h.model, d)
    return d


def test_total_mass_matches_figures(h):
    assert h.total_mass == pytest.approx(74.5314, abs=1e-4)
    assert h.body_weight == pytest.approx(730.9, abs=0.05)


def test_segment_lengths(h):
    d = _at_pose(h)
    hip, knee, ankle = (d.xpos[h.model.body(n).id] for n in ("femur_r", "tibia_r", "calcn_r"))
    assert np.linalg.norm(knee - hip) == pytest.approx(0.396, abs=1e-9)
    assert np.linalg.norm(ankle - knee) == pytest.approx(0.43, abs=1e-9)


def test_standing_pose_foot_height(h):
    d = _at_pose(h)
    # figures: with all angles 0 the lowest sphere point is about 0.949 m below the pelvis origin
    assert -h.lowest_contact_height(d) == pytest.approx(0.949, abs=0.001)


def test_legs_are_mirror_images(h):
    d = _at_pose(h)
    r = d.xpos[h.model.body("calcn_r").id]
    l_ = d.xpos[h.model.body("calcn_l").id]
    assert r[0] == pytest.approx(l_[0]) and r[2] == pytest.approx(l_[2]) and r[1] == pytest.approx(-l_[1])


def _moment_arms(h, d):
    """Torque per newton of tension about each leg coordinate (= −dL/dq), by central differences."""
    m = h.model
    out = {}
    q0 = d.qpos.copy()
    for dof in ("hip_flexion_r", "knee_angle_r", "ankle_angle_r"):
        j = m.joint(dof).qposadr[0]
        lengths = []
        for dq in (1e-6, -1e-6):
            d.qpos[:] = q0
            d.qpos[j] += dq
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_tendon(m, d)
            lengths.append(d.ten_length[:9].copy())
        out[dof] = -(lengths[0] - lengths[1]) / 2e-6
    d.qpos[:] = q0
    return out


EXPECTED_SIGNS = {  # + = flexes the hip / extends the knee / dorsiflexes the ankle (the figures' signs)
    "hamstrings_r": {"hip_flexion_r": -1, "knee_angle_r": -1},
    "bifemsh_r": {"knee_angle_r": -1},
    "glut_max_r": {"hip_flexion_r": -1},
    "iliopsoas_r": {"hip_flexion_r": +1},
    "rect_fem_r": {"hip_flexion_r": +1, "knee_angle_r": +1},
    "vasti_r": {"knee_angle_r": +1},
    "gastroc_r": {"knee_angle_r": -1, "ankle_angle_r": -1},
    "soleus_r": {"ankle_angle_r": -1},
    "tib_ant_r": {"ankle_angle_r": +1},
}


@pytest.mark.parametrize("pose", [{}, {"hip_flexion_r": 0.5, "knee_angle_r": -0.8, "ankle_angle_r": 0.2},
                                  {"hip_flexion_r": -0.3, "knee_angle_r": -0.1, "ankle_angle_r": -0.4}])
def test_moment_arm_signs(h, pose):
    arms = _moment_arms(h, _at_pose(h, **pose))
    for k, muscle in enumerate(MUSCLES[:9]):
        for dof in ("hip_flexion_r", "knee_angle_r", "ankle_angle_r"):
            arm = arms[dof][k]
            expected = EXPECTED_SIGNS[muscle].get(dof, 0)
            if expected == 0:
                assert abs(arm) < 1e-9, (muscle, dof, arm)
            else:
                assert np.sign(arm) == expected and 0.01 < abs(arm) < 0.09, (muscle, dof, arm)


def test_normalized_fiber_length_plausible_at_neutral(h):
    d = _at_pose(h)
    lengths = h.rigid_fiber_length(d)
    assert np.all(lengths > 0.5) and np.all(lengths < 1.4), dict(zip(MUSCLES, lengths.round(2), strict=True))


def test_isometric_fiber_force_is_fmax_at_optimal_length(h):
    m = h.model
    for k in range(18):
        prm = m.actuator_gainprm[k, :9].copy()
        lr = m.actuator_lengthrange[k]
        l0 = (lr[1] - lr[0]) / (prm[1] - prm[0])
        mtu_at_lopt = lr[0] + (1.0 - prm[0]) * l0
        tendon_force = -mujoco.mju_muscleGain(mtu_at_lopt, 0.0, lr, 1.0, prm)
        fiber_force = tendon_force / math.cos(h.muscles.pennation_angle[k])
        assert fiber_force == pytest.approx(h.muscles.max_isometric_force[k], rel=1e-9)
        # and the length mapping: rigid tendon, constant pennation
        expected_mtu = h.muscles.tendon_slack_length[k] + h.muscles.optimal_fiber_length[k] * math.cos(
            h.muscles.pennation_angle[k])
        assert mtu_at_lopt == pytest.approx(expected_mtu, rel=1e-9)


# De Groote et al. 2016 (Ann Biomed Eng 44:2922), the analytic fit of Millard 2012's curves.
_B = [(0.8150671134243542, 1.055033428970575, 0.162384573599574, 0.063303448465465),
      (0.433004984392647, 0.716775413397760, -0.029947116970696, 0.200356847296188),
      (0.1, 1.0, 0.353553390593274, 0.0)]


def _dg_active(lm):
    return sum(b1 * math.exp(-0.5 * (lm - b2) ** 2 / (b3 + b4 * lm) ** 2) for b1, b2, b3, b4 in _B)


def _dg_passive(lm):
    return (math.exp(4.0 * (lm - 1.0) / 0.6) - 1.0) / (math.exp(4.0) - 1.0) if lm > 1 else 0.0


def _dg_velocity(v):
    x = -8.149 * v - 0.374
    return -0.318 * math.log(x + math.sqrt(x * x + 1.0)) + 0.886


def _unit_curves(h):
    prm = h.model.actuator_gainprm[0, :9].copy()
    prm[2] = 1.0
    lr = np.array([prm[0], prm[1]])
    prm_v = prm.copy()
    prm_v[6] = 1.0  # vmax = 1 L0/s, so velocities below are normalized by vmax

    def active(lm):
        return -mujoco.mju_muscleGain(lm, 0.0, lr, 1.0, prm)

    def passive(lm):
        return -mujoco.mju_muscleBias(lm, lr, 1.0, prm)

    def velocity(v):
        return -mujoco.mju_muscleGain(1.0, v, lr, 1.0, prm_v)

    return active, passive, velocity


@pytest.mark.parametrize("lm", [0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4])
def test_active_force_length_close_to_millard(h, lm):
    active, _, _ = _unit_curves(h)
    assert active(lm) == pytest.approx(_dg_active(lm), abs=0.07)


@pytest.mark.parametrize("lm", [0.9, 1.0, 1.1, 1.2, 1.3, 1.4])
def test_passive_force_length_close_to_millard(h, lm):
    _, passive, _ = _unit_curves(h)
    assert passive(lm) == pytest.approx(_dg_passive(lm), abs=0.035)


@pytest.mark.parametrize("v", [-1.0, -0.75, -0.5, -0.25, 0.0, 0.1])
def test_force_velocity_close_to_millard(h, v):
    _, _, velocity = _unit_curves(h)
    assert velocity(v) == pytest.approx(_dg_velocity(v), abs=0.1)


def test_eccentric_force_capped_like_millard(h):
    _, _, velocity = _unit_curves(h)
    assert velocity(1.0) == pytest.approx(1.4, abs=1e-9)  # Millard's max eccentric multiplier in the .osim


def test_tendon_strain_curve():
    assert tendon_strain(np.array([0.0]))[0] == pytest.approx(0.0014, abs=2e-4)
    assert tendon_strain(np.array([1.0]))[0] == pytest.approx(0.047, abs=1e-3)
    assert np.all(np.diff(tendon_strain(np.linspace(0, 1.5, 20))) > 0)


def test_soft_joint_limits(h):
    d = _at_pose(h)  # knee at 0 rad is 5° past its −5° limit
    tau = h.limit_torques(d)
    knee = math.radians(-5.0)
    assert tau[1] == pytest.approx(-114.592 * (0.0 - knee), rel=1e-6)
    assert tau[0] == pytest.approx(0.0) and tau[2] == pytest.approx(0.0)
    d = _at_pose(h, hip_flexion_r=-0.7, ankle_angle_r=0.6)
    tau = h.limit_torques(d)
    assert tau[0] == pytest.approx(500.0 * (math.radians(-30) + 0.7), rel=1e-6)
    assert tau[2] == pytest.approx(-500.0 * (0.6 - math.radians(25)), rel=1e-6)


def test_weakness_scales_fmax(h):
    before = h.muscle_force_scale().copy()
    scale = np.ones(18)
    scale[MUSCLES.index("soleus_r")] = 0.83
    h.set_strength(scale)
    try:
        after = h.muscle_force_scale()
        assert after[MUSCLES.index("soleus_r")] == pytest.approx(0.83 * before[MUSCLES.index("soleus_r")])
        assert after[MUSCLES.index("soleus_l")] == pytest.approx(before[MUSCLES.index("soleus_l")])
    finally:
        h.set_strength(np.ones(18))
