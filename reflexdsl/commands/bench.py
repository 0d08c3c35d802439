"""`reflexdsl bench kernel|env|train`: benchmarks that measure ratios side by side in one run.

Each target lives beside the code it measures and exposes `register_bench(subparsers)`; results are
recorded by hand in docs/PERFORMANCE.md with the date and the machine.
"""

from __future__ import annotations

import importlib

BENCH_MODULES = (
    "reflexdsl.lang.bench",
    "reflexdsl.envs.bench",
    "reflexdsl.agents.bench",
)


def register(subparsers) -> None:
    parser = subparsers.add_parser("bench", help="measure kernel, env and training speed",
                                   description=__doc__.splitlines()[0])
    targets = parser.add_subparsers(dest="bench_target", metavar="TARGET")
    for name in BENCH_MODULES:
        importlib.import_module(name).register_bench(targets)
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])
