"""`reflexdsl bench body`: our walker on a body against raw mj_step of its MJCF and MyoAssist's reflex controller.

No timed asserts (the numbers are for docs/PERFORMANCE.md): the table and the JSON hold every loop, the derived
columns and the ratios are the measured rates divided, bad inputs are refused with a message and an exit code.
MyoAssist itself is not on PyPI: the peer test runs when $REFLEXDSL_MYOASSIST names a checkout of it (with a
python that has its requirements in its .venv or $REFLEXDSL_MYOASSIST_PYTHON; docs/PERFORMANCE.md) and skips
otherwise, as in CI.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import re
import subprocess
import sys

import pytest

from reflexdsl.bench import body as bench
from reflexdsl.cli import main

OURS_ROWS = [bench.RAW, bench.WALKER, bench.OURS]
PEER_ROWS = [bench.PEER_ITS, bench.PEER_RAW_ITS, bench.PEER_OURS, bench.PEER_RAW_OURS]


def _check_rows(report: dict, names: list[str]) -> dict:
    rows = {row["name"]: row for row in report["rows"]}
    assert list(rows) == names
    for row in rows.values():  # measured columns finite and positive; the derived ones computed from them
        assert row["control_steps"] >= 1 and math.isfinite(row["seconds"]) and row["seconds"] > 0
        assert row["rate"] == pytest.approx(row["control_steps"] / row["seconds"], rel=1e-12)
        assert row["realtime"] == pytest.approx(row["rate"] * row["control_dt_ms"] / 1e3, rel=1e-12)
        assert row["physics_rate"] == pytest.approx(row["rate"] * row["substeps"], rel=1e-12)
        raw = bench.RAW_OF.get(row["name"])
        if raw is None:
            assert row["other_us"] is None
        else:
            assert row["other_us"] == pytest.approx(1e6 / row["rate"] - 1e6 / rows[raw]["rate"], rel=1e-9)
    for ratio in report["ratios"]:  # each ratio is its two rows' measured values divided
        ours, theirs = rows[ratio["ours"]][ratio["unit"]], rows[ratio["theirs"]][ratio["unit"]]
        expected = theirs / ours if ratio["unit"] == "other_us" else ours / theirs
        assert ratio["value"] == pytest.approx(expected, rel=1e-12)
    return rows


def test_bench_body_ours_only_prints_each_loop_and_how_to_add_the_peer(capsys):
    assert main(["bench", "body", "--seconds", "0.1", "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    rows = {}
    for line in out.splitlines():
        m = re.match(r"^(raw mj_step, our MJCF \(replayed\)|our walker loop \(reflex\)|our env, reflex mode)\s+"
                     r"(\d+)ms\s+([\d,]+)\s+([\d.]+)x\s+([\d,]+)", line)
        if m:
            rows[m.group(1)] = [float(g.replace(",", "")) for g in m.groups()[1:]]
    assert list(rows) == OURS_ROWS, out
    for step_ms, rate, realtime, physics in rows.values():
        assert step_ms == 5 and realtime == pytest.approx(rate * 0.005, abs=0.01)
        assert physics == pytest.approx(rate * 5, abs=3)
    assert "bench body: myolegs22" in out and "machine: " in out and "load average" in out
    assert "add MyoAssist's reflex controller with --peer PATH" in out and "walk, our env, reflex mode: " in out
    assert "vs MyoAssist" not in out  # no ratio without the peer


def test_bench_body_json_holds_the_rows_and_no_ratio_without_the_peer(capsys):
    assert main(["bench", "body", "--seconds", "0.1", "--repeats", "1", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["bench"] == "body" and report["body"] == "myolegs22" and report["seconds"] == 0.1
    rows = _check_rows(report, OURS_ROWS)
    assert report["ratios"] == [] and report["peer"] is None and "--peer PATH" in report["peer_hint"]
    walk = rows[bench.OURS]["walk"]
    assert walk["seconds"] > 0 and walk["speed"] == pytest.approx(walk["distance_m"] / walk["seconds"])
    assert report["machine"]["cpus"] >= 1 and set(report["load"]) == {"start", "end"}


def _row(name: str, dt_ms: float, substeps: int, steps: int, seconds: float) -> bench.Row:
    return bench.Row(name, "ours" if name in OURS_ROWS else "MyoAssist", "m.xml", dt_ms, substeps, steps, seconds)


def test_the_comparisons_divide_the_rows_and_hold_the_goal_both_ways():
    rows = [_row(bench.RAW, 5, 5, 1000, 0.25), _row(bench.OURS, 5, 5, 1000, 0.5),  # 4000/s, 2000/s
            _row(bench.PEER_ITS, 10, 10, 100, 1.0), _row(bench.PEER_RAW_ITS, 10, 10, 100, 0.1)]  # 100/s, 1000/s
    bench.set_other_time(rows)
    assert rows[1].other_us == pytest.approx(500 - 250) and rows[2].other_us == pytest.approx(10_000 - 1000)
    found = {c.name: c for c in bench.comparisons(rows)}
    assert set(found) == {"control steps/s vs MyoAssist on its model", "simulated s/s vs MyoAssist on its model",
                          "time besides physics per control step, MyoAssist on its model / ours",
                          "physics steps/s, raw mj_step: our MJCF vs its model"}  # no peer row on our MJCF
    assert found["control steps/s vs MyoAssist on its model"].value == pytest.approx(20.0)
    assert found["control steps/s vs MyoAssist on its model"].met is True
    assert found["simulated s/s vs MyoAssist on its model"].value == pytest.approx(10.0)
    assert found["simulated s/s vs MyoAssist on its model"].met is None  # no goal
    assert found["time besides physics per control step, MyoAssist on its model / ours"].value == pytest.approx(36.0)
    assert found["physics steps/s, raw mj_step: our MJCF vs its model"].value == pytest.approx(2.0)
    slower = [rows[0], _row(bench.OURS, 5, 5, 1000, 0.51), rows[2], rows[3]]
    bench.set_other_time(slower)
    assert bench.comparisons(slower)[0].met is False  # 19.6x


@pytest.mark.parametrize(("argv", "code", "message"), [
    (["--body", "H0919"], 2, "unknown body 'H0919'"),
    (["--body", "no/such.body.toml"], 1, "no/such.body.toml"),
    (["--seconds", "0"], 2, "--seconds must be in [0.05, 600]"),
    (["--seconds", "nan"], 2, "--seconds must be in [0.05, 600]"),
    (["--repeats", "0"], 2, "--repeats must be in [1, 100]"),
    (["--peer", "no/such/folder"], 1, "no/such/folder: no such folder"),
    (["--params", "no/such.params.json"], 1, "no/such.params.json: no such parameter file"),
    (["--peer-python", sys.executable], 2, "--peer-python needs --peer"),
    (["--peer-unwrapped"], 2, "--peer-unwrapped needs --peer"),
])
def test_bench_body_bad_options(capsys, argv, code, message):
    assert main(["bench", "body", *argv]) == code
    out, err = capsys.readouterr()
    assert message in err and "Traceback" not in out + err


def test_a_folder_that_is_not_a_myoassist_checkout_is_refused(capsys, tmp_path):
    assert main(["bench", "body", "--peer", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path} is not a MyoAssist checkout: it has no ctrl_optim/ctrl/reflex/reflex_interface.py" in err
    assert main(["bench", "body", "--peer", str(tmp_path / "x"), "--peer-python", "/no/such/python"]) == 1
    (tmp_path / bench.INTERFACE).parent.mkdir(parents=True)
    (tmp_path / bench.INTERFACE).write_text("")
    assert main(["bench", "body", "--peer", str(tmp_path), "--peer-python", "/no/such/python"]) == 1
    assert "the peer's python /no/such/python is not an executable" in capsys.readouterr().err


def test_a_checkout_that_does_not_import_fails_with_the_drivers_message(capsys, tmp_path):
    """A folder that looks like a checkout but holds no MyoAssist: the driver says so, exit 1, no traceback."""
    (tmp_path / bench.INTERFACE).parent.mkdir(parents=True)
    (tmp_path / bench.INTERFACE).write_text("")
    assert main(["bench", "body", "--peer", str(tmp_path), "--peer-python", sys.executable, "--seconds", "0.05",
                 "--repeats", "1"]) == 1
    out, err = capsys.readouterr()
    assert "MyoAssist's run failed (exit 1" in err and "cannot import MyoAssist's reflex controller" in err
    assert "Traceback" not in out + err


def _driver():
    spec = importlib.util.spec_from_file_location("myoassist_reflex", bench.DRIVER)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_driver_refuses_a_folder_that_is_not_a_checkout(tmp_path):
    done = subprocess.run([sys.executable, str(bench.DRIVER), "--peer", str(tmp_path)], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 1 and "is not a MyoAssist checkout" in done.stderr and "Traceback" not in done.stderr


def test_the_drivers_copy_of_our_mjcf_has_the_same_physics(tmp_path):
    """What the driver adds for MyoAssist's interface (sites, a geom that collides with nothing) changes no
    dynamics: stepping the copy from the same keyframe gives the original's trajectory, to the rounding of the
    numbers the copy writes back as XML (1e-13 relative)."""
    import mujoco
    import numpy as np

    from reflexdsl.envs.model import load_body

    original = str(load_body("myolegs22").mjcf_path)
    m0 = mujoco.MjModel.from_xml_path(original)
    m1 = mujoco.MjModel.from_xml_path(_driver()._adapt(original, str(tmp_path)))
    assert (m1.nq, m1.nv, m1.nu, m1.na) == (m0.nq, m0.nv, m0.nu, m0.na) and m1.nsite == m0.nsite + 6
    for name in ("r_heel_btm", "r_toe_btm", "l_heel_btm", "l_toe_btm", "pelvis", "pelvis_target"):
        assert mujoco.mj_name2id(m1, mujoco.mjtObj.mjOBJ_SITE, name) >= 0
    assert mujoco.mj_name2id(m1, mujoco.mjtObj.mjOBJ_GEOM, "terrain") >= 0
    trajectories = []
    for m in (m0, m1):
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "walk_left"))
        d.ctrl[:] = 0.1
        mujoco.mj_step(m, d, nstep=50)
        trajectories.append((d.qpos.copy(), d.qvel.copy(), d.act.copy(), d.ncon))
    (q0, v0, a0, n0), (q1, v1, a1, n1) = trajectories
    assert n0 == n1 > 0
    for x, y in ((q0, q1), (v0, v1), (a0, a1)):
        np.testing.assert_allclose(y, x, rtol=1e-9, atol=1e-9)


def _checkout() -> str | None:
    path = os.environ.get(bench.ENV_PEER)
    return path if path and bench.peer_problem(path) is None else None


@pytest.mark.skipif(_checkout() is None, reason=f"no MyoAssist checkout: set ${bench.ENV_PEER} to one "
                                                "(docs/PERFORMANCE.md, 'Our walker against MyoAssist')")
def test_bench_body_runs_myoassists_controller_beside_ours(capsys):
    assert main(["bench", "body", "--peer", _checkout(), "--seconds", "0.2", "--repeats", "1", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    rows = _check_rows(report, OURS_ROWS + PEER_ROWS)
    assert {r["name"] for r in report["ratios"]} == {
        "control steps/s vs MyoAssist on its model", "control steps/s vs MyoAssist on our MJCF",
        "simulated s/s vs MyoAssist on its model", "simulated s/s vs MyoAssist on our MJCF",
        "time besides physics per control step, MyoAssist on its model / ours",
        "time besides physics per control step, MyoAssist on our MJCF / ours",
        "physics steps/s, raw mj_step: our MJCF vs its model"}
    for name in PEER_ROWS:  # MyoAssist's 10 ms control step of 10 physics steps, 20 of them in 0.2 s
        assert (rows[name]["control_dt_ms"], rows[name]["substeps"], rows[name]["control_steps"]) == (10, 10, 20)
    assert rows[bench.PEER_OURS]["model"] == rows[bench.RAW]["model"]  # the same MJCF as ours
    assert rows[bench.PEER_ITS]["walk"]["distance_m"] > 0.1  # it walks off from its shipped start
    peer = report["peer"]
    assert [run["name"] for run in peer["runs"]] == ["its model", "our MJCF"]
    its = peer["runs"][0]
    assert its["model_file"].endswith("myoLeg22_2D_TUTORIAL.xml") and its["exo"] and not its["delayed"]
    assert "mujoco" in peer["versions"] and peer["checkout"] == os.path.abspath(_checkout()) and not peer["unwrapped"]
