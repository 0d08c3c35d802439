"""The machine a benchmark ran on, recorded beside its numbers (ratios are comparable only on one machine)."""

from __future__ import annotations

import os
import platform
from pathlib import Path


def describe_machine() -> dict[str, str | int]:
    """CPU model, CPUs this process may use, and the versions of python and numpy."""
    import numpy as np

    return {"cpu": _cpu_model(), "cpus": _cpu_count(), "python": platform.python_version(), "numpy": np.__version__}


def installed_versions() -> dict[str, str]:
    """The versions of the libraries whose kernels decide the last bit of a result (mujoco, torch), if installed."""
    from importlib.metadata import PackageNotFoundError, version

    found = {}
    for name in ("mujoco", "torch"):
        try:
            found[name] = version(name)
        except PackageNotFoundError:
            pass
    return found


def machine_line(machine: dict) -> str:
    """One line: CPU model, CPUs, and the versions recorded in `machine`."""
    versions = ", ".join(f"{name} {machine[name]}" for name in ("python", "numpy", "mujoco", "torch") if name in machine)
    return f"machine: {machine['cpu']}, {machine['cpus']} CPUs; {versions}"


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


if __name__ == "__main__":  # `python -m reflexdsl.bench.machine`: the line `make test` prints first
    print(machine_line({**describe_machine(), **installed_versions()}))
