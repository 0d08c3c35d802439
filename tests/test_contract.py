"""The reproducibility contract (docs/RELIABILITY.md): the promise kinds are the documented ones, an unknown kind
stops the collection, and every test that reads a shipped policy's recorded summary names its promise."""

from __future__ import annotations

import ast
import re
from pathlib import Path
from types import SimpleNamespace

import pytest
from promises import PROMISES, check_promises  # tests/promises.py

REPO = Path(__file__).resolve().parents[1]


def test_the_documented_promises_are_the_registered_ones():
    text = (REPO / "docs" / "RELIABILITY.md").read_text()
    table = text[text.index("## Reproducibility contract"):text.index("**How the tolerances were measured**")]
    assert set(re.findall(r"^\| `([a-z-]+)` \|", table, flags=re.M)) == set(PROMISES)
    assert all(kind in (REPO / "pyproject.toml").read_text() for kind in PROMISES)


@pytest.mark.parametrize("args", [("roughly",), (), ("exact", "outcome")])
def test_an_unknown_promise_stops_the_collection(args):
    item = SimpleNamespace(nodeid="t::x", iter_markers=lambda name: [SimpleNamespace(args=args)])
    with pytest.raises(pytest.UsageError, match="must name one of"):
        check_promises([item])


def test_tests_reading_recorded_results_name_their_promise():
    """A test function whose body reads a shipped summary.json compares against numbers made elsewhere."""
    missing = []
    for path in (REPO / "tests").rglob("test_*.py"):
        if path.resolve() == Path(__file__).resolve():
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef) and node.name.startswith("test_"):
                body = ast.unparse(node)
                reads_shipped = "summary.json" in body and "policies" in body
                named = any("promise" in ast.unparse(d) for d in node.decorator_list)
                if reads_shipped and not named:
                    missing.append(f"{path.relative_to(REPO)}::{node.name}")
    assert not missing, missing
