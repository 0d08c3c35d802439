"""`reflexdsl bench train` reports one row per configuration (a table, or JSON); bad options are refused. No
timed asserts."""

from __future__ import annotations

import json
import re

import pytest

from reflexdsl.cli import main


@pytest.mark.slow
def test_bench_train_reports_every_configuration(capsys):
    assert main(["bench", "train", "--env-id", "Pendulum-v1", "--steps", "2000", "--envs", "1,2",
                 "--vector", "sync,async", "--schedule", "rounds"]) == 0
    out = capsys.readouterr().out
    assert "machine: " in out and "steps/s" in out
    rows = re.findall(r"^\s+(\d+)\s+(sync|async)\s+(rounds)\s+1\s+(\d+)\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)",
                      out, flags=re.M)
    # async needs 2+ envs: 1 sync, 2 sync, 2 async
    assert [r[:3] for r in rows] == [("1", "sync", "rounds"), ("2", "sync", "rounds"), ("2", "async", "rounds")]
    for _, _, _, steps_per_s, sim, act, update in rows:
        assert int(steps_per_s) > 0 and 0 < float(sim) + float(act) + float(update) <= 100.5


def test_bench_train_json(capsys):
    assert main(["bench", "train", "--env-id", "Pendulum-v1", "--steps", "2000", "--envs", "1",
                 "--vector", "sync", "--schedule", "rounds", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["bench"] == "train" and report["steps"] == 2000 and "torch" in report["machine"]
    (row,) = report["rows"]
    assert (row["envs"], row["vector"], row["schedule"], row["threads"]) == (1, "sync", "rounds", 1)
    assert row["steps_per_s"] > 0 and row["ms_per_minibatch"] > 0


def test_bench_train_breakdown_times_every_phase_beside_the_reference(capsys):
    assert main(["bench", "train", "--env-id", "Pendulum-v1", "--steps", "2000", "--envs", "1", "--vector", "sync",
                 "--schedule", "rounds", "--breakdown", "--breakdown-updates", "2", "--breakdown-rounds", "1",
                 "--json"]) == 0
    breakdown = json.loads(capsys.readouterr().out)["breakdown"]
    assert (breakdown["obs_dim"], breakdown["act_dim"], breakdown["batch_size"]) == (3, 1, 256)
    assert breakdown["identical"] is True
    assert breakdown["update_ms"] > 0 and breakdown["reference_ms"] > 0
    phases = breakdown["phases_ms"]
    assert {"replay sample", "critic target", "actor target", "m-step", "polyak"} <= set(phases)
    assert sum(phases.values()) == pytest.approx(breakdown["update_ms"], rel=0.05)


@pytest.mark.parametrize("argv, message", [
    (["--envs", "one"], "comma-separated whole numbers"),
    (["--vector", "threads"], "--vector takes some of sync, async, batch"),
    (["--steps", "100"], "--steps must be at least 2000"),
    (["--breakdown", "--breakdown-rounds", "0"], "--breakdown-updates and --breakdown-rounds must be positive"),
])
def test_bench_train_bad_options(capsys, argv, message):
    assert main(["bench", "train", *argv]) == 2
    assert message in capsys.readouterr().err
