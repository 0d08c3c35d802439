"""`reflexdsl bench eval` runs evaluate's episodes both ways and reports them (a table, or JSON), with the verdict
that the episodes are the same; bad options are refused. No timed asserts."""

from __future__ import annotations

import json
import re
from pathlib import Path

from reflexdsl.cli import main

REPO = Path(__file__).resolve().parents[2]
POLICY = str(REPO / "policies" / "residual_h0918_rs2_speed1.2")


def test_bench_eval_reports_both_loops_and_that_the_episodes_agree(capsys):
    assert main(["bench", "eval", "--policy", POLICY, "--episodes", "2", "--duration", "0.5", "--repeats", "1",
                 "--batch", "3,64"]) == 0
    out = capsys.readouterr().out
    rows = re.findall(r"^(one env \(evaluate --no-batch\)|vector env, N = \d+)\s+(\d+)\s+([\d,]+)\s+([\d.]+)x$", out,
                      flags=re.M)
    assert [(name, int(n)) for name, n, *_ in rows] == [("one env (evaluate --no-batch)", 1),
                                                         ("vector env, N = 3", 3), ("vector env, N = 4", 4)]
    assert rows[0][3] == "1.00" and all(float(rate.replace(",", "")) > 0 for *_, rate, _ in rows)
    assert "same episodes as one env at a time, to the last bit: yes" in out and "machine: " in out


def test_bench_eval_json(capsys):
    assert main(["bench", "eval", "--policy", POLICY, "--episodes", "1", "--duration", "0.25", "--repeats", "1",
                 "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["bench"] == "eval" and report["same_results"] is True and report["episodes"] == 1
    one, vector = report["rows"]
    assert one["n_envs"] == 1 and vector["n_envs"] == 2 and one["control_steps"] == vector["control_steps"] == 100
    assert vector["vs_one_env"] == vector["rate"] / one["rate"]


def test_bench_eval_bad_options(fails, tmp_path):
    fails(["bench", "eval", "--batch", "0"], 2, "--batch must list vector env sizes in [1, 1024]")
    fails(["bench", "eval", "--batch", "x"], 2, "--batch must list vector env sizes")
    fails(["bench", "eval", "--episodes", "0"], 2, "--episodes must be a whole number in [1, 1000]")
    fails(["bench", "eval", "--duration", "0"], 2, "--duration must be in [0.025, 600] s")
    fails(["bench", "eval", "--policy", str(tmp_path / "none")], 1, "no such policy file or run directory")
