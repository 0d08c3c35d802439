"""Fixtures for the gait-analysis tests."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from reflexdsl.trajectory import Trajectory


@pytest.fixture
def band_doc() -> dict:
    """The shipped reference band document (a fresh copy per test: tests may change it)."""
    text = resources.files("reflexdsl").joinpath("data", "gait_reference_bovi2011.json").read_text()
    return json.loads(text)


@pytest.fixture
def write_band(tmp_path: Path):
    def write(doc: dict, name: str = "band.json") -> Path:
        path = tmp_path / name
        path.write_text(json.dumps(doc))
        return path

    return write


def _with_columns(traj: Trajectory, drop: tuple[str, ...] = (), meta: dict | None = None,
                  **columns: np.ndarray) -> Trajectory:
    new = {k: v.copy() for k, v in traj.columns.items() if k not in drop}
    new.update(columns)
    return Trajectory(traj.time.copy(), new, dict(meta if meta is not None else traj.meta))


@pytest.fixture(scope="session")
def with_columns():
    """`with_columns(traj, drop=(), meta=None, **columns)`: a copy of `traj` with some columns replaced, added or
    dropped (and its metadata replaced when `meta` is given)."""
    return _with_columns
