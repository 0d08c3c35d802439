"""Helpers for the gait-analysis tests (a uniquely named module, importable beside the tests)."""

from __future__ import annotations

import json
from importlib import resources

import numpy as np

from reflexdsl.trajectory import Trajectory


def with_columns(traj: Trajectory, drop: tuple[str, ...] = (), meta: dict | None = None,
                 **columns: np.ndarray) -> Trajectory:
    """A copy of `traj` with some columns replaced, added or dropped."""
    new = {k: v.copy() for k, v in traj.columns.items() if k not in drop}
    new.update(columns)
    return Trajectory(traj.time.copy(), new, dict(meta if meta is not None else traj.meta))


def shipped_band_document() -> dict:
    text = resources.files("reflexdsl").joinpath("data", "gait_reference_bovi2011.json").read_text()
    return json.loads(text)
