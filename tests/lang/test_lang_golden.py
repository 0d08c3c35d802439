"""Golden files: the fmt output, the JSON plan and the generated kernel source (both layouts) of the shipped
topologies, byte for byte.  They were written before the language package was split into folders, so they
show the split changed nothing.  When a change is meant to alter the output, regenerate and review the diff:

    REFLEXDSL_UPDATE_GOLDEN=1 .venv/bin/pytest tests/lang/test_lang_golden.py
    git diff tests/lang/golden/
"""

import json
import os
from pathlib import Path

import pytest

import reflexdsl
from reflexdsl.lang.passes.pipeline import resolve
from reflexdsl.lang.tools.emit import plan_json
from reflexdsl.lang.tools.fmt import format_text

GOLDEN = Path(__file__).parent / "golden"
BATCH = 64  # any n_envs > 1 gives the batched layout; 64 is a size the benchmarks use
FILES = {"fmt": "fmt.reflex", "plan": "plan.json", "source_n1": "source_n1.py.txt",
         "source_batch": f"source_n{BATCH}.py.txt"}


def render(path: Path, what: str) -> str:
    """What `reflexdsl fmt`, `compile --emit json` and `compile --emit source [--n-envs 64]` print."""
    if what == "fmt":
        return format_text(path.read_text(), str(path))
    topo = reflexdsl.load(path)
    if what == "plan":
        kernel = reflexdsl.compile(topo, dt=0.005, n_envs=1)
        return json.dumps(plan_json(resolve(topo), kernel.plan), indent=2) + "\n"
    return reflexdsl.compile(topo, dt=0.005, n_envs=1 if what == "source_n1" else BATCH).source


@pytest.mark.promise("exact")
@pytest.mark.parametrize("what", sorted(FILES))
def test_golden(topologies, shipped, what):
    golden = GOLDEN / f"{shipped}.{FILES[what]}"
    text = render(topologies / f"{shipped}.reflex", what)
    if os.environ.get("REFLEXDSL_UPDATE_GOLDEN"):
        golden.write_text(text)
    assert golden.exists(), f"{golden} is missing: run REFLEXDSL_UPDATE_GOLDEN=1 pytest {Path(__file__).name}"
    assert text == golden.read_text(), f"{golden.name} changed; if that is intended, regenerate (see the docstring)"
