"""CMA-ES over a speed family (`optimize --family`): its search space, its episodes (several target speeds, a
schedule whose parameters follow the target), the family file it writes, and its bad inputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import reflexdsl
from reflexdsl.cli import main
from reflexdsl.lang.tools.paramfile import read_family
from reflexdsl.optimize.objective import (
    EpisodeSettings,
    FamilySettings,
    SearchSpace,
    candidate_jobs,
    run_episodes,
)

REPO = Path(__file__).resolve().parents[2]
TOPOLOGY = REPO / "topologies" / "h0918_rs2.reflex"
FAMILY = REPO / "topologies" / "h0918_rs2.speeds.params.json"


@pytest.fixture(scope="module")
def topo():
    return reflexdsl.load(TOPOLOGY)


def _space(topo, knots, free):
    kernel = reflexdsl.compile(topo)
    family = read_family(FAMILY, topo)
    starts = []
    for v in knots:
        kernel.params = family.vector(v)
        at = family.start(v)
        starts.append(SearchSpace.from_kernel(kernel, at["init_offsets"], at["pelvis_height_offset"]).x0)
    return SearchSpace.for_family(SearchSpace.from_kernel(kernel), knots, starts, free), family


def test_a_family_space_is_one_block_per_knot_and_holds_the_knots_not_free(topo):
    space, family = _space(topo, (0.6, 0.8, 1.0), (0.6,))
    size = len(space.names) // 3
    assert space.names[0].startswith("0.6/") and space.names[size].startswith("0.8/") and space.knots == (0.6, 0.8, 1.0)
    assert (space.std[:size] > 0).any() and (space.std[size:] == 0).all()
    parts = space.split_family(space.x0)
    assert (parts[1][0] == family.knots[0].values).all() and (parts[0][0] == parts[1][0]).all()  # 0.6: the 0.8 knot
    assert parts[2][1] == family.knots[1].init_offsets


def test_family_episodes_run_at_each_speed_and_follow_a_schedule(topo):
    from reflexdsl.envs.batch_walker import BatchWalker

    space, family = _space(topo, (0.8, 1.0, 1.2), (0.8, 1.0, 1.2))
    settings = EpisodeSettings(duration_s=2.6, n_initial_states=1, family=FamilySettings(
        knots=(0.8, 1.0, 1.2), free=(0.8, 1.0, 1.2), speeds=(0.9, 1.2), schedules=("0.8@0,1.2@0.5~0.5",)))
    jobs, n_plain = candidate_jobs(space, settings, space.x0, 0, 4)
    assert n_plain == len(jobs) == 3
    assert [j.target_speed for j in jobs] == [0.9, 1.2, 0.8] and jobs[2].schedule is not None
    np.testing.assert_allclose(jobs[0].params, family.vector(0.9), atol=1e-12)
    kernel = reflexdsl.compile(topo, n_envs=3, per_env_params=True)
    walkers = BatchWalker(kernel)
    results = run_episodes(walkers, jobs, settings)
    assert (kernel.params[2] == family.knots[-1].values).all()  # the scheduled episode ended on the 1.2 knot
    assert all(r["survived"] for r in results) and all(np.isfinite(r["cost"]) for r in results)
    # the plain episodes are scored against their own target
    assert results[1]["terms"]["speed"] == pytest.approx(20 * abs(results[1]["speed"] - 1.2))


def test_optimize_family_writes_a_family_file(tmp_path, capsys):
    out = tmp_path / "f.speeds.params.json"
    code = main(["optimize", str(TOPOLOGY), "--family", "0.8,1.0,1.2", "--free-knots", "0.8", "--init", str(FAMILY),
                 "--family-speeds", "0.8", "--family-schedule", "0.8@0,1.0@0.5", "--generations", "1",
                 "--popsize", "4", "--workers", "1", "--episode", "1.5", "--initial-states", "1", "--no-progress",
                 "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    written, start = read_family(out, reflexdsl.load(TOPOLOGY)), read_family(FAMILY, reflexdsl.load(TOPOLOGY))
    assert written.speeds == (0.8, 1.0, 1.2)
    assert (written.knots[1].values == start.knots[1].values).all()  # held knots keep their start values
    assert (written.knots[2].values == start.knots[2].values).all()
    record = json.loads(out.read_text())["extra"]["optimization"]
    assert record["episode_settings"]["family"]["free"] == [0.8] and record["validated"]["choice"]


@pytest.mark.parametrize("args, message", [
    (["--speed", "1.0", "--family", "0.8,1.0"], "exclude each other"),
    (["--family", "1.0,0.8"], "distinct and ascending"),
    (["--family", "0.8,x"], "expected speeds"),
    (["--family", "0.8,1.0", "--free-knots", "0.9"], "is not a knot"),
    (["--family", "0.8,1.0", "--family-schedule", "0.8@0,1.2@2"], "outside the family's knots"),
    (["--family", "0.8,1.0", "--family-schedule", "0.8@0,1.0@20"], "not before the end"),
    (["--free-knots", "0.8", "--speed", "1.0"], "needs --family"),
    (["--family", "0.8,1.0", "--slot-ou-std", "0.1", "--perturbed-states", "1"], "not supported with --family"),
    ([], "--speed is required")])
def test_bad_family_options_exit_2(tmp_path, capsys, args, message):
    assert main(["optimize", str(TOPOLOGY), "--out", str(tmp_path / "x.params.json"), *args]) == 2
    assert message in capsys.readouterr().err
