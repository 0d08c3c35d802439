"""`reflexdsl import-scone`: our own SCONE fixtures (written from the reference figures) translate into
topologies equivalent to the shipped ones; unsupported or broken input is reported, never dropped."""

from pathlib import Path

import numpy as np
import pytest

import reflexdsl
from reflexdsl.cli import main
from reflexdsl.lang.tools.scone import import_scone

FIXTURES = Path(__file__).parent / "fixtures"


def imported(name: str, topo_name: str):
    text = import_scone((FIXTURES / name).read_text(), name, name=topo_name)
    return reflexdsl.loads(text, f"<{name}>")


def random_sensors(rng, n):
    return {"length": rng.uniform(0.3, 1.7, (n, 18)), "velocity": rng.normal(size=(n, 18)),
            "force": rng.uniform(-0.2, 1.5, (n, 18)), "trunk_pitch": rng.normal(-0.1, 0.2, n),
            "trunk_pitch_rate": rng.normal(size=n), "dof_pos": rng.normal(-0.2, 0.4, (n, 6)),
            "dof_vel": rng.normal(0, 2, (n, 6))}


def test_gh2010_fixture_equals_shipped_topology(gh2010):
    ours = imported("gh2010m18.scone", "h0918_gh2010")
    shipped = gh2010
    assert reflexdsl.structure_hash(ours) == reflexdsl.structure_hash(shipped)
    a, b = reflexdsl.compile(ours, n_envs=4), reflexdsl.compile(shipped, n_envs=4)
    assert a.param_names == b.param_names
    np.testing.assert_array_equal(a.params, b.params)
    np.testing.assert_array_equal(a.param_std, b.param_std)
    rng = np.random.default_rng(3)
    for _ in range(20):
        s, ph = random_sensors(rng, 4), rng.integers(0, 5, (4, 2))
        np.testing.assert_array_equal(a.step(s, ph), b.step(s, ph))


def test_rs2_fixture_matches_shipped_parameters(rs2):
    """Same parameters, values, bounds and std; only the clipping differs (SCONE's default vs the paper's)."""
    ours = reflexdsl.compile(imported("rs2.scone", "h0918_rs2"))
    shipped = reflexdsl.compile(rs2)
    assert ours.param_names == shipped.param_names
    for attr in ("params", "param_lower", "param_upper", "param_std"):
        np.testing.assert_array_equal(getattr(ours, attr), getattr(shipped, attr))
    assert ours.param_index("S00011.hamstrings-pelvis_tilt.KP") == shipped.param_index("st.hamstrings<-trunk.KP")
    assert ours.params[ours.param_index("S00011.hamstrings-pelvis_tilt.KP")] == -1.3  # kp = -KP


SCONE_HEAD = "GaitStateController { symmetric = 1 ConditionalControllers { ConditionalController { states = "


@pytest.mark.parametrize("body, code, fragment", [
    ('"EarlyStance Stance" ReflexController { MuscleReflex { target = soleus KF = 1 } } } } }', "E801",
     "unknown state `Stance`"),
    ('"Swing" ReflexController { MuscleReflex { target = soleus delay = 0.02 KF = ~1 } } } } }', "E802",
     "without bounds"),
    ('"Swing" ReflexController { MuscleReflex { target = soleus delay = 0.02 KF = ~1<0,2] } } } } }', "E801",
     "brackets do not match"),
    ('"Swing" ReflexController { DofReflex { target = soleus source = ankle_angle KP = 1 } } } } }', "E802",
     "DofReflex on `ankle_angle`"),
    ('"Swing" ReflexController { BodyOrientationReflex { target = soleus } } } } }', "E802",
     "`BodyOrientationReflex` is not translated"),
    ('"Swing" ReflexController { MuscleReflex { target = soleus KS = 1 delay = 0.02 KF = 1 } } } } }', "E802",
     "setting `KS` is not translated"),
    ('"Swing" ReflexController { MuscleReflex { target = soleus KF = $g } } } } }', "E801", "$g is not defined"),
    ('"Swing" ReflexController { MuscleReflex { target = soleus KF = 1 }', "E801", "not closed"),
    ('"Swing" } } } << other.zml >>', "E802", "includes"),
])
def test_bad_scone_input(body, code, fragment):
    with pytest.raises(reflexdsl.ReflexError) as err:
        import_scone(SCONE_HEAD + body, "bad.scone")
    hit = [d for d in err.value.diagnostics if d.code == code and fragment in d.message]
    assert hit, err.value.render()
    assert hit[0].line == 1 and hit[0].file == "bad.scone"


def test_no_controller():
    with pytest.raises(reflexdsl.ReflexError, match="no GaitStateController"):
        import_scone("Model { file = x.hfd }", "m.scone")


def test_clipping_flags_and_comments():
    text = import_scone(
        '// header\n$d = 0.015\nGaitStateController { symmetric = 0 /* per leg */ ConditionalController {\n'
        ' states = "Swing Landing" ReflexController { MuscleReflex { target = soleus delay = $d # ok\n'
        ' KL = 1 allow_neg_L = 0 KV = 0.5 allow_neg_V = 1 KF = 2 } } } }', "c.scone", name="clip_test")
    assert "legs r l\n" in text
    assert "length(gain 1, clipped) velocity(gain 0.5, signed) force(gain 2) delay 15 ms" in text
    topo = reflexdsl.loads(text)
    assert topo.name == "clip_test" and topo.group("sw_la").phases == ["Swing", "Landing"]


def test_cli(tmp_path, capsys, rs2):
    out = tmp_path / "gh.reflex"
    assert main(["import-scone", str(FIXTURES / "gh2010m18.scone"), "--out", str(out), "--name", "gh"]) == 0
    assert reflexdsl.load(out).name == "gh"
    assert main(["import-scone", str(FIXTURES / "rs2.scone")]) == 0
    assert "topology rs2\n" in capsys.readouterr().out
    bad = tmp_path / "bad.scone"
    bad.write_text(SCONE_HEAD + '"Swing" ReflexController { Foo { } } } } }')
    assert main(["import-scone", str(bad)]) == 1
    assert "E802" in capsys.readouterr().err
    assert main(["import-scone", str(tmp_path / "missing.scone")]) == 1
