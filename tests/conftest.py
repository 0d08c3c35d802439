"""Fixtures shared by every test folder. Folder-specific ones live in that folder's conftest.py.

Markers (registered in pyproject.toml): `slow` marks the few tests that dominate the suite's time;
`make test-fast` (pytest -m "not slow") leaves them out, `make test` runs everything.
"""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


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
