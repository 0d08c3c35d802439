"""`reflexdsl bench env` runs its four loops and reports them; bad options are refused. No timed asserts: the
numbers are for docs/PERFORMANCE.md, not for the test."""

from __future__ import annotations

import re

import numpy as np
import pytest
from envs_support import PARAMS, TOPOLOGY, make_env
from reflexdsl.envs import bench

from reflexdsl.cli import main


def test_bench_env_reports_every_loop_and_the_targets(capsys):
    code = main(["bench", "env", "--topology", str(TOPOLOGY), "--params", str(PARAMS), "--steps", "60",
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
    assert re.search(r"target \(issue 3\): env reflex >= 0\.7x raw -> [\d.]+x (met|MISSED); >= 50x realtime", out)
    assert "machine: " in out and "breakdown, microseconds per control step" in out


def test_replayed_states_are_the_walkers_states():
    """The raw loop steps exactly the states (and controls) the reflex walker visits: replaying state k
    reproduces state k + 1."""
    import mujoco

    env = make_env(duration_s=100)
    states, spec = bench._record_states(env, 80)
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
