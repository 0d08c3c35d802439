"""`reflexdsl analyze` end to end, and the mistakes a user will type."""

from __future__ import annotations

import json

import numpy as np
import pytest

from reflexdsl.analysis.synthetic import synthetic_gait
from reflexdsl.cli import main


@pytest.fixture(scope="module")
def walks(tmp_path_factory):
    folder = tmp_path_factory.mktemp("walks")
    fast = synthetic_gait(speed_m_s=1.2, residual_amplitudes={"a1": 0.4, "a3": 0.9}, name="fast")
    slow = synthetic_gait(speed_m_s=0.8, stride_time_s=1.25, left_shift_deg={"knee": 2.0}, name="slow")
    return fast.save(folder / "fast.sto"), slow.save(folder / "slow.npz")


def test_analyze_two_runs_end_to_end(walks, tmp_path, capsys):
    out = tmp_path / "analysis"
    code = main(["analyze", str(walks[0]), str(walks[1]), "--labels", "Reflex 1.2", "Reflex 0.8",
                 "--speed", "1.2", "0.8", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "paper Table 3" in captured.out and "| 0.8 | Reflex 0.8 | 0.80 | 0.00 | 1.00 | 1.25 |" in captured.out
    assert "RMS a3" in captured.out and f"to {out}" in captured.err
    metrics = json.loads((out / "metrics.json").read_text())
    assert [r["label"] for r in metrics["runs"]] == ["Reflex 1.2", "Reflex 0.8"]
    assert metrics["runs"][1]["dy_knee_deg"] == pytest.approx(2.0, abs=1e-6)
    assert metrics["runs"][0]["residual_rms"]["a3"] == pytest.approx(0.9 / np.sqrt(2), rel=1e-3)
    for stem in ("gait_profiles", "scores", "symmetry", "residual_rms"):
        assert (out / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert "<svg" in (out / f"{stem}.svg").read_text()[:500]
    assert (out / "table.md").read_text().strip() in captured.out


def test_analyze_without_figures_and_with_a_band_file(walks, tmp_path, capsys, band_doc, write_band):
    band_doc["name"] = "my-band"
    code = main(["analyze", str(walks[0]), "--reference", str(write_band(band_doc)), "--skip-first", "0",
                 "--skip-last", "0", "--no-figures", "--out", str(tmp_path / "o")])
    assert code == 0
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert metrics["reference"]["name"] == "my-band" and metrics["runs"][0]["n_cycles"] == 23
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["metrics.json", "table.md"]
    assert "Reference band: my-band" in capsys.readouterr().out


def run_error(args, capsys) -> tuple[int, str]:
    code = main(["analyze", *args])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, err


def test_a_missing_file(tmp_path, capsys):
    code, err = run_error([str(tmp_path / "nope.sto"), "--out", str(tmp_path)], capsys)
    assert code == 1 and "nope.sto: no such file" in err


def test_an_unknown_suffix(tmp_path, capsys):
    path = tmp_path / "walk.csv"
    path.write_text("time,x\n0,1\n")
    code, err = run_error([str(path), "--out", str(tmp_path)], capsys)
    assert code == 2 and "unknown trajectory format" in err


def test_a_file_that_is_not_a_trajectory(tmp_path, capsys):
    path = tmp_path / "walk.sto"
    path.write_text("this is not a storage file\n")
    code, err = run_error([str(path), "--out", str(tmp_path)], capsys)
    assert code == 1 and "no 'endheader' line" in err


def test_a_walk_without_heel_strikes(tmp_path, capsys, with_columns):
    walk = synthetic_gait()
    path = with_columns(walk, grf_r_y=np.zeros_like(walk.time)).save(tmp_path / "fallen.sto")
    code, err = run_error([str(path), "--out", str(tmp_path / "o")], capsys)
    assert code == 1 and "error: no heel strike in" in err and "right foot" in err and "hint:" in err


def test_a_walk_too_short_to_analyse(tmp_path, capsys):
    path = synthetic_gait(n_strides=2).save(tmp_path / "short.npz")
    code, err = run_error([str(path), "--out", str(tmp_path / "o")], capsys)
    assert code == 1 and "too few gait cycles" in err


def test_a_walk_missing_columns(tmp_path, capsys, with_columns):
    path = with_columns(synthetic_gait(), drop=("ankle_angle_r",)).save(tmp_path / "partial.sto")
    code, err = run_error([str(path), "--out", str(tmp_path / "o")], capsys)
    assert code == 1 and "lacks column(s) ankle_angle_r" in err


@pytest.mark.parametrize(("extra", "message"), [
    (["--labels", "a", "b"], "--labels gives 2 name(s) for 1 trajectories"),
    (["--speed", "1.0", "1.2"], "--speed gives 2 value(s) for 1 trajectories"),
    (["--speed", "-1"], "--speed must be positive"),
    (["--skip-first", "-1"], "--skip-first must be >= 0"),
    (["--reference", "nosuchband"], "unknown reference band 'nosuchband'"),
])
def test_usage_mistakes_exit_2(walks, tmp_path, capsys, extra, message):
    code, err = run_error([str(walks[0]), "--out", str(tmp_path / "o"), *extra], capsys)
    assert code == 2 and message in err


def test_a_broken_band_file_exits_1(walks, tmp_path, capsys):
    band = tmp_path / "band.json"
    band.write_text('{"format": "reflexdsl-gait-band"')
    code, err = run_error([str(walks[0]), "--reference", str(band), "--out", str(tmp_path / "o")], capsys)
    assert code == 1 and "not valid JSON" in err


def test_out_is_required(walks, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["analyze", str(walks[0])])
    assert exc.value.code == 2 and "--out" in capsys.readouterr().err
