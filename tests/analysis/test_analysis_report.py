"""run_analysis outputs and the markdown tables in the layout of the paper's Tables 3-6."""

from __future__ import annotations

import json

import numpy as np
import pytest

from reflexdsl.analysis import format_table, gait_metrics, run_analysis
from reflexdsl.analysis.synthetic import synthetic_gait
from reflexdsl.errors import UserError


@pytest.fixture(scope="module")
def three_runs():
    good = synthetic_gait(speed_m_s=1.21, name="good")
    stiff = synthetic_gait(speed_m_s=1.3, shift_deg={"knee": -8.0}, left_shift_deg={"hip": 2.0}, name="stiff")
    slow = synthetic_gait(speed_m_s=0.79, stride_times_s=[1.2, 1.3, 1.25, 1.2, 1.3, 1.22, 1.28, 1.24, 1.3],
                          name="slow")
    return [good, stiff, slow]


def test_run_analysis_without_a_folder_returns_the_metrics(three_runs):
    result = run_analysis(three_runs, target_speed=[1.2, 1.2, 0.8])
    assert [r["label"] for r in result["runs"]] == ["good", "stiff", "slow"]
    assert result["reference"]["name"] == "bovi2011" and "files" not in result
    assert result["runs"][0] == {"label": "good", **gait_metrics(three_runs[0], target_speed=1.2)}


def test_run_analysis_writes_metrics_and_table(three_runs, tmp_path):
    result = run_analysis(three_runs, labels=["A", "B", "C"], out_dir=tmp_path, target_speed=1.2, figures=False)
    assert result["files"] == ["table.md", "metrics.json"]
    assert json.loads((tmp_path / "metrics.json").read_text()) == json.loads(json.dumps(result))
    assert (tmp_path / "table.md").read_text() == format_table(result)


def test_tables_follow_the_papers_layout(three_runs):
    text = format_table(run_analysis(three_runs, labels=["Good", "Stiff", "Slow"], target_speed=[1.2, 1.2, 0.8]))
    titles = ["paper Table 3", "paper Table 4", "paper Table 5", "paper Table 6a", "paper Table 6b"]
    assert [text.index(t) for t in titles] == sorted(text.index(t) for t in titles)
    assert "| v* (m/s) | Method | v̂ (m/s) | \\|Δv\\| (m/s) | L (m) | T (s) | N |" in text
    assert "| v* (m/s) | Method | v̂ (m/s) | Avg. | Hip | Knee | Ankle |" in text
    assert "| v* (m/s) | Method | Hip (deg) | Knee (deg) | Ankle (deg) | GRF (BW) |" in text
    assert "| v* (m/s) | Method | Time CV (%) | Length CV (%) |" in text
    assert "| Method | 0.8 m/s | 1.2 m/s |" in text  # GRF: methods by target speed
    assert "Residual-action" not in text
    speed_table = text.split("paper Table 3")[1].split("paper Table 4")[0]
    rows = [line for line in speed_table.splitlines() if line.startswith("| ") and "Method" not in line]
    # grouped by v* ascending, v* printed once per group, best |dv| bold within a group of several
    assert rows[1].startswith("| 0.8 | Slow | 0.79 | 0.01 |")
    assert rows[2].startswith("| 1.2 | Good | 1.21 | **0.01** |")
    assert rows[3].startswith("|  | Stiff | 1.30 | 0.10 |")


def test_a_single_metrics_dict_also_formats():
    m = gait_metrics(synthetic_gait(residual_amplitudes={"a1": 0.5}))
    text = format_table(m)
    assert "| – | synthetic | 1.20 | – |" in text  # no target speed: dashes
    assert "| v* (m/s) | Method | v̂ (m/s) | \\|Δv\\| (m/s) | RMS a1 |" in text


def test_residual_table_lists_every_channel(three_runs, with_columns):
    walk = three_runs[0]
    with_residuals = with_columns(walk, **{f"residual.a{i}": np.full_like(walk.time, 0.1 * i) for i in (1, 2, 3, 4)})
    text = format_table(run_analysis([with_residuals, walk], labels=["rr", "plain"]))
    assert "| RMS a1 | RMS a2 | RMS a3 | RMS a4 |" in text
    assert "0.100 | 0.200 | 0.300 | 0.400 |" in text and "| – | – | – | – |" in text


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"labels": ["only one"]}, "1 label(s) for 3 trajectories"),
    ({"target_speed": [1.0, 1.2]}, "2 target speeds for 3 trajectories"),
])
def test_mismatched_labels_or_speeds_are_usage_errors(three_runs, kwargs, message):
    with pytest.raises(UserError) as err:
        run_analysis(three_runs, **kwargs)
    assert message in err.value.message and err.value.exit_code == 2


def test_no_trajectories_is_a_usage_error():
    with pytest.raises(UserError, match="no trajectory to analyse"):
        run_analysis([])
