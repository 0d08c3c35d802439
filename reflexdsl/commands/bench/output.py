"""What every benchmark target shares: the --json option and the machine line."""

from __future__ import annotations

import dataclasses
import json


def add_json_option(parser) -> None:
    parser.add_argument("--json", action="store_true",
                        help="print the result as one JSON document instead of tables (for scripts)")


def print_json(target: str, result) -> None:
    """A benchmark result (a dataclass) as JSON: {"bench": target, ...its fields}."""
    print(json.dumps({"bench": target, **dataclasses.asdict(result)}, indent=2))


def machine_line(machine: dict) -> str:
    versions = ", ".join(f"{name} {machine[name]}" for name in ("python", "numpy", "mujoco", "torch") if name in machine)
    return f"machine: {machine['cpu']}, {machine['cpus']} CPUs; {versions}"
