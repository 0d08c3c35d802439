"""Helpers shared by the agents' CLI tests."""

from __future__ import annotations

from reflexdsl.cli import main


def fails(capsys, argv, code, *messages):
    """Run the CLI expecting a user error: exit code and message, never a traceback."""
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
