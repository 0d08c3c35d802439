"""The shipped band and band-file validation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from reflexdsl.analysis import load_reference, shipped_references
from reflexdsl.analysis.reference import CHANNELS
from reflexdsl.errors import UserError


def test_the_shipped_band_is_bovi2011_with_101_points():
    bands = load_reference("bovi2011")
    assert shipped_references() == ["bovi2011"]
    assert bands.name == "bovi2011" and "Bovi" in bands.citation
    assert np.array_equal(bands.percent, np.arange(101.0))
    assert set(bands.bands) == set(CHANNELS)


def test_band_values_match_the_scone_template():
    bands = load_reference()
    # values of SCONE Studio's default.zml at 0 % (reflexdsl/data/SOURCES.md): hip [25.2, 40.8], knee [4.4, 11.5]
    assert (bands["hip_flexion_deg"].lower[0], bands["hip_flexion_deg"].upper[0]) == (25.2, 40.8)
    assert (bands["knee_flexion_deg"].lower[0], bands["knee_flexion_deg"].upper[0]) == (4.4, 11.5)
    assert bands["grf_vertical_bw"].upper[48] == 1.21 and bands["grf_vertical_bw"].lower[63] == 0.0


def test_the_ankle_offset_is_added_to_the_norm_once(band_doc):
    doc = band_doc
    ankle = doc["channels"]["ankle_dorsiflexion_deg"]
    assert ankle["offset"] == 20.0 and ankle["min"][0] == -25.1  # the file keeps SCONE's raw norm
    band = load_reference()["ankle_dorsiflexion_deg"]
    assert band.lower[0] == pytest.approx(-5.1) and band.upper[0] == pytest.approx(0.4)
    assert band.mean is not None and band.mean.max() == pytest.approx(12.5)  # plantar/dorsi peak of the note


def test_the_shipped_band_lies_inside_its_own_bounds():
    for band in load_reference().bands.values():
        assert np.all(band.lower <= band.mean) and np.all(band.mean <= band.upper)


def test_a_band_file_with_another_resolution_loads(band_doc, write_band):
    band_doc["name"] = "coarse"
    band_doc["cycle_percent"] = band_doc["cycle_percent"][::2]
    for entry in band_doc["channels"].values():
        for key in ("min", "mean", "max"):
            entry[key] = entry[key][::2]
    bands = load_reference(write_band(band_doc))
    assert bands.name == "coarse" and len(bands.percent) == 51
    assert bands["ankle_dorsiflexion_deg"].lower[1] == pytest.approx(-26.7 + 20.0)


def test_mean_and_offset_are_optional(band_doc, write_band):
    entry = band_doc["channels"]["hip_flexion_deg"]
    del entry["mean"], entry["offset"]
    band = load_reference(write_band(band_doc))["hip_flexion_deg"]
    assert band.mean is None and band.offset == 0.0


def broken(doc: dict, path: str, value) -> dict:
    *parents, last = path.split(".")
    target = doc
    for key in parents:
        target = target[key]
    if value is KeyError:
        del target[last]
    else:
        target[last] = value
    return doc


@pytest.mark.parametrize(("path", "value", "message"), [
    ("format", "scone-zml", '"format" must be "reflexdsl-gait-band"'),
    ("format_version", 2, '"format_version" must be 1'),
    ("cycle_percent", [0, 50, 40], "must increase strictly"),
    ("cycle_percent", [0, 50, 101], "within 0..100"),
    ("cycle_percent", "0..100", '"cycle_percent" must be a non-empty list of numbers'),
    ("channels.knee_flexion_deg", KeyError, "missing channel(s) knee_flexion_deg"),
    ("channels.hip_flexion", {"min": [0], "max": [1]}, "unknown channel(s) hip_flexion"),
    ("channels.hip_flexion_deg.max", [1.0] * 100, "channels.hip_flexion_deg.max has 100 values, cycle_percent has 101"),
    ("channels.hip_flexion_deg.min", [0.0] * 50 + ["x"] + [0.0] * 50, '"channels.hip_flexion_deg.min"[50] is'),
    ("channels.hip_flexion_deg.min", [99.0] * 101, "channels.hip_flexion_deg: min > max at 0 %"),
    ("channels.grf_vertical_bw.offset", "20", "channels.grf_vertical_bw.offset must be a finite number"),
])
def test_a_broken_band_file_is_a_clear_message(band_doc, write_band, path, value, message):
    file = write_band(broken(band_doc, path, value))
    with pytest.raises(UserError) as err:
        load_reference(file)
    assert message in err.value.message and str(file) in err.value.message
    assert err.value.exit_code == 1


def test_invalid_json_names_line_and_column(tmp_path):
    file = tmp_path / "band.json"
    file.write_text('{\n  "format": "reflexdsl-gait-band",\n  "format_version": 1,,\n}')
    with pytest.raises(UserError) as err:
        load_reference(file)
    assert f"{file}:3:" in err.value.message and "not valid JSON" in err.value.message
    assert err.value.exit_code == 1


def test_a_band_file_that_is_not_an_object(write_band, tmp_path):
    file = tmp_path / "list.json"
    file.write_text(json.dumps([1, 2]))
    with pytest.raises(UserError, match="a band file is a JSON object"):
        load_reference(file)


def test_an_unknown_band_name_lists_the_shipped_ones():
    with pytest.raises(UserError) as err:
        load_reference("schwartz2008")
    assert "unknown reference band 'schwartz2008'" in err.value.message and "bovi2011" in err.value.hint
    assert err.value.exit_code == 2


def test_a_missing_band_file(tmp_path):
    with pytest.raises(UserError) as err:
        load_reference(tmp_path / "nope.json")
    assert "no such band file" in err.value.message and err.value.exit_code == 1
