"""The bounds of the numbers a user hands reflexdsl, one home for each: the command-line options
(commands/options.py), protocol files (protocol/spec.py), training recipes and the episode cache read them from
here, so a duration, a speed or a seed has the same range wherever it comes in.

Upper limits protect the machine (memory and time grow with them) or are the edge of what the walker can do;
each says which. `number` is the check of one value that did not come as text (a file's, an API argument's):
strictly typed, so `true` or "25" is not a number; `finite` tells whether a parsed value is one, bounds aside.
"""

from __future__ import annotations

import math
import numbers

MAX_SEED = 2**32 - 1  # numpy's SeedSequence, torch and MuJoCo all take this range
MIN_DT_S, MAX_DT_S = 1e-4, 0.1  # the reflex control step (s)
MAX_KERNEL_ENVS = 65_536  # envs of one compiled kernel: its ring buffers grow with them (~50 KB per env)
MAX_SPEED_M_S = 3.0  # target speed (m/s): beyond a walking human's range with margin (running starts at ~2.5)
# an episode's length (s): one env step (25 ms) to 10 minutes; a recorded walk keeps 200 rows per second
MIN_DURATION_S, MAX_DURATION_S = 0.025, 600.0
MAX_POSITION_NOISE, MAX_VELOCITY_NOISE = 0.5, 5.0  # std of the initial-state noise (rad, rad/s): more starts in a fall
MAX_STRENGTH = 2.0  # a muscle's Fmax scale lies in (0, MAX_STRENGTH]; 1 is nominal
MAX_PUSH_N = 10_000.0  # a torso push's force: ten body weights
MAX_PUSH_TIME_S = 3600.0  # a push's start and period
# what a recorded episode can have done (the cache rejects records beyond): no human-sized body moves its COM
# faster than this on average (a sprinter's top speed is ~12 m/s over a few seconds, walking is below 3)
MAX_REALIZED_SPEED_M_S = 10.0


def finite(value) -> bool:
    """`value` is a finite number that a float can hold: not a bool (True is an int to Python, not a number to a
    user), not NaN or ±inf, not an integer of hundreds of digits (JSON has them; float arithmetic on one raises
    OverflowError)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def number(name: str, value, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
           whole: bool = False) -> float | int:
    """`value` if it is a finite number (a whole one with `whole`) in [lo, hi] (or (lo, hi] with `lo_open`);
    ValueError naming `name` otherwise. A bool or a string is never a number here."""
    integral = isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if whole and not integral:
        raise ValueError(f"{name} must be a whole number, got {shown(value)}")
    if not integral and not finite(value):
        raise ValueError(f"{name} must be a finite number, got {shown(value)}")
    if lo is not None and (value <= lo if lo_open else value < lo):
        raise ValueError(f"{name} must be {'>' if lo_open else '>='} {lo:g}, got {shown(value)}")
    if hi is not None and value > hi:
        raise ValueError(f"{name} must be <= {hi:g}, got {shown(value)}")
    return value


def shown(value, most: int = 40, head: int = 30) -> str:
    """`value`'s repr for a message: whole up to `most` characters, else its first `head` and its length."""
    text = repr(value)
    return text if len(text) <= most else f"{text[:head]}…({len(text)} characters)"
