"""Argument types that say what a numeric option allows, and the check every output path gets before work starts.

A value argparse refuses is a usage error (exit 2, "argument --x: ..."), never a traceback or a silent NaN:
every float is finite, every count a whole number, and each has the range the command can use (upper limits
protect the machine's memory and time).
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from reflexdsl.errors import UserError

MAX_SEED = 2**32 - 1  # numpy's SeedSequence, torch and MuJoCo all take this range
MIN_DT_S, MAX_DT_S = 1e-4, 0.1  # the control step the kernel accepts on the command line


def real(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False, what: str = "a number"):
    """A finite float in [lo, hi] (or (lo, hi] with `lo_open`)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
        if lo is not None and (value <= lo if lo_open else value < lo):
            raise argparse.ArgumentTypeError(f"must be {'>' if lo_open else '≥'} {lo:g}, got {text}")
        if hi is not None and value > hi:
            raise argparse.ArgumentTypeError(f"must be ≤ {hi:g}, got {text}")
        return value

    return parse


def whole(lo: int = 0, hi: int | None = None):
    """A whole number in [lo, hi]; 2e6 is accepted as 2000000."""

    def parse(text: str) -> int:
        try:
            value = float(text) if any(c in text for c in ".eE") else int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if isinstance(value, float) and not (math.isfinite(value) and value == int(value)):
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}")
        value = int(value)
        if value < lo or (hi is not None and value > hi):
            bound = f"between {lo} and {hi}" if hi is not None else f"≥ {lo}"
            raise argparse.ArgumentTypeError(f"must be a whole number {bound}, got {text}")
        return value

    return parse


def check(flag: str, value, parse) -> None:
    """Apply an argument type after parsing (for options whose errors are UserErrors, exit 2, by convention)."""
    if value is None:
        return
    try:
        parse(repr(value) if isinstance(value, float) else str(value))
    except argparse.ArgumentTypeError as exc:
        raise UserError(f"{flag} {exc}") from None


def check_all(args, specs: dict) -> None:
    """`check` every option in `specs` ({"--flag": argument type}); list values (nargs) element by element."""
    for flag, parse in specs.items():
        value = getattr(args, flag[2:].replace("-", "_"), None)
        for v in value if isinstance(value, list | tuple) else [value]:
            check(flag, v, parse)


seed = whole(0, MAX_SEED)
dt = real(MIN_DT_S, MAX_DT_S, what="a control step in seconds")


def output_path(path: str | os.PathLike | None, flag: str, *, force: bool = True, folder: bool = False) -> None:
    """Refuse (exit 2) an output path that cannot be written, before any work: its nearest existing ancestor must
    be a writable folder (missing folders are created by the write), it must not be a folder itself (unless
    `folder`), and without `force` it must not exist."""
    if path is None:
        return
    p = Path(path)
    if str(path) == "" or p.name in ("", ".", ".."):
        raise UserError(f"{flag} {path!r}: not a file name")
    parent = p.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise UserError(f"{flag} {path}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK):
        raise UserError(f"{flag} {path}: the folder {parent} is not writable")
    if folder:
        if p.exists() and not p.is_dir():
            raise UserError(f"{flag} {path}: exists and is not a folder")
        return
    if p.is_dir():
        raise UserError(f"{flag} {path}: is a folder, not a file name")
    if p.exists() and not p.is_file():
        raise UserError(f"{flag} {path}: exists and is not a regular file")
    if p.exists() and not force:
        raise UserError(f"{flag} {path}: exists", hint="add --force to overwrite it")
