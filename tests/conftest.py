"""Fixtures shared by every test folder. Folder-specific ones live in that folder's conftest.py.

Markers (registered in pyproject.toml): `slow` marks the few tests that dominate the suite's time;
`make test-fast` (pytest -m "not slow") leaves them out, `make test` runs everything. `promise(KIND)` names the
reproducibility promise a test checks against numbers made elsewhere or earlier (docs/RELIABILITY.md,
"Reproducibility contract"): one of PROMISES.
"""

from __future__ import annotations

import signal
import subprocess
from pathlib import Path

import pytest
from hypothesis import strategies as st
from promises import check_promises

REPO = Path(__file__).resolve().parents[1]

def pytest_report_header(config):
    from reflexdsl.bench.machine import describe_machine, installed_versions, machine_line

    return machine_line({**describe_machine(), **installed_versions()})


def pytest_collection_modifyitems(config, items):
    check_promises(items)


def _default_signals() -> None:
    # a background job of a non-interactive shell starts with SIGINT ignored, and exec keeps an ignored signal
    # ignored: the child must get the default disposition for the interrupt the test sends it
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)


def _spawn(argv: list[str], **kwargs) -> subprocess.Popen:
    """`subprocess.Popen` for a test that signals its child: SIGINT/SIGTERM at their defaults in the child
    whatever this process inherited, and stdin closed unless given, so the test passes in a terminal, as a
    background job and with no stdin."""
    kwargs.setdefault("stdin", subprocess.DEVNULL)
    return subprocess.Popen(argv, preexec_fn=_default_signals, **kwargs)


@pytest.fixture(scope="session")
def spawn():
    """`spawn(argv, **popen_kwargs)`: start a child the test will interrupt (see `_spawn`)."""
    return _spawn


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository's root folder (tests address shipped files from it, never from the working directory)."""
    return REPO


@pytest.fixture
def fails(capsys):
    """Run the CLI expecting a user error: `fails(argv, code, *messages)` checks the exit code, that each message
    is in stderr and that no traceback was printed; returns stderr."""
    from reflexdsl.cli import main

    def check(argv: list[str], code: int, *messages: str) -> str:
        try:
            got = main(argv)
        except SystemExit as exc:  # argparse's own usage errors
            got = exc.code
        err = capsys.readouterr().err
        assert got == code, err
        for message in messages:
            assert message in err, err
        assert "Traceback" not in err
        return err

    return check


def _mutate(data: bytes, draw) -> bytes:
    ops = draw(st.lists(st.tuples(st.sampled_from(["flip", "cut", "dup", "insert"]),
                                  st.integers(0, max(0, len(data) - 1)), st.binary(max_size=4)), max_size=4))
    for op, at, extra in ops:
        at = min(at, max(0, len(data) - 1))
        if op == "flip" and data:
            data = data[:at] + bytes([data[at] ^ 0x55]) + data[at + 1:]
        elif op == "cut":
            data = data[:at]
        elif op == "dup":
            data = data[:at] + data[at:at + 40] + data[at:]
        else:
            data = data[:at] + extra + data[at:]
    return data


@pytest.fixture(scope="session")
def mutate():
    """`mutate(data, draw)`: up to four byte-level edits (flip, cut, duplicate, insert) drawn with Hypothesis's
    `draw` (from `st.data()`), for the fuzz tests that feed damaged files to the CLI."""
    return _mutate
