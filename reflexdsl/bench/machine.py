"""The machine a benchmark ran on, recorded beside its numbers (ratios are comparable only on one machine)."""

from __future__ import annotations

import os
import platform
from pathlib import Path


def describe_machine() -> dict[str, str | int]:
    """CPU model, CPUs this process may use, and the versions of python and numpy."""
    import numpy as np

    return {"cpu": _cpu_model(), "cpus": _cpu_count(), "python": platform.python_version(), "numpy": np.__version__}


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _cpu_count() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
