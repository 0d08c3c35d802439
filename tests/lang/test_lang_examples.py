"""Every examples/lang_*.py runs to completion (each is a small, self-checking script)."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted((ROOT / "examples").glob("lang_*.py"))


def test_examples_exist():
    assert {p.name for p in EXAMPLES} >= {"lang_write_topology.py", "lang_residual_slots.py",
                                         "lang_replay_sensors.py", "lang_record_sensors.py"}


def replay_difference(stdout: str, label: str) -> float:
    """The max |Δu| the replay example printed after `label`."""
    match = re.search(re.escape(label) + r": max \|Δu\| = (\S+)", stdout)
    assert match, stdout
    return float(match.group(1))


@pytest.mark.promise("bound")
@pytest.mark.parametrize("script", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_runs(script, tmp_path):
    args = {"lang_write_topology": [str(tmp_path)], "lang_record_sensors": [str(tmp_path / "rec.npz"), "0.2"]}
    result = subprocess.run([sys.executable, str(script), *args.get(script.stem, [])], cwd=ROOT, capture_output=True,
                            text=True, timeout=300, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    if script.stem == "lang_replay_sensors":
        # promise "bound" (docs/RELIABILITY.md): the recording was made on another processor, whose numpy may
        # round the last bit differently (1.1e-16 seen on AMD EPYC against 0 on Intel); a real change is ≥ 1e-6
        for label in ("kernel vs reference interpreter", "kernel vs the recorded excitations"):
            assert replay_difference(result.stdout, label) <= 1e-12, result.stdout
    if script.stem == "lang_write_topology":
        assert (tmp_path / "ankle_demo.png").stat().st_size > 10_000
