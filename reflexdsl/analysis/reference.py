"""Human reference bands for gait scoring: the shipped Bovi et al. 2011 band and user band files.

A band file (docs/ANALYSIS.md, "Band file format") gives, for each scored channel, lower and upper
bounds at sample points of the gait cycle (0 % = ipsilateral heel strike, 100 % = the next one), in
the scoring convention: hip flexion +, knee flexion +, ankle dorsiflexion + (deg), vertical GRF in
body weights. A channel's `offset` is added to its min/mean/max when the band is read; it is SCONE's
`norm_offset`, which puts a norm whose angle zero differs from the model's (the Bovi ankle: +20 deg)
into the model's convention.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from reflexdsl.errors import UserError
from reflexdsl.fileio import read_input

BAND_FORMAT = "reflexdsl-gait-band"
BAND_FORMAT_VERSION = 1
CHANNELS = ("hip_flexion_deg", "knee_flexion_deg", "ankle_dorsiflexion_deg", "grf_vertical_bw")
SHIPPED = {"bovi2011": "gait_reference_bovi2011.json"}
MAX_BAND_BYTES = 16 << 20  # a band file is a few hundred kilobytes of JSON
DEFAULT_REFERENCE = "bovi2011"


@dataclass(frozen=True)
class Band:
    """One channel's reference range, offset already applied."""

    channel: str
    percent: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    mean: np.ndarray | None
    offset: float


@dataclass(frozen=True)
class ReferenceBands:
    name: str
    title: str
    citation: str
    origin: str  # "shipped" or the band file's path
    percent: np.ndarray
    bands: dict[str, Band]

    def __getitem__(self, channel: str) -> Band:
        return self.bands[channel]

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "title": self.title, "citation": self.citation, "origin": self.origin,
                "n_points": len(self.percent)}


def shipped_references() -> list[str]:
    return sorted(SHIPPED)


def load_reference(reference: str | Path | ReferenceBands = DEFAULT_REFERENCE) -> ReferenceBands:
    """A shipped band by name (`bovi2011`), or a band file by path."""
    if isinstance(reference, ReferenceBands):
        return reference
    text_ref = str(reference)
    if text_ref in SHIPPED:
        data = resources.files("reflexdsl").joinpath("data", SHIPPED[text_ref]).read_text()
        return parse_band_document(json.loads(data), origin="shipped")
    path = Path(text_ref)
    if path.suffix.lower() != ".json" and not path.exists() and "/" not in text_ref:
        raise UserError(
            f"unknown reference band {text_ref!r}",
            hint=f"use one of {', '.join(shipped_references())} or the path of a band file (docs/ANALYSIS.md)",
            exit_code=2,
        )
    return read_band_file(path)


def read_band_file(path: str | Path) -> ReferenceBands:
    path = Path(path)
    if not path.exists():
        raise UserError(f"{path}: no such band file", exit_code=1)
    data = read_input(path, "band file", MAX_BAND_BYTES)  # a FIFO, a device or a huge file is refused unread
    try:
        doc = json.loads(data.decode("utf-8"))
    except json.JSONDecodeError as exc:
        raise UserError(f"{path}:{exc.lineno}:{exc.colno}: not valid JSON: {exc.msg}", exit_code=1) from exc
    except (UnicodeDecodeError, ValueError) as exc:
        raise UserError(f"{path}: cannot read band file ({exc})", exit_code=1) from exc
    except RecursionError:
        raise UserError(f"{path}: nested too deeply to be a band file", exit_code=1) from None
    return parse_band_document(doc, origin=str(path))


def parse_band_document(doc: Any, origin: str) -> ReferenceBands:
    """Validate a band document; every problem is a UserError naming the field."""

    def fail(message: str) -> UserError:
        return UserError(f"{origin}: {message}", hint="docs/ANALYSIS.md describes the band file format",
                         exit_code=1)

    if not isinstance(doc, dict):
        raise fail("a band file is a JSON object")
    if doc.get("format") != BAND_FORMAT:
        raise fail(f'"format" must be "{BAND_FORMAT}" (found {doc.get("format")!r})')
    if doc.get("format_version") != BAND_FORMAT_VERSION:
        raise fail(f'"format_version" must be {BAND_FORMAT_VERSION} (found {doc.get("format_version")!r})')
    percent = _number_array(doc.get("cycle_percent"), "cycle_percent", fail)
    if len(percent) < 2:
        raise fail('"cycle_percent" needs at least 2 points')
    if np.any(np.diff(percent) <= 0):
        raise fail('"cycle_percent" must increase strictly')
    if percent[0] < 0 or percent[-1] > 100:
        raise fail('"cycle_percent" must lie within 0..100')
    channels = doc.get("channels")
    if not isinstance(channels, dict):
        raise fail('"channels" must be an object with ' + ", ".join(CHANNELS))
    unknown = [c for c in channels if c not in CHANNELS]
    if unknown:
        raise fail(f"unknown channel(s) {', '.join(unknown)}; the channels are {', '.join(CHANNELS)}")
    missing = [c for c in CHANNELS if c not in channels]
    if missing:
        raise fail(f"missing channel(s) {', '.join(missing)}")
    bands = {}
    for channel in CHANNELS:
        entry = channels[channel]
        where = f"channels.{channel}"
        if not isinstance(entry, dict):
            raise fail(f"{where} must be an object with min and max")
        offset = entry.get("offset", 0.0)
        if isinstance(offset, bool) or not isinstance(offset, int | float) or not math.isfinite(offset):
            raise fail(f"{where}.offset must be a finite number")
        arrays = {}
        for key in ("min", "max", "mean"):
            if key == "mean" and key not in entry:
                continue
            values = _number_array(entry.get(key), f"{where}.{key}", fail)
            if len(values) != len(percent):
                raise fail(f"{where}.{key} has {len(values)} values, cycle_percent has {len(percent)}")
            arrays[key] = values + float(offset)
        bad = np.flatnonzero(arrays["min"] > arrays["max"])
        if bad.size:
            k = int(bad[0])
            raise fail(f"{where}: min > max at {percent[k]:g} % ({arrays['min'][k]:g} > {arrays['max'][k]:g})")
        bands[channel] = Band(channel, percent, arrays["min"], arrays["max"], arrays.get("mean"), float(offset))
    name = doc.get("name", Path(origin).stem)
    return ReferenceBands(
        name=str(name), title=str(doc.get("title", name)), citation=str(doc.get("citation", "")),
        origin=origin, percent=percent, bands=bands,
    )


def _number_array(value: Any, where: str, fail) -> np.ndarray:
    if not isinstance(value, list) or not value:
        raise fail(f'"{where}" must be a non-empty list of numbers')
    for i, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise fail(f'"{where}"[{i}] is {v!r}, not a finite number')
    return np.asarray(value, dtype=float)
