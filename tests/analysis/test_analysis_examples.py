"""Every examples/analysis_*.py runs and prints what it promises."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def run_example(name: str, out: Path) -> str:
    done = subprocess.run([sys.executable, str(EXAMPLES / name), "--out", str(out)], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    return done.stdout


def test_every_analysis_example_has_a_test():
    tested = {"analysis_synthetic_walk.py", "analysis_compare_runs.py", "analysis_custom_band.py"}
    assert {p.name for p in EXAMPLES.glob("analysis_*.py")} == tested


def test_synthetic_walk_example(tmp_path):
    out = run_example("analysis_synthetic_walk.py", tmp_path)
    assert "kinematic average 100.0, GRF 99.8" in out
    assert {"walk.sto", "metrics.json", "table.md", "gait_profiles.png", "gait_profiles.svg"} <= {
        p.name for p in tmp_path.iterdir()}


@pytest.mark.slow
def test_compare_runs_example(tmp_path):
    out = run_example("analysis_compare_runs.py", tmp_path)
    runs = json.loads((tmp_path / "metrics.json").read_text())["runs"]
    assert [(r["label"], r["target_speed_m_s"]) for r in runs] == [
        (label, v) for v in (0.8, 1.2) for label in ("human-like", "stiff knee", "irregular")]
    by_label = {(r["label"], r["target_speed_m_s"]): r for r in runs}
    assert by_label[("human-like", 1.2)]["score_avg"] > by_label[("stiff knee", 1.2)]["score_avg"]
    assert by_label[("irregular", 0.8)]["cv_stride_time_pct"] > 1.0
    assert "| 0.8 | human-like |" in out


def test_custom_band_example(tmp_path):
    out = run_example("analysis_custom_band.py", tmp_path)
    band = json.loads((tmp_path / "narrow_band.json").read_text())
    assert band["format"] == "reflexdsl-gait-band" and band["name"] == "bovi2011-x0.5"
    names = [json.loads((tmp_path / f / "metrics.json").read_text())["reference"]["name"] for f in ("shipped", "narrow")]
    assert names == ["bovi2011", "bovi2011-x0.5"]
    shipped, narrow = (json.loads((tmp_path / f / "metrics.json").read_text())["runs"][0] for f in ("shipped", "narrow"))
    assert shipped["score_hip"] == 100.0 and narrow["score_hip"] < 100.0
    assert "narrow   band: hip" in out
