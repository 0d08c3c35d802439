"""`reflexdsl protocol` end to end on a small protocol: Ctrl-C and resume (finished episodes are not run
again), a controller that falls at once, a missing policy, a changed controller reruns only its episodes, the
report's tables and figures, and the HTML page in a real browser (headless Chromium) where one is installed."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]

PROTOCOL = """name = "e2e"
title = "End-to-end test protocol"
duration_s = 5.0

[starts]
noisy = 1

[[controllers]]
label = "CMA-ES reflex"
method = "cmaes"
speed = 1.2
params = "{params}"

[[controllers]]
label = "Falls at once"
method = "cmaes"
speed = 1.2
params = "topologies/h0918_rs2.hyfydy.params.json"

[[controllers]]
label = "Residual-Reflex RL"
method = "residual"
speed = 1.2
policy = "policies/residual_h0918_rs2_speed1.2_plain"

[[controllers]]
label = "Not trained"
method = "dep"
speed = 1.2
policy = "policies/no_such_policy"
note = "a test of a missing policy"
curve = "docs/results/campaign/dep_speed1.2/eval.csv"

[[conditions]]
name = "nominal"

[[conditions]]
name = "soleus 90%"
experiment = "weakness"
weakness = {{ soleus = 0.9 }}
methods = ["residual", "cmaes"]

[[conditions]]
name = "push"
experiment = "push"
pushes = [{{ force = 60, start = 2.0, duration = 0.1 }}]
methods = ["residual"]

[report]
filmstrip_condition = "push"
filmstrip_times = [1.8, 2.05, 2.6]
"""
N_EPISODES = 2 * (3 + 3) + 2  # nominal + weakness for three controllers, push for one; two starts each


def _cli(spawn, *args, **kwargs):
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    return spawn([sys.executable, "-m", "reflexdsl", "protocol", *args], cwd=REPO, env=env,
                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


def _results(out: Path) -> dict[str, float]:
    return {p.name: p.stat().st_mtime_ns for p in (out / "episodes").glob("*.json")}


@pytest.fixture(scope="module")
def run(tmp_path_factory, spawn):
    """Run the protocol, interrupt it after two episodes, rerun it to the end; what each step saw."""
    tmp = tmp_path_factory.mktemp("protocol")
    params = tmp / "params.json"
    shutil.copy(REPO / "topologies/h0918_rs2.speed1.2.params.json", params)
    protocol = tmp / "e2e.toml"
    protocol.write_text(PROTOCOL.format(params=params))
    out = tmp / "out"
    first = _cli(spawn, str(protocol), "--out", str(out), "--workers", "1", "--no-render", "--no-progress")
    deadline = time.monotonic() + 120
    while len(_results(out)) < 2 and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    first.send_signal(signal.SIGINT)
    _, first_err = first.communicate(timeout=60)
    before = _results(out)
    second = _cli(spawn, str(protocol), "--out", str(out), "--no-progress")
    _, second_err = second.communicate(timeout=300)
    return {"tmp": tmp, "out": out, "protocol": protocol, "params": params, "first_rc": first.returncode,
            "first_err": first_err, "before": before, "second_rc": second.returncode, "second_err": second_err}


def test_ctrl_c_keeps_finished_episodes_and_a_rerun_continues(run):
    assert run["first_rc"] == 130, run["first_err"]
    assert "interrupted" in run["first_err"] and "rerun the same command" in run["first_err"]
    done = len(run["before"])
    assert 2 <= done < N_EPISODES
    assert run["second_rc"] == 0, run["second_err"]
    assert f"{N_EPISODES} episodes ({done} cached)" in run["second_err"]
    after = _results(run["out"])
    assert len(after) == N_EPISODES
    assert all(after[name] == mtime for name, mtime in run["before"].items())  # not run again


def test_a_missing_policy_is_reported_not_fatal(run):
    assert "missing  Not trained @ 1.2 m/s: policy policies/no_such_policy not found" in run["second_err"]
    report = (run["out"] / "report.md").read_text()
    assert "missing: policy policies/no_such_policy not found (a test of a missing policy)" in report
    assert "| DEP-RL | 1.2 | 3-6 | Not trained: policy policies/no_such_policy not found" in report


def test_a_policy_that_names_its_training_run_shows_its_learning_curve(run, tmp_path, spawn):
    """A controller's `curve` (its run's eval.csv) is drawn in the report, missing or not; the missing row says
    where; an unreadable curve leaves the figure out with the reason, the rest of the report as it was."""
    report = (run["out"] / "report.md").read_text()
    assert "a test of a missing policy); its training so far: figure 'Learning curves'" in report
    assert "**Learning curves.**" in report and (run["out"] / "figures" / "learning_curves.png").stat().st_size > 10_000
    bad = tmp_path / "bad.toml"
    bad.write_text(run["protocol"].read_text().replace("docs/results/campaign/dep_speed1.2/eval.csv",
                                                      str(tmp_path / "nope.csv")))
    done = _cli(spawn, str(bad), "--out", str(run["out"]), "--report-only", "--no-render", "--no-progress")
    _, err = done.communicate(timeout=120)
    assert done.returncode == 0, err
    report = (run["out"] / "report.md").read_text()
    assert "learning curve " in report and "nope.csv" in report and "Traceback" not in report + err
    done = _cli(spawn, str(run["protocol"]), "--out", str(run["out"]), "--report-only", "--no-render",
                "--no-progress")
    assert done.communicate(timeout=120) and done.returncode == 0  # the report as the other tests read it


def test_a_controller_that_falls_at_once_gets_rows_that_say_so(run):
    report = (run["out"] / "report.md").read_text()
    falls = [line for line in report.splitlines() if line.startswith("|  | Falls at once |")]
    assert falls and "0/2" in falls[0]
    assert "Falls at once at 1.2 m/s has no gait metrics: fell at" in report
    episodes = [json.loads(p.read_text()) for p in (run["out"] / "episodes").glob("*.json")]
    fallen = [e for e in episodes if "hyfydy" in e["spec"]["params"]]
    assert len(fallen) == 4 and all(e["fell"] and e["survived_s"] < 4 for e in fallen)
    assert all(e["metrics"] is None and "too few gait cycles" in e["analysis_error"] for e in fallen
               if not e["spec"]["weakness"])


def test_the_report_has_the_papers_tables_beside_ours_and_the_figures(run):
    out = run["out"]
    report = (out / "report.md").read_text()
    for n in range(3, 10):
        assert f"### Table {n}" in report
    assert "(92.3)" in report  # the paper's Table 4 average at 1.2 m/s, beside ours
    assert "| 90% |" in report and "| Residual-Reflex RL | single | 60 |" in report
    for name in ("fig03_scores", "fig06_profiles_1.2", "fig07_grf", "fig08_symmetry", "fig10_weakness_speed",
                 "fig11_weakness_rms", "fig12_weakness_profiles"):
        assert (out / "figures" / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    page = (out / "report.html").read_text()
    assert page.count("data:image/png;base64,") >= 7 and "http://" not in page and "https://" not in page
    results = json.loads((out / "results.json").read_text())
    assert {g["condition"] for g in results["groups"]} == {"nominal", "soleus 90%", "push"}


def test_a_changed_controller_reruns_only_its_episodes(run, spawn):
    params = json.loads(run["params"].read_text())
    name = next(iter(params["params"]))
    params["params"][name] *= 1.01
    run["params"].write_text(json.dumps(params))
    plan = _cli(spawn, str(run["protocol"]), "--out", str(run["out"]), "--plan")
    stdout, stderr = plan.communicate(timeout=120)
    assert plan.returncode == 0, stderr
    to_run = [line for line in stdout.splitlines() if " to run " in line]
    assert len(to_run) == 4 and all("CMA-ES reflex @ 1.2" in line for line in to_run)  # nominal + weakness, 2 starts


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        if path := shutil.which(name):
            return path
    return None


@pytest.mark.skipif(_chromium() is None, reason="no Chromium here: install Debian's `chromium` package to load "
                    "the report in a real browser (.ci/run does)")
def test_the_html_report_loads_in_a_browser_with_every_image(run, tmp_path):
    browser = _chromium()
    page = (run["out"] / "report.html").resolve().as_uri()
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--no-first-run",
             f"--user-data-dir={tmp_path / 'profile'}"]
    dom = subprocess.run([browser, *flags, "--virtual-time-budget=5000", "--dump-dom", page], capture_output=True,
                         text=True, timeout=120)
    assert dom.returncode == 0, dom.stderr[-2000:]
    marker = dom.stdout.split('data-images="', 1)[1].split('"', 1)[0]
    loaded, total = (int(x) for x in marker.split("/"))
    assert total >= 7 and loaded == total, marker
    shot = tmp_path / "report.png"
    subprocess.run([browser, *flags, "--window-size=1200,2000", f"--screenshot={shot}", page], capture_output=True,
                   timeout=120)
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


BATCH_PROTOCOL = """name = "batch"
duration_s = 2.5

[starts]
noisy = 2

[[controllers]]
label = "CMA-ES reflex"
method = "cmaes"
speed = 1.2
params = "topologies/h0918_rs2.speed1.2.params.json"

[[controllers]]
label = "Falls"
method = "cmaes"
speed = 1.2
params = "topologies/h0918_rs2.hyfydy.params.json"

[[controllers]]
label = "Residual-Reflex RL"
method = "residual"
speed = 1.2
policy = "policies/residual_h0918_rs2_speed1.2"

[[conditions]]
name = "nominal"

[[conditions]]
name = "soleus 80%"
experiment = "weakness"
weakness = { soleus = 0.8 }
duration_s = 1.5

[[conditions]]
name = "push"
experiment = "push"
pushes = [{ force = 120, start = 0.5, duration = 0.1, period = 1.0 }]
methods = ["residual"]
"""


def test_batched_episodes_write_the_files_of_one_env_per_episode(tmp_path, monkeypatch):
    """The same plan run one env per episode (batch 1) and side by side (batch 8, envs refilled across
    controllers of a mode, conditions and starts): every episode's result and trajectory are the same, to the
    last bit (only its wall time and worker pid differ)."""
    from reflexdsl.protocol import parse_protocol, plan_episodes, run_plan
    from reflexdsl.trajectory import Trajectory

    monkeypatch.chdir(REPO)
    plan = plan_episodes(parse_protocol(BATCH_PROTOCOL))
    assert len(plan.unique()) == 3 * 2 * 3 + 3
    outs = {}
    for batch in (1, 8):
        outs[batch] = tmp_path / f"batch{batch}"
        stats = run_plan(plan, outs[batch], workers=1, progress=False, batch=batch)
        assert stats.ran == len(plan.unique()) and not stats.errors
    files = sorted(p.name for p in (outs[1] / "episodes").iterdir())
    assert files == sorted(p.name for p in (outs[8] / "episodes").iterdir()) and len(files) == 2 * 21
    fell = 0
    for name in files:
        one, many = outs[1] / "episodes" / name, outs[8] / "episodes" / name
        if name.endswith(".json"):
            a, b = json.loads(one.read_text()), json.loads(many.read_text())
            for result in (a, b):  # the digests cover the wall time and the .npz's zip timestamps
                assert result.pop("wall_s") > 0 and result.pop("pid") > 0
                assert len(result.pop("digest")) == len(result.pop("trajectory_sha256")) == 64
            assert a == b, name
            fell += a["fell"]
        else:
            a, b = Trajectory.load(one), Trajectory.load(many)
            assert {**a.meta, "source": None} == {**b.meta, "source": None}  # source: the file it was read from
            assert np.array_equal(a.time, b.time) and a.columns.keys() == b.columns.keys()
            assert all(np.array_equal(a.columns[k], b.columns[k]) for k in a.columns), name
    assert fell >= 2  # the falling controller's nominal episodes end early


def test_bad_batch_size(fails):
    fails(["protocol", "protocols/quick.toml", "--out", "/nonexistent/x", "--batch", "0"], 2,
          "argument --batch: must be a whole number between 1 and 1024, got 0")
