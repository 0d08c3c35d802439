"""The promise kinds of the reproducibility contract (docs/RELIABILITY.md) and their check at collection."""

from __future__ import annotations

import pytest

PROMISES = {
    "exact": "equal digits on every IEEE-754 machine (text, integers, plan JSON, formatter output)",
    "same-machine": "two runs here with the same seed and versions, compared with ==",
    "short-horizon": "recorded numbers over <= 1 s of walking or a few updates, relative 1e-9",
    "outcome": "recorded long-horizon results by outcome: survival equal, numbers within a measured spread",
    "bound": "an example's printed figure within a stated bound, never its digits",
}


def check_promises(items) -> None:
    """Every `promise(KIND)` marker names exactly one kind of PROMISES (a typo would silently promise nothing)."""
    for item in items:
        for mark in item.iter_markers("promise"):
            if len(mark.args) != 1 or mark.args[0] not in PROMISES:
                raise pytest.UsageError(f"{item.nodeid}: promise({mark.args}) must name one of {sorted(PROMISES)}")
