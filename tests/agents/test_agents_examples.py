"""Every examples/agents_*.py runs and prints what it promises."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_every_agents_example_has_a_test():
    assert {p.name for p in EXAMPLES.glob("agents_*.py")} == {"agents_shipped_policy.py"}


def test_shipped_policy_example():
    done = subprocess.run([sys.executable, str(EXAMPLES / "agents_shipped_policy.py"), "--duration", "3"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr
    lines = done.stdout.splitlines()
    assert "residual mode" in lines[0] and "target 1.2 m/s" in lines[0]
    assert "policy: walked 3.00 s" in lines[1] and "nominal (a = 0): walked 3.00 s" in lines[2]
    slots = [line.split()[:2] for line in lines[4:]]
    assert slots == [["a1", "sw.hamstrings.KL"], ["a2", "st.iliopsoas.L0"], ["a3", "all.soleus.KF"],
                     ["a4", "st.vasti.KF"]]
