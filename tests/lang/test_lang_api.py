"""The public API other parts rely on: names, orders, parameter access, delays, reset, clamp."""

import numpy as np
import pytest

import reflexdsl

PER_LEG = ("hamstrings", "bifemsh", "glut_max", "iliopsoas", "rect_fem", "vasti", "gastroc", "soleus", "tib_ant")


def zeros(n_envs=1):
    return {"length": np.full((n_envs, 18), 0.5), "velocity": np.zeros((n_envs, 18)), "force": np.zeros((n_envs, 18)),
            "trunk_pitch": np.full(n_envs, -0.105), "trunk_pitch_rate": np.zeros(n_envs),
            "dof_pos": np.zeros((n_envs, 6)), "dof_vel": np.zeros((n_envs, 6))}


def test_names_and_orders(rs2):
    k = reflexdsl.compile(rs2)
    assert k.muscles == tuple(f"{m}_r" for m in PER_LEG) + tuple(f"{m}_l" for m in PER_LEG)
    assert k.dofs == ("hip_flexion_r", "knee_angle_r", "ankle_angle_r", "hip_flexion_l", "knee_angle_l",
                      "ankle_angle_l")
    assert (k.n_envs, k.dt) == (1, 0.005)
    assert rs2.name == "h0918_rs2" and len(reflexdsl.structure_hash(rs2)) == 64
    assert k.residual_names == ("a1", "a2", "a3", "a4")
    assert k.residual_params == ("sw.hamstrings.KL", "st.iliopsoas.L0", "all.soleus.KF", "st.vasti.KF")
    np.testing.assert_array_equal(k.residual_nominal, [0.2, 0.9, 1.0, 0.8])
    assert k.residual_scale == 0.5
    assert len(k.param_names) == len(set(k.param_names)) == k.params.shape[0]
    assert k.param_lower.shape == k.param_upper.shape == k.param_std.shape == k.params.shape
    assert np.all(k.param_lower <= k.params) and np.all(k.params <= k.param_upper)


@pytest.mark.parametrize("label, canonical", [
    ("S11100.hamstrings.KL", "sw.hamstrings.KL"), ("S00011.iliopsoas.L0", "st.iliopsoas.L0"),
    ("S11111.soleus.KF", "all.soleus.KF"), ("S00011.vasti.KF", "st.vasti.KF"),
    ("sw.hamstrings.length.gain", "sw.hamstrings.KL"), ("all.tib_ant-soleus.KF", "all.tib_ant<-soleus.KF"),
    ("S11111.tib_ant-soleus.KF", "all.tib_ant<-soleus.KF"), ("S00011.hamstrings-pelvis_tilt.KV", "st.hamstrings<-trunk.KD"),
    ("stance_load_threshold", "gait.stance_load_threshold"),
])
def test_param_index_aliases(rs2, label, canonical):
    k = reflexdsl.compile(rs2)
    assert k.param_index(label) == k.param_index(canonical) == k.param_names.index(canonical)


def test_param_index_unknown_name_hints(rs2):
    k = reflexdsl.compile(rs2)
    with pytest.raises(KeyError, match="did you mean `sw.hamstrings.KL`"):
        k.param_index("sw.hamstring.KL")


def test_params_assignment_updates_gains_without_recompile(rs2):
    k = reflexdsl.compile(rs2)
    s, ph = zeros(), np.array([[0, 0]])
    s["force"][:, k.muscles.index("soleus_r")] = 0.5
    before = k.step(s, ph)[0, k.muscles.index("soleus_r")]
    p = k.params.copy()
    p[k.param_index("S11111.soleus.KF")] = 0.1
    k.params = p
    after = k.step(s, ph)[0, k.muscles.index("soleus_r")]
    assert before == pytest.approx(0.5 * 1.0) and after == pytest.approx(0.5 * 0.1)
    with pytest.raises(ValueError):
        k.params[0] = 1.0  # read-only view: assign a whole vector
    with pytest.raises(ValueError, match="shape"):
        k.params = np.zeros(3)


def test_gait_follows_params(rs2):
    k = reflexdsl.compile(rs2)
    assert k.gait == {"stance_load_threshold": 0.3, "swing_load_threshold": 0.3, "late_stance_threshold": 0.0,
                      "liftoff_threshold": -1.0, "landing_threshold": 0.0}
    k.set_param("stance_load_threshold", 0.2)
    assert k.gait["stance_load_threshold"] == k.gait["swing_load_threshold"] == 0.2


def test_delay_reads_round_delay_over_dt_steps_back(rs2):
    """soleus force feedback has a 35 ms delay = 7 steps: an impulse shows up exactly 7 steps later."""
    k = reflexdsl.compile(rs2)
    j = k.muscles.index("soleus_r")
    out = []
    for t in range(12):
        s = zeros()
        s["force"][:, j] = 0.8 if t == 2 else 0.0
        out.append(k.step(s, np.array([[0, 0]]))[0, j])
    hit = [t for t, v in enumerate(out) if v > 0.5]
    assert hit == [9]


def test_reset_fills_history_with_first_sample(rs2):
    k = reflexdsl.compile(rs2, n_envs=2)
    j = k.muscles.index("soleus_r")
    s = zeros(2)
    s["force"][:, j] = 0.7
    u = k.step(s, np.zeros((2, 2), dtype=int))
    assert u[:, j] == pytest.approx([0.7, 0.7])  # older reads return the oldest pushed value
    s["force"][:, j] = 0.0
    for _ in range(3):
        k.step(s, np.zeros((2, 2), dtype=int))
    k.reset(np.array([True, False]))
    s["force"][:, j] = 0.4
    u = k.step(s, np.zeros((2, 2), dtype=int))
    assert u[0, j] == pytest.approx(0.4) and u[1, j] == pytest.approx(0.7)  # env 1 still reads 7 steps back


def test_output_is_clamped_and_buffer_reused(rs2):
    k = reflexdsl.compile(rs2)
    s = zeros()
    s["force"][:] = 50.0
    u = k.step(s, np.array([[1, 3]]))
    assert u.shape == (1, 18) and u.min() >= 0.01 and u.max() <= 1.0
    u2 = k.step(zeros(), np.array([[1, 3]]))
    assert u2 is u  # documented: the returned array is reused by the next step


def test_bad_phase_and_residual_shapes(rs2):
    k = reflexdsl.compile(rs2)
    with pytest.raises(ValueError, match="phase values"):
        k.step(zeros(), np.array([[0, 5]]))
    with pytest.raises(ValueError, match="residual must have shape"):
        k.step(zeros(), np.array([[0, 0]]), residual=np.zeros((1, 3)))


def test_compile_residual_override(rs2):
    k = reflexdsl.compile(rs2, residual=["S11111.soleus.KF", "st.glut_max<-trunk.KP"])
    assert k.residual_names == ("a1", "a2")
    assert k.residual_params == ("all.soleus.KF", "st.glut_max<-trunk.KP")
    with pytest.raises(reflexdsl.ReflexError) as err:
        reflexdsl.compile(rs2, residual=["sw.soleus.KF"])
    assert err.value.diagnostics[0].code == "E501"
    with pytest.raises(reflexdsl.ReflexError) as err:
        reflexdsl.compile(rs2, residual=["st.glut_max<-trunk.P0"])
    assert err.value.diagnostics[0].code == "E503"
