"""What the reliability tests share (tests/test_reliability_{inputs,files,protocol}.py): the CLI run in this
process without a traceback, a bound on a block's time, and the property tests' size (`make fuzz` raises it)."""

from __future__ import annotations

import contextlib
import io
import os
import signal

from hypothesis import HealthCheck, settings

from reflexdsl.cli import main

EXAMPLES = int(os.environ.get("REFLEXDSL_FUZZ_EXAMPLES", "25"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))


def run_cli(argv):
    """(exit code, stdout, stderr) of the CLI in this process, asserting no traceback."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:
            code = exc.code
    assert "Traceback" not in err.getvalue(), err.getvalue()
    return code, out.getvalue(), err.getvalue()


@contextlib.contextmanager
def bounded(seconds: int):
    """Fail (instead of hanging) when the block runs longer than `seconds`."""
    def on_alarm(signum, frame):
        raise AssertionError(f"still running after {seconds} s: a hang")
    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
