"""Fixtures for the gait-analysis tests."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from analysis_helpers import shipped_band_document


@pytest.fixture
def band_doc() -> dict:
    return shipped_band_document()


@pytest.fixture
def write_band(tmp_path: Path):
    def write(doc: dict, name: str = "band.json") -> Path:
        path = tmp_path / name
        path.write_text(json.dumps(doc))
        return path

    return write
