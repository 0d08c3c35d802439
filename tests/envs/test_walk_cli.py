"""`reflexdsl walk` end to end, and every bad option a user will type: a message, an exit code, no traceback."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from reflexdsl.cli import main
from reflexdsl.commands.scenario import parse_weakness
from reflexdsl.errors import UserError
from reflexdsl.trajectory import Trajectory


def walk(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(["walk", *map(str, argv)])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, out, err


# ---------------------------------------------------------------------------------------------- end to end
def test_walk_writes_sto_and_npz_and_prints_the_summary(capsys, tmp_path, topology_path, params_path):
    sto, npz = tmp_path / "out" / "walk.sto", tmp_path / "walk.npz"
    code, out, err = walk(capsys, topology_path, "--params", params_path, "--duration", "1", "--sto", sto, "--npz", npz)
    assert code == 0, err
    assert "survived      1.00 s of 1.00 s  (completed the episode)" in out
    assert f"wrote         {sto}" in out and f"wrote         {npz}" in out
    a, b = Trajectory.load(sto), Trajectory.load(npz)
    assert len(a) == len(b) == 200
    assert a.names == b.names and "knee_angle_r" in a and "soleus_l.force" in a
    np.testing.assert_allclose(a["pelvis_tx"], b["pelvis_tx"], rtol=1e-7, atol=1e-9)
    assert b.meta["stop_reason"] == "completed the episode" and b.meta["params"] == str(params_path)
    assert b.meta["name"] == "h0918_rs2" and b.meta["mode"] == "reflex"
    # the printed distance and speed are the recording's (the COM moves from row 0 to the episode's end)
    distance = float(out.split("distance")[1].split("m")[0])
    moved = b["com_pos_x"][-1] - b["com_pos_x"][0]
    assert distance == pytest.approx(moved + b["com_vel_x"][-1] * 0.005, abs=0.02)
    speed = float(out.split("mean speed")[1].split("m/s")[0])
    assert speed == pytest.approx(distance / 1.0, abs=1e-3)


def test_walk_reports_a_fall(capsys, topology_path, params_path):
    code, out, _ = walk(capsys, topology_path, "--params", params_path, "--duration", "4")
    assert code == 0  # a fall is a result, not a failure of the command
    assert "(fell: " in out and "of 4.00 s" in out


def test_walk_with_push_and_weakness(capsys, tmp_path, topology_path, params_path):
    plain, weak = tmp_path / "plain.npz", tmp_path / "weak.npz"
    assert walk(capsys, topology_path, "--params", params_path, "--duration", "0.5", "--npz", plain)[0] == 0
    code, _, err = walk(capsys, topology_path, "--params", params_path, "--duration", "0.5", "--npz", weak,
                        "--push", "90", "--push-start", "0.2", "--weakness", "soleus=0.83", "--weakness", "vasti_r=0.9")
    assert code == 0, err
    a, b = Trajectory.load(plain), Trajectory.load(weak)
    on = b["push_force"] > 0
    assert (b["push_force"][on] == 90).all() and on.sum() == 20 and b.time[on][0] == pytest.approx(0.2)
    assert not np.allclose(a["soleus_r.force"], b["soleus_r.force"])


def test_walk_seed_and_noise_are_reproducible(capsys, tmp_path, topology_path, params_path):
    paths = [tmp_path / f"{k}.npz" for k in range(3)]
    for path, seed in zip(paths, (4, 4, 5), strict=True):
        assert walk(capsys, topology_path, "--params", params_path, "--duration", "0.2", "--noise", "0.02", "0.1",
                    "--seed", seed, "--npz", path)[0] == 0
    a, b, c = (Trajectory.load(p) for p in paths)
    assert np.array_equal(a["hip_flexion_r"], b["hip_flexion_r"])
    assert not np.array_equal(a["hip_flexion_r"], c["hip_flexion_r"])


def test_walk_swap_starts_with_the_left_leg_in_stance(capsys, tmp_path, topology_path, params_path):
    path = tmp_path / "swap.npz"
    assert walk(capsys, topology_path, "--params", params_path, "--duration", "0.1", "--swap", "--npz", path)[0] == 0
    traj = Trajectory.load(path)
    assert traj["phase_r"][0] in (3.0, 4.0)  # now the right leg swings


def test_parse_weakness_expands_stems_to_both_legs():
    assert parse_weakness(["soleus=0.83"]) == {"soleus_r": 0.83, "soleus_l": 0.83}
    assert parse_weakness(["gastroc_l=0.5,tib_ant=1.5"]) == {"gastroc_l": 0.5, "tib_ant_r": 1.5, "tib_ant_l": 1.5}
    assert parse_weakness([]) == {}


# ---------------------------------------------------------------------------------------------- bad options
@pytest.mark.parametrize(("argv", "code", "message"), [
    (["--weakness", "solius=0.8"], 2, "unknown muscle 'solius'\n  hint: did you mean 'soleus'?"),
    (["--weakness", "soleus_x=0.8"], 2, "unknown muscle 'soleus_x'\n  hint: did you mean 'soleus_r'?"),
    (["--weakness", "quadriceps=0.8"], 2, "unknown muscle 'quadriceps'\n  hint: muscles: hamstrings, bifemsh"),
    (["--weakness", "soleus=abc"], 2, "--weakness 'soleus=abc': 'abc' is not a number"),
    (["--weakness", "soleus=0"], 2, "the scale must be in (0, 2]"),
    (["--weakness", "soleus=-0.5"], 2, "the scale must be in (0, 2]"),
    (["--weakness", "soleus=3"], 2, "the scale must be in (0, 2]"),
    (["--weakness", "soleus=nan"], 2, "the scale must be in (0, 2]"),
    (["--weakness", "soleus"], 2, "expected MUSCLE=SCALE, e.g. soleus=0.83"),
    (["--push", "-50"], 2, "--push must be a non-negative force in newtons"),
    (["--push", "50", "--push-duration", "0"], 2, "duration > 0 s"),
    (["--push", "50", "--push-start", "-1"], 2, "push start must be >= 0 s"),
    (["--push", "50", "--push-period", "0.05"], 2, "push period must be longer than its duration"),
    (["--speed", "0"], 2, "--speed must be a positive number of m/s, got 0.0"),
    (["--speed", "-1.2"], 2, "--speed must be a positive number"),
    (["--speed", "inf"], 2, "--speed must be a positive number"),
    (["--duration", "0"], 2, "--duration must be a positive number of seconds"),
    (["--duration", "nan"], 2, "--duration must be a positive number of seconds"),
    (["--noise", "-0.1", "0"], 2, "--noise takes two standard deviations >= 0"),
    (["--sto", "run.csv"], 2, "--sto run.csv: the file name must end in .sto"),
    (["--npz", "run.sto"], 2, "--npz run.sto: the file name must end in .npz"),
    (["--params", "no/such/params.json"], 1, "no/such/params.json: no such parameter file"),
    (["--policy", "no/such/run"], 1, "no/such/run: no such policy file or run directory"),
    (["--residual", "nope.KL"], 1, "E501"),
])
def test_bad_options_give_a_message_and_an_exit_code(capsys, tmp_path, monkeypatch, argv, code, message, topology_path):
    monkeypatch.chdir(tmp_path)  # nothing may be written, and relative paths resolve here
    got, out, err = walk(capsys, topology_path, "--duration", "0.1", *argv) if "--duration" not in argv else \
        walk(capsys, topology_path, *argv)
    assert got == code
    assert message in err
    assert "survived" not in out  # refused before running
    assert list(tmp_path.iterdir()) == []


def test_missing_topology(capsys):
    code, _, err = walk(capsys, "no/such/topology.reflex")
    assert code == 1 and "no/such/topology.reflex: no such topology file" in err


def test_topology_with_errors(capsys, tmp_path):
    bad = tmp_path / "broken.reflex"
    bad.write_text("topology broken {\n  oops\n")
    code, _, err = walk(capsys, bad)
    assert code == 1 and f"{bad}:1:" in err and "E102" in err


def test_param_file_for_another_topology(capsys, other_topology_path, params_path):
    code, _, err = walk(capsys, other_topology_path, "--params", params_path, "--duration", "0.1")
    assert code == 1
    assert "E703" in err and "the file is for topology 'h0918_rs2', not 'h0918_gh2010'" in err


def test_corrupted_param_file(capsys, tmp_path, topology_path, params_path):
    bad = tmp_path / "bad.params.json"
    bad.write_text(params_path.read_text()[:200])  # truncated mid-file
    code, _, err = walk(capsys, topology_path, "--params", bad, "--duration", "0.1")
    assert code == 1 and "E701" in err and "not valid JSON" in err


def test_param_file_with_an_out_of_bounds_value(capsys, tmp_path, topology_path, params_path):
    doc = json.loads(params_path.read_text())
    doc["params"]["all.soleus.KF"] = 1e9
    bad = tmp_path / "bounds.params.json"
    bad.write_text(json.dumps(doc))
    code, _, err = walk(capsys, topology_path, "--params", bad, "--duration", "0.1")
    assert code == 1 and "E705" in err and "all.soleus.KF" in err


def test_argparse_usage_errors_exit_2(capsys, topology_path):
    with pytest.raises(SystemExit) as info:
        main(["walk", str(topology_path), "--speed", "fast"])
    assert info.value.code == 2
    assert "argument --speed: invalid float value: 'fast'" in capsys.readouterr().err


def test_parse_weakness_errors_are_user_errors():
    with pytest.raises(UserError) as info:
        parse_weakness(["hamstring=0.5"])
    assert info.value.exit_code == 2 and info.value.hint == "did you mean 'hamstrings'?"


def test_installed_command_prints_no_traceback(tmp_path, topology_path):
    result = subprocess.run(
        [sys.executable, "-m", "reflexdsl", "walk", str(topology_path), "--weakness", "solues=0.8"],
        cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert result.stderr.strip() == "error: --weakness: unknown muscle 'solues'\n  hint: did you mean 'soleus'?"


def test_a_corrupt_policy_file_is_reported_not_raised(capsys, tmp_path, topology_path):
    broken = tmp_path / "policy.ckpt"
    broken.write_bytes(b"half a checkpoint")
    code, out, err = walk(capsys, topology_path, "--duration", "0.1", "--policy", str(broken))
    assert code == 1 and "is not a reflexdsl checkpoint" in err and "Traceback" not in err
    assert "survived" not in out
