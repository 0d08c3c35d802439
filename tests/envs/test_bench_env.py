"""`reflexdsl bench env` runs its four loops and reports them (a table, or JSON); bad options are refused. No
timed asserts: the numbers are for docs/PERFORMANCE.md, not for the test; the verdict on a goal is tested on
given numbers, both ways."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from reflexdsl.bench import env as bench
from reflexdsl.cli import main


def test_bench_env_reports_every_loop_and_the_targets(capsys, topology_path, params_path):
    code = main(["bench", "env", "--topology", str(topology_path), "--params", str(params_path), "--steps", "60",
                 "--repeats", "1", "--breakdown"])
    out, err = capsys.readouterr()
    assert code == 0, err
    rows = {}
    for line in out.splitlines():
        m = re.match(r"^(raw mj_step \(replayed states\)|walker loop \(reflex\)|env, reflex mode|"
                     r"env, residual mode \(a = 0\.5\))\s+([\d,]+)\s+([\d.]+)x\s+([\d.]+)\s+([\d.]+)$", line)
        if m:
            rows[m.group(1)] = [float(g.replace(",", "")) for g in m.groups()[1:]]
    assert len(rows) == 4, out
    raw_rate = rows["raw mj_step (replayed states)"][0]
    for rate, realtime, ratio, contacts in rows.values():
        assert rate > 0 and realtime == pytest.approx(rate * 0.005, rel=0.01, abs=0.1)
        assert ratio == pytest.approx(rate / raw_rate, abs=0.01)
        assert 0.5 < contacts < 4  # an upright walker: one or two feet, heel and toe spheres
    verdict = re.search(r"^env reflex vs raw ([\d.]+)x \(goal >= 0\.7x: (met|missed)\); realtime ([\d.]+)x "
                        r"\(goal >= 50x: (met|missed)\)$", out, flags=re.M)
    assert verdict, out
    ratio, ratio_verdict, realtime, realtime_verdict = verdict.groups()
    # the printed verdicts follow the printed numbers (either way: the test does not time anything)
    assert float(ratio) == pytest.approx(rows["env, reflex mode"][2], abs=0.011)  # both rounded for print
    assert float(realtime) == pytest.approx(rows["env, reflex mode"][1], abs=0.06)
    assert ratio_verdict == ("met" if float(ratio) >= 0.7 else "missed")
    assert realtime_verdict == ("met" if float(realtime) >= 50 else "missed")
    assert "issue" not in out
    assert "machine: " in out and "breakdown, microseconds per control step" in out


def test_bench_env_json_holds_the_rows_and_the_ratios(capsys, topology_path, params_path):
    assert main(["bench", "env", "--topology", str(topology_path), "--params", str(params_path), "--steps", "30",
                 "--repeats", "1", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["bench"] == "env" and report["steps"] == 30 and report["machine"]["cpus"] >= 1
    rows = {row["name"]: row for row in report["rows"]}
    assert list(rows) == [bench.RAW, bench.WALKER, bench.REFLEX, "env, residual mode (a = 0.5)"]
    assert rows[bench.RAW]["vs_raw"] == 1.0
    raw_rate = rows[bench.RAW]["rate"]
    for row in rows.values():  # measured columns present, finite and positive; the ratios computed from them
        assert row["control_steps"] >= 30 and math.isfinite(row["seconds"]) and row["seconds"] > 0
        assert row["rate"] == pytest.approx(row["control_steps"] / row["seconds"], rel=1e-12)
        assert row["realtime"] == pytest.approx(row["rate"] * report["control_dt_ms"] / 1e3, rel=1e-12)
        assert row["vs_raw"] == pytest.approx(row["rate"] / raw_rate, rel=1e-12)
        assert 0.5 < row["mean_contacts"] < 4  # an upright walker: one or two feet, heel and toe spheres
    ratios = {r["name"]: r for r in report["ratios"]}
    assert ratios["env reflex vs raw"]["value"] == rows[bench.REFLEX]["vs_raw"]
    assert ratios["realtime"]["value"] == rows[bench.REFLEX]["realtime"]
    assert report["breakdown"] is None and report["profile"] is None


@pytest.mark.parametrize(("value", "met"), [(0.69, False), (0.7, True), (0.9, True)])
def test_a_goal_is_met_only_at_or_above_it(value, met):
    assert bench.Ratio("env reflex vs raw", value, bench.GOALS["env reflex vs raw"]).met is met


def test_replayed_states_are_the_walkers_states(make_env):
    """The raw loop steps exactly the states (and controls) the reflex walker visits: replaying state k
    reproduces state k + 1."""
    import mujoco

    env = make_env(duration_s=100)
    states, spec = bench.record_states(env, 80)
    m, d = env.walker.model, env.walker.data
    qpos = mujoco.mjtState.mjSTATE_QPOS
    stepped, recorded = (np.zeros(mujoco.mj_stateSize(m, qpos)) for _ in range(2))
    for k in (0, 40, 78):
        mujoco.mj_setState(m, d, states[k], spec)
        mujoco.mj_step(m, d, nstep=env.walker.substeps)
        mujoco.mj_getState(m, d, stepped, qpos)
        mujoco.mj_setState(m, d, states[k + 1], spec)
        mujoco.mj_getState(m, d, recorded, qpos)
        np.testing.assert_array_equal(stepped, recorded)
    assert len(states) == 80 and np.isfinite(states).all()


@pytest.mark.parametrize(("argv", "code", "message"), [
    (["--steps", "5"], 2, "--steps must be at least 10"),
    (["--repeats", "0"], 2, "--repeats must be at least 1"),
    (["--action", "1.5"], 2, "--action must lie in [-1, 1]"),
    (["--topology", "no/such.reflex"], 1, "no/such.reflex: no such topology file"),
    (["--params", "no/such.json"], 1, "no/such.json: no such parameter file"),
])
def test_bench_env_bad_options(capsys, argv, code, message):
    assert main(["bench", "env", *argv]) == code
    out, err = capsys.readouterr()
    assert message in err and "Traceback" not in out + err


def test_bench_env_batch_reports_each_batch_size(capsys, topology_path, params_path):
    code = main(["bench", "env", "--topology", str(topology_path), "--params", str(params_path), "--steps", "40",
                 "--repeats", "1", "--batch", "1,2,16"])
    out, err = capsys.readouterr()
    assert code == 0, err
    rows = {}
    for line in out.splitlines():
        m = re.match(r"^\s*(\d+)\s+([\d,]+)\s+([\d,]+)\s+([\d,]+)\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)x\s+([\d.]+)$", line)
        if m:
            rows[int(m.group(1))] = [float(g.replace(",", "")) for g in m.groups()[1:]]
    assert sorted(rows) == [1, 2, 16], out
    for walker, raw, rollout, vs_raw, rollout_vs_raw, _vs_walker, contacts in rows.values():
        assert vs_raw == pytest.approx(walker / raw, abs=0.01) and rollout_vs_raw == pytest.approx(rollout / raw, abs=0.01)
        assert 0.5 < contacts < 4
    verdict = re.search(r"^batched walker vs raw at N = 16 ([\d.]+)x \(goal >= 0\.9x: (met|missed)\); "
                        r"highest throughput at N = (\d+)$", out, flags=re.M)
    assert verdict, out
    assert verdict.group(2) == ("met" if float(verdict.group(1)) >= 0.9 else "missed")
    assert int(verdict.group(3)) == max(rows, key=lambda n: rows[n][0])


def test_bench_env_batch_json(capsys, topology_path, params_path):
    assert main(["bench", "env", "--topology", str(topology_path), "--params", str(params_path), "--steps", "20",
                 "--repeats", "1", "--batch", "3", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["bench"] == "env --batch" and report["ratios"] == []  # no N = 16: no verdict
    (row,) = report["rows"]
    assert row["n_envs"] == 3 and row["env_steps"] >= 20 and row["vs_raw"] == row["walker_rate"] / row["raw_rate"]
    assert report["best_n"] == 3 and report["walker_rate"] > 0


def test_batch_states_replay_the_batched_walkers_steps(topology_path, params_path):
    """The raw loop of `--batch` steps exactly the states and controls the batched walker visits."""
    import mujoco

    import reflexdsl
    from reflexdsl.envs.batch_walker import BatchWalker

    topo = reflexdsl.load(topology_path)
    kernel = reflexdsl.compile(topo, dt=0.005, n_envs=2, per_env_params=True)
    reflexdsl.read_params(params_path, topo).apply(kernel)
    walkers = BatchWalker(kernel)
    states = bench._BatchStates(walkers, 30, bench._BatchInit(0.01, 2))
    m, d = walkers.models[0], mujoco.MjData(walkers.models[0])
    qpos = mujoco.mjtState.mjSTATE_QPOS
    stepped, recorded = (np.zeros(mujoco.mj_stateSize(m, qpos)) for _ in range(2))
    for k in (0, 10, 28):
        (envs, now), (later_envs, later) = states.calls[k], states.calls[k + 1]
        for i, e in enumerate(envs):
            mujoco.mj_setState(m, d, now[i], states.spec)
            mujoco.mj_step(m, d, nstep=5)
            mujoco.mj_getState(m, d, stepped, qpos)
            mujoco.mj_setState(m, d, later[later_envs.index(e)], states.spec)
            mujoco.mj_getState(m, d, recorded, qpos)
            np.testing.assert_array_equal(stepped, recorded)


@pytest.mark.parametrize("value", ["0", "a,b", "4,4", ""])
def test_bench_env_batch_bad_sizes(capsys, value):
    assert main(["bench", "env", "--batch", value]) == 2
    out, err = capsys.readouterr()
    assert "--batch must list distinct positive batch sizes" in err and "Traceback" not in out + err
