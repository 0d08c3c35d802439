"""`reflexdsl bench kernel|env|body|eval|train`: run a benchmark of reflexdsl.bench and print its rows as a table, or with
`--json` as one JSON document on stdout. Record results in docs/PERFORMANCE.md with the date and the machine."""

from __future__ import annotations

from . import body, env, eval, kernel, train  # noqa: A004

TARGETS = (kernel, env, body, eval, train)


def register(subparsers) -> None:
    parser = subparsers.add_parser("bench", help="measure kernel, env, body (against MyoAssist), evaluation and training speed",
                                   description=__doc__.splitlines()[0])
    targets = parser.add_subparsers(dest="bench_target", metavar="TARGET")
    for target in TARGETS:
        target.register(targets)
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])
