"""What every benchmark target shares: the --json option and the machine line."""

from __future__ import annotations

import dataclasses
import json

from reflexdsl.bench.machine import machine_line  # noqa: F401  (re-exported for the bench commands)


def add_json_option(parser) -> None:
    parser.add_argument("--json", action="store_true",
                        help="print the result as one JSON document instead of tables (for scripts)")


def print_json(target: str, result) -> None:
    """A benchmark result (a dataclass) as JSON: {"bench": target, ...its fields}."""
    print(json.dumps({"bench": target, **dataclasses.asdict(result)}, indent=2))
