"""Bodies as data: every registered body description loads and drives the walker; no body's names, counts or
indices are written anywhere outside its description (envs/assets/NAME.body.toml and the files it names)."""

from __future__ import annotations

import io
import tokenize
from pathlib import Path

import numpy as np
import pytest

from reflexdsl.bodyfile import BODIES_DIR, load_body_description, read_body_file, registered_bodies
from reflexdsl.errors import UserError

REPO = Path(__file__).resolve().parents[1]
# code that must not know which body it drives
BODY_FREE = [REPO / "envs", REPO / "agents", REPO / "reflexdsl"]
# the two homes of body knowledge: the description format and the shipped-file defaults; and the trajectory
# format's column vocabulary (OpenSim's gait coordinate names, docs/TRAJECTORY.md), which the gait analysis reads
# and every body's recorder writes under its joints' names
ALLOWED = {REPO / "reflexdsl" / "bodyfile.py", REPO / "reflexdsl" / "resources.py", REPO / "reflexdsl" / "trajectory.py",
           REPO / "reflexdsl" / "protocol" / "cache.py", *(REPO / "reflexdsl" / "analysis").glob("*.py")}
# a body's identifiers: its names for things (H0918's from its description and figures)
BODY_WORDS = ("h0918", "InitStateH0918", "init_state_H0918", "calcn", "glut_max", "tib_ant", "rect_fem",
              "myolegs", "glutmax", "tibant", "pelvis_tilt", "pelvis_tx", "pelvis_ty", "hip_flexion", "knee_angle",
              "ankle_angle", "r_heel", "r_toe", "l_heel", "l_toe")
# a body's muscle names as string literals (a table keyed by them, as the diagram's labels once were)
MUSCLE_STRINGS = tuple(f"{q}{m}{q}" for m in ("glut_max", "tib_ant", "rect_fem", "glutmax", "tibant", "rectfem",
                                              "hamstrings", "iliopsoas", "bifemsh") for q in "\"'")
# counts of a body: its muscles (18, 22), coordinates (9) in arrays and slices, the observation's size (121)
BODY_COUNTS = ("18", "22", "121")


def _python_files():
    for root in BODY_FREE:
        for path in sorted(root.rglob("*.py")):
            if path not in ALLOWED and "topologies" not in path.parts:
                yield path


def _offences(path: Path) -> list[str]:
    found = []
    tokens = list(tokenize.generate_tokens(io.StringIO(path.read_text()).readline))
    for k, tok in enumerate(tokens):
        line = f"{path.relative_to(REPO)}:{tok.start[0]}"
        if tok.type == tokenize.NAME and any(w.lower() in tok.string.lower() for w in BODY_WORDS):
            found.append(f"{line}: name {tok.string}")
        elif tok.type == tokenize.STRING:
            text = tok.string
            prev = tokens[k - 1] if k else None
            docstring = prev is not None and prev.type in (tokenize.INDENT, tokenize.NEWLINE, tokenize.NL, tokenize.DEDENT)
            # help texts and docstrings may show examples with the shipped topologies (`topologies/h0918_rs2...`)
            cleaned = text.replace("h0918_rs2", "").replace("h0918_gh2010", "").replace("residual_h0918", "")
            if not docstring and any(w in cleaned for w in ("h0918.xml", "init_state_H0918", "\"H0918\"", "'H0918'",
                                                            "calcn_", "\"torso\"", "'torso'", "pelvis_tx",
                                                            *MUSCLE_STRINGS)):
                found.append(f"{line}: string {text[:60]}")
        elif tok.type == tokenize.NUMBER and tok.string in BODY_COUNTS and path.parts[-2] in ("envs", "agents"):
            found.append(f"{line}: count {tok.string}")
    return found


def test_no_body_is_written_outside_its_description():
    offences = [o for path in _python_files() for o in _offences(path)]
    assert not offences, "\n".join(offences)


def test_the_lint_catches_a_hard_coded_body(tmp_path):
    sample = tmp_path / "walker.py"
    sample.write_text('import numpy as np\nx = np.zeros(18)\nh = model.body("calcn_r")\n')
    sample.rename(tmp_path / "envs_walker.py")
    fake = tmp_path / "envs" / "w.py"
    fake.parent.mkdir()
    fake.write_text('import numpy as np\nx = np.zeros(18)\nh = model.body("calcn_r")\nH0918 = 1\n')
    global REPO
    saved, REPO = REPO, tmp_path
    try:
        assert len(_offences(fake)) == 3
    finally:
        REPO = saved


@pytest.mark.parametrize("name", sorted(registered_bodies()))
def test_every_registered_body_loads_and_walks_a_control_step(name):
    from reflexdsl.envs.model import load_body
    from reflexdsl.envs.walker import InitialState, Walker

    body = load_body(name)
    desc = body.description
    assert body.muscle_names == desc.muscle_names() and body.n_muscles == len(desc.muscles) * 2
    assert body.observation.dim == 4 * body.n_muscles + 13 + 2 * len(body.coordinates) + body.n_muscles
    walker = Walker(None, model=body)
    walker.reset(InitialState(position_noise=0.01, velocity_noise=0.05), 1.2, np.random.default_rng(0))
    assert walker.h.lowest_contact_height(walker.data) == pytest.approx(0.0, abs=1e-9)  # feet just touching
    assert walker.control_step(excitation=np.full(body.n_muscles, 0.05))
    assert np.isfinite(walker.sensors["length"]).all() and np.isfinite(walker.foot_force).all()


def test_a_body_description_is_checked_field_by_field(tmp_path):
    good = (registered_bodies()["H0918"]).read_text()
    cases = {
        "format = \"reflexdsl-body 1\"": ("format = \"reflexdsl-body 9\"", "not a body description"),
        "leg_length_m = 0.826": ("leg_length_m = \"0.826\"", "leg_length_m: Input should be a valid number"),
        "legs = [\"r\", \"l\"]": ("legs = [\"r\", \"r\"]", "legs must be two different suffixes"),
        "kind = \"hill\"": ("kind = \"rubber\"", "muscle_sensors.kind"),
    }
    for old, (new, message) in cases.items():
        path = tmp_path / "x.body.toml"
        path.write_text(good.replace(old, new, 1))
        with pytest.raises(UserError, match=message):
            read_body_file(path)
    path.write_text("not = [toml")
    with pytest.raises(UserError, match="not a TOML body description"):
        read_body_file(path)
    with pytest.raises(UserError, match="unknown body 'H0919'"):
        load_body_description("H0919")


@pytest.mark.parametrize("diagram, message", [
    ("labels = { biceps = \"BIC\" }", "diagram.labels names biceps, not among the muscles"),
    ("positions = { soleus = [0.7, 1.5] }", "soleus: a place is \\(x, y\\) with both in \\[0, 1\\], got \\(0.7, 1.5\\)"),
    ("positions = { soleus = [0.7] }", "diagram.positions.soleus"),
])
def test_a_body_diagram_is_checked(tmp_path, diagram, message):
    good = registered_bodies()["H0918"].read_text().split("[diagram]")[0]
    path = tmp_path / "x.body.toml"
    path.write_text(good + "[diagram]\n" + diagram + "\n")
    with pytest.raises(UserError, match=message):
        read_body_file(path)


def test_the_diagram_draws_each_body_by_its_description(tmp_path, monkeypatch):
    """`render` takes a muscle's label and place from the body's [diagram]; a body without one draws every muscle
    by its stem on a circle."""
    import reflexdsl
    from reflexdsl.lang.tools import render as rendering

    for name, label in (("h0918_rs2", "SOL"), ("myolegs22_rs2", "FDL")):
        g, leg = rendering._prepare(reflexdsl.load(REPO / "topologies" / f"{name}.reflex"), None, None)
        assert label in g.graph["labels"].values()
        positions = rendering._positions(g, leg)
        assert all(0 <= x <= 1 and 0 <= y <= 1 for x, y in positions.values()) and len(set(positions.values())) == len(positions)
    text = (REPO / "topologies" / "h0918_rs2.reflex").read_text()
    plain = registered_bodies()["H0918"].read_text().split("[diagram]")[0]
    (tmp_path / "plain.body.toml").write_text(plain.replace('mjcf = "h0918.xml"', f'mjcf = "{BODIES_DIR / "h0918.xml"}"')
                                             .replace("h0918_figures.json", str(BODIES_DIR / "h0918_figures.json")))
    (tmp_path / "t.reflex").write_text(text.replace("\nmodel H0918\n", "\nmodel \"plain.body.toml\"\n", 1))
    g, leg = rendering._prepare(reflexdsl.load(tmp_path / "t.reflex"), None, None)
    assert g.graph["labels"] == {} and g.graph["places"] == {}
    assert rendering._positions(g, leg)["soleus_r"] != (0.70, 0.09)  # the circle
    from reflexdsl.cli import main

    assert main(["render", str(tmp_path / "t.reflex"), "--out", str(tmp_path / "t.png"),
                 "--engine", "matplotlib"]) == 0


def test_a_description_naming_what_the_model_lacks_is_refused(tmp_path):
    from reflexdsl.envs.model import BodyError, load_body

    source = registered_bodies()["H0918"]
    text = source.read_text().replace('trunk = "torso"', 'trunk = "thorax"')
    path = source.parent / "tmp_thorax.body.toml"  # beside the MJCF it names
    try:
        path.write_text(text)
        with pytest.raises(BodyError, match="the model has no body 'thorax'"):
            load_body(path)
    finally:
        path.unlink()


def _rs2_on(model_line: str) -> str:
    text = (REPO / "topologies" / "myolegs22_rs2.reflex").read_text()
    return text.replace("model myolegs22", model_line, 1)


def test_a_topology_names_its_own_body_by_path(tmp_path):
    """`model "PATH"` (relative to the topology file): checked, compiled, and the walker runs that body."""
    import reflexdsl
    from reflexdsl.envs.model import body_of

    own = tmp_path / "bodies" / "my_leg.body.toml"
    own.parent.mkdir()
    source = registered_bodies()["myolegs22"].read_text().replace('name = "myolegs22"', 'name = "my_leg"')
    own.write_text(source)
    topology = tmp_path / "my_leg_rs2.reflex"
    topology.write_text(_rs2_on('model "bodies/my_leg.body.toml"'))
    topo = reflexdsl.load(topology)
    assert topo.model == "bodies/my_leg.body.toml" and topo.model_is_file
    kernel = reflexdsl.compile(topo)
    assert kernel.model == str(own) and body_of(kernel).name == "my_leg"
    from reflexdsl.lang.tools.fmt import format_text

    assert 'model "bodies/my_leg.body.toml"' in format_text(topology.read_text(), str(topology))


def test_a_bad_model_file_is_e207_and_a_muscle_it_lacks_w605(tmp_path, capsys):
    from reflexdsl.cli import main

    missing = tmp_path / "missing.reflex"
    missing.write_text(_rs2_on('model "nowhere.body.toml"'))
    assert main(["check", str(missing)]) == 1
    err = capsys.readouterr()
    assert "E207" in err.out + err.err and "no such body description" in err.out + err.err
    lacking = tmp_path / "lacking.reflex"
    lacking.write_text(_rs2_on("model H0918"))  # myolegs22's muscles on H0918: edl is not H0918's
    main(["check", str(lacking)])
    err = capsys.readouterr()
    assert "W605" in err.out + err.err and "model H0918 has no muscle `edl`" in err.out + err.err


def test_the_body_command(capsys, fails):
    from reflexdsl.cli import main

    assert main(["body", "list"]) == 0
    out = capsys.readouterr().out
    assert "H0918" in out and "myolegs22" in out and "assist-sim 1.0.0" in out
    assert main(["body", "show", "H0918"]) == 0
    out = capsys.readouterr().out
    assert "observation   121 values" in out and "mass          74.53 kg" in out
    fails(["body", "show", "H0919"], 2, "unknown body 'H0919'", "known bodies: H0918, myolegs22")
    fails(["body", "show"], 2, "needs a body")
    fails(["body", "frobnicate"], 2, "invalid choice")


def test_gymnasium_makes_the_second_body_from_any_directory(tmp_path, monkeypatch):
    """reflexdsl/Myolegs22Residual-v0: the body's shipped topology and parameter file, found from anywhere."""
    import gymnasium as gym

    import reflexdsl.envs  # noqa: F401  (registers the ids)

    monkeypatch.chdir(tmp_path)
    env = gym.make("reflexdsl/Myolegs22Residual-v0", duration_s=0.5)
    obs, info = env.reset(seed=0)
    assert obs.shape == (141,) and env.action_space.shape == (4,)
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(np.zeros(4))
    assert truncated and not terminated and info["speed"] > 0.5  # it walks the 0.5 s
    assert env.unwrapped.body.name == "myolegs22"


def test_a_start_from_a_state_file_on_top_of_a_keyframe(tmp_path):
    """initial_state.state_file: the coordinates, velocities and activations it names, the keyframe for the rest."""
    import json

    from reflexdsl.envs.model import load_body
    from reflexdsl.envs.walker import InitialState, Walker

    source = registered_bodies()["myolegs22"]
    desc = load_body_description(source)
    state = {"values": {c: 0.0 for c in desc.coordinates()}, "velocities": {c: 0.0 for c in desc.coordinates()},
             "activations": {m: 0.02 for m in desc.muscle_names()}}
    state["values"]["hip_flexion_r"], state["velocities"]["knee_angle_l"] = 0.3, -1.5
    (tmp_path / "state.json").write_text(json.dumps({"mid_stance": state}))
    text = source.read_text().replace('keyframe = "walk_right"',
                                      'keyframe = "walk_right"\nstate_file = "state.json"\nstate_key = "mid_stance"')
    (tmp_path / "mine.body.toml").write_text(text)
    body = load_body(tmp_path / "mine.body.toml")
    q, qd, act, keyframe = body.initial_state()
    assert q[body.coordinates.index("hip_flexion_r")] == 0.3 and qd[body.coordinates.index("knee_angle_l")] == -1.5
    assert (act == 0.02).all() and keyframe is not None
    walker = Walker(None, model=body)
    walker.reset(InitialState(), 1.0)
    d = walker.data
    assert d.qpos[body.qpos_index[body.coordinates.index("hip_flexion_r")]] == 0.3
    assert d.qvel[body.qvel_index[body.coordinates.index("pelvis_tx")]] == 1.0  # the target speed
    (tmp_path / "bad.body.toml").write_text(text.replace('state_key = "mid_stance"', ""))
    with pytest.raises(UserError, match="state_file and state_key go together"):
        read_body_file(tmp_path / "bad.body.toml")


def test_a_built_body_belongs_to_the_environment_that_built_it(monkeypatch):
    """The built MJCF names its meshes by paths into the installed packages, so the build's folder is keyed by
    where they are installed: another checkout's environment (deleted since) never lends its build."""
    from reflexdsl.envs import build

    desc = load_body_description("myolegs22")
    here = build.built_path(desc)
    assert build._locations(desc) and all(build._locations(desc))
    monkeypatch.setattr(build, "_locations", lambda d: ["/elsewhere/site-packages"] * len(d.build.packages))
    assert build.built_path(desc) != here and build.built_path(desc).parent.parent == here.parent.parent
