"""The paper's published numbers (reflexdsl/data/paper_results.json; its SOURCES note names the paper)."""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources
from typing import Any

PAPER_FILE = "paper_results.json"


@lru_cache(maxsize=1)
def paper_results() -> dict[str, Any]:
    return json.loads(resources.files("reflexdsl").joinpath("data", PAPER_FILE).read_text())


def speed_key(speed: float) -> str:
    return f"{speed:.1f}"


def level_key(level: float) -> str:
    return f"{level:.2f}"


def paper_value(table: str, row: str, method: str, key: str):
    """A number of Tables 3-8 (row: the speed or soleus level as its key), or None where the paper has none."""
    return paper_results()[table]["values"].get(row, {}).get(method, {}).get(key)


def paper_push(method: str, perturbation: str, force: float) -> dict | None:
    for row in paper_results()["table9"]["values"]:
        if row["method"] == method and row["perturbation"] == perturbation and abs(row["force_N"] - force) < 1e-9:
            return row
    return None


def paper_speeds() -> list[float]:
    return sorted(float(v) for v in paper_results()["table3"]["values"])


def paper_title() -> str:
    p = paper_results()["paper"]
    return f"{', '.join(p['authors'])}: {p['title']}"
