"""CMA-ES optimization: search space, objective, checkpoints, resume and the CLI's bad inputs."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import reflexdsl
from reflexdsl.cli import main
from reflexdsl.optimize.objective import EpisodeSettings, SearchSpace, initial_states, run_episode

TOPOLOGY = "topologies/h0918_rs2.reflex"
HYFYDY = "topologies/h0918_rs2.hyfydy.params.json"
TINY = ["--generations", "2", "--popsize", "4", "--workers", "1", "--episode", "1.5", "--initial-states", "1",
        "--no-progress"]


@pytest.fixture(scope="module")
def kernel():
    return reflexdsl.compile(reflexdsl.load(TOPOLOGY))


def test_search_space_covers_params_offsets_and_height(kernel):
    space = SearchSpace.from_kernel(kernel, {"knee_angle_r": 0.1}, 0.01)
    assert space.names[:len(kernel.param_names)] == list(kernel.param_names)
    assert space.names[-1] == "pelvis_height_offset" and "init.knee_angle_r" in space.names
    assert space.x0[space.names.index("init.knee_angle_r")] == pytest.approx(0.1)
    assert np.all(space.lower <= space.x0) and np.all(space.x0 <= space.upper)
    params, offsets, height = space.split(space.upper + 10.0)  # out of bounds is clipped
    assert np.allclose(params, kernel.param_upper) and height == pytest.approx(space.upper[-1])
    assert offsets["pelvis_tilt"] == pytest.approx(0.5)


def test_initial_states_are_the_same_for_every_call():
    settings = EpisodeSettings(n_initial_states=3)
    a = initial_states(settings, {}, 0.0)
    b = initial_states(settings, {}, 0.0)
    assert len(a) == 3 and a[0].offsets == {} and a[1].offsets == b[1].offsets
    assert a[1].offsets != a[2].offsets


def test_a_falling_candidate_pays_the_fall_term(kernel):
    from reflexdsl.envs.batch_walker import BatchWalker
    from reflexdsl.envs.walker import InitialState

    # the module's kernel keeps the topology's literals: with them the walker falls within ~3 s
    settings = EpisodeSettings(duration_s=4.0)
    result = run_episode(BatchWalker(kernel), InitialState(), settings)
    assert not result["survived"] and 0 < result["time"] < 4.0
    assert result["terms"]["fall"] == pytest.approx(100.0 * (1 - result["time"] / 4.0))
    assert result["cost"] == pytest.approx(sum(result["terms"].values()))


def test_optimize_writes_a_valid_parameter_file_and_resumes(tmp_path, capsys):
    out = tmp_path / "rs2.params.json"
    assert main(["optimize", TOPOLOGY, "--speed", "1.2", "--out", str(out), "--init", HYFYDY, *TINY]) == 0
    text = capsys.readouterr().out
    assert "generations   2" in text and "wrote" in text
    topo = reflexdsl.load(TOPOLOGY)
    param_file = reflexdsl.read_params(out, topo)
    opt = param_file.extra["optimization"]
    assert opt["generations"] == 2 and opt["popsize"] == 4 and opt["cost_terms"]["fall"] >= 0
    assert set(param_file.extra["init_offsets"]) >= {"pelvis_tilt", "knee_angle_l"}
    assert param_file.extra["speed"] == 1.2
    log = (tmp_path / "rs2.log.csv").read_text().splitlines()
    assert log[0].startswith("generation,best,median") and len(log) == 3
    # continuing: the generation count goes on from the checkpoint
    assert main(["optimize", TOPOLOGY, "--speed", "1.2", "--out", str(out), "--init", HYFYDY, "--resume",
                 *[a if a != "2" else "3" for a in TINY]]) == 0
    assert reflexdsl.read_params(out, topo).extra["optimization"]["generations"] == 3
    assert len((tmp_path / "rs2.log.csv").read_text().splitlines()) == 4


def test_limit_narrows_the_search_and_is_recorded_and_checked_on_resume(tmp_path, capsys):
    out = tmp_path / "lim.params.json"
    start = reflexdsl.read_params(HYFYDY, reflexdsl.load(TOPOLOGY)).values["st.iliopsoas.KL"]
    assert start > 0.5  # the start lies outside the narrowed range: it is moved to the range's end
    assert main(["optimize", TOPOLOGY, "--speed", "1.2", "--out", str(out), "--init", HYFYDY,
                 "--limit", "st.iliopsoas.KL=0:0.5", *TINY]) == 0
    param_file = reflexdsl.read_params(out, reflexdsl.load(TOPOLOGY))
    assert 0.0 <= param_file.values["st.iliopsoas.KL"] <= 0.5
    assert param_file.extra["optimization"]["limits"] == {"st.iliopsoas.KL": [0.0, 0.5]}
    capsys.readouterr()
    # resuming with another --limit is refused with both ranges named; the run's files stay as they were
    before = out.read_bytes()
    assert main(["optimize", TOPOLOGY, "--speed", "1.2", "--out", str(out), "--init", HYFYDY, "--resume",
                 "--limit", "st.iliopsoas.KL=0:0.6", *[a if a != "2" else "3" for a in TINY]]) == 2
    err = capsys.readouterr().err
    assert "st.iliopsoas.KL=0:0.5" in err and "st.iliopsoas.KL=0:0.6" in err
    assert out.read_bytes() == before


def test_existing_checkpoint_needs_resume(tmp_path, capsys):
    out = tmp_path / "a.params.json"
    assert main(["optimize", TOPOLOGY, "--speed", "1.2", "--out", str(out), *TINY]) == 0
    capsys.readouterr()
    assert main(["optimize", TOPOLOGY, "--speed", "1.2", "--out", str(out), *TINY]) == 2
    err = capsys.readouterr().err
    assert "exists from an earlier run" in err and "--resume" in err


def test_corrupt_checkpoint_is_reported(tmp_path, capsys):
    out = tmp_path / "b.params.json"
    ckpt = tmp_path / "b.ckpt.npz"
    ckpt.write_bytes(b"0" * 64 + b"\nnot a pickle")
    assert main(["optimize", TOPOLOGY, "--speed", "1.2", "--out", str(out), "--resume", *TINY]) == 1
    assert "is not a readable optimizer checkpoint" in capsys.readouterr().err


@pytest.mark.parametrize("args, code, message", [
    (["optimize", "missing.reflex", "--speed", "1.2", "--out", "x.params.json"], 1, "no such topology"),
    (["optimize", TOPOLOGY, "--speed", "1.2", "--out", "x.txt"], 2, "ends in .json"),
    (["optimize", TOPOLOGY, "--speed", "-1", "--out", "x.params.json", "--generations", "1"], 2, "--speed"),
    (["optimize", TOPOLOGY, "--speed", "1.2", "--out", "x.params.json", "--weights", "{\"nope\": 1}"], 2, "--weights"),
    (["optimize", TOPOLOGY, "--speed", "1.2", "--out", "x.params.json", "--weights", "[1"], 2, "--weights"),
    (["optimize", TOPOLOGY, "--speed", "1.2", "--out", "x.params.json", "--generations", "0"], 2, "--generations"),
    (["optimize", TOPOLOGY, "--speed", "1.2", "--out", "x.params.json", "--init", "nope.json"], 1, "no such"),
    (["optimize", TOPOLOGY, "--speed", "1.2", "--out", "x.params.json", "--resume"], 1, "no checkpoint"),
    (["optimize", TOPOLOGY, "--speed", "1.2", "--out", "x.params.json", "--limit", "st.iliopsoas.KL"], 2,
     "expected NAME=LO:HI"),
    (["optimize", TOPOLOGY, "--speed", "1.2", "--out", "x.params.json", "--limit", "st.iliopsoas.KL=1:0"], 2,
     "expected NAME=LO:HI"),
    (["optimize", TOPOLOGY, "--speed", "1.2", "--out", "x.params.json", "--limit", "st.iliopsoas.KL=a:1"], 2,
     "expected NAME=LO:HI"),
    (["optimize", TOPOLOGY, "--speed", "1.2", "--out", "x.params.json", "--limit", "st.iliopsoas.KL=0:1",
      "--limit", "st.iliopsoas.KL=0:2"], 2, "given twice"),
    (["optimize", TOPOLOGY, "--speed", "1.2", "--out", "x.params.json", "--limit", "st.iliopsoas.KX=0:1"], 2,
     "did you mean `st.iliopsoas.KL`?"),
    (["optimize", TOPOLOGY, "--speed", "1.2", "--out", "x.params.json", "--limit", "st.iliopsoas.KL=0:9"], 2,
     "inside the topology's bounds [0, 4]"),
])
def test_bad_inputs(tmp_path, capsys, monkeypatch, args, code, message):
    monkeypatch.chdir(tmp_path)
    Path("topologies").symlink_to(Path(__file__).resolve().parents[2] / "topologies")
    assert main(args) == code
    assert message in capsys.readouterr().err


def test_an_init_file_of_another_topology_is_refused(tmp_path, capsys):
    other = tmp_path / "gh.params.json"
    gh = reflexdsl.load("topologies/h0918_gh2010.reflex")
    reflexdsl.write_params(other, gh)
    assert main(["optimize", TOPOLOGY, "--speed", "1.2", "--out", str(tmp_path / "c.params.json"),
                 "--init", str(other), *TINY]) == 1
    assert "h0918_gh2010" in capsys.readouterr().err


def test_ctrl_c_saves_and_resume_continues(tmp_path, spawn):
    out = tmp_path / "d.params.json"
    cmd = [sys.executable, "-m", "reflexdsl", "optimize", TOPOLOGY, "--speed", "1.2", "--out", str(out),
           "--generations", "500", "--popsize", "4", "--workers", "1", "--episode", "1.5",
           "--initial-states", "1", "--no-progress"]
    proc = spawn(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    log = tmp_path / "d.log.csv"
    deadline = time.time() + 60
    while time.time() < deadline and not (log.exists() and len(log.read_text().splitlines()) >= 3):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "checkpoint saved" in stdout and "Traceback" not in stderr
    done = reflexdsl.read_params(out, reflexdsl.load(TOPOLOGY)).extra["optimization"]["generations"]
    assert done >= 2
    resumed = subprocess.run([*cmd[:cmd.index("500")], str(done + 1), *cmd[cmd.index("500") + 1:], "--resume"],
                             capture_output=True, text=True, timeout=120)
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads(out.read_text())["extra"]["optimization"]["generations"] == done + 1


@pytest.mark.skipif(os.environ.get("REFLEXDSL_SKIP_RAY") == "1", reason="REFLEXDSL_SKIP_RAY=1")
def test_ray_backend_with_two_local_workers(tmp_path):
    pytest.importorskip("ray")
    out = tmp_path / "ray.params.json"
    proc = subprocess.run([sys.executable, "-m", "reflexdsl", "optimize", TOPOLOGY, "--speed", "1.2", "--out",
                           str(out), "--backend", "ray", "--generations", "1", "--popsize", "4", "--workers", "2",
                           "--episode", "1.5", "--initial-states", "1", "--no-progress"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    extra = json.loads(out.read_text())["extra"]["optimization"]
    assert extra["backend"] == "ray" and extra["workers"] == 2 and extra["generations"] == 1
