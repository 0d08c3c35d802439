"""`reflexdsl bench kernel` reports the kernel and the interpreter at each batch size (a table, or JSON); bad
options are refused. No timed asserts."""

from __future__ import annotations

import json

import pytest

from reflexdsl.cli import main


def test_bench_kernel_json_has_every_batch_and_variant(capsys, repo_root):
    topology = str(repo_root / "topologies" / "h0918_rs2.reflex")
    assert main(["bench", "kernel", "--topology", topology, "--envs", "1,4", "--repeats", "1", "--budget", "0.01",
                 "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["bench"] == "kernel" and report["topology"] == "h0918_rs2" and report["terms"] > 0
    rows = [(row["n_envs"], row["variant"]) for row in report["rows"]]
    assert rows == [(1, "kernel"), (1, "kernel+residual"), (4, "kernel"), (4, "kernel+residual"), (1, "interpreter")]
    for row in report["rows"]:
        assert row["us_per_env_step"] == pytest.approx(row["us_per_step"] / row["n_envs"])
        assert (row["vs_interpreter"] is None) == (row["variant"] == "interpreter")


def test_bench_kernel_table(capsys, repo_root):
    topology = str(repo_root / "topologies" / "h0918_rs2.reflex")
    assert main(["bench", "kernel", "--topology", topology, "--envs", "2", "--repeats", "1", "--budget", "0.01"]) == 0
    out = capsys.readouterr().out
    assert "machine: " in out and "× interpreter" in out
    assert [line.split()[:2] for line in out.splitlines() if line.strip().startswith(("1 ", "2 "))] == [
        ["2", "kernel"], ["2", "kernel+residual"], ["1", "interpreter"]]


@pytest.mark.parametrize(("argv", "message"), [
    (["--envs", "one"], "--envs must be comma-separated integers"),
    (["--envs", "0"], "--envs needs positive batch sizes"),
    (["--repeats", "0"], "--repeats and --budget must be positive"),
])
def test_bench_kernel_bad_options(fails, argv, message):
    fails(["bench", "kernel", *argv], 2, message)
