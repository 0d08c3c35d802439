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

from reflexdsl import limits
from reflexdsl.errors import UserError
from reflexdsl.fileio import folder_takes_files
from reflexdsl.limits import MAX_DT_S, MAX_KERNEL_ENVS, MAX_SEED, MIN_DT_S  # noqa: F401 (commands name them here)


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
# the walker's options, with the bounds of reflexdsl/limits.py (protocol files and recipes use the same)
speed = real(0, limits.MAX_SPEED_M_S, lo_open=True, what="a speed in m/s")
duration = real(limits.MIN_DURATION_S, limits.MAX_DURATION_S, what="a duration in seconds")
push_force = real(0, limits.MAX_PUSH_N, what="a force in newtons")
push_time = real(0, limits.MAX_PUSH_TIME_S, what="a time in seconds")
push_period = real(0, limits.MAX_PUSH_TIME_S, lo_open=True, what="a period in seconds")
position_noise = real(0, limits.MAX_POSITION_NOISE, what="a standard deviation in rad")
velocity_noise = real(0, limits.MAX_VELOCITY_NOISE, what="a standard deviation in rad/s")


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
    why = folder_takes_files(parent)  # a file really created and removed: os.access says yes as root on /proc
    if why is not None:
        raise UserError(f"{flag} {path}: nothing can be written in the folder {parent} ({why})")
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


RAY_CONNECT_TIMEOUT_S = 5.0


def ray_address(address: str | None, flag: str) -> None:
    """Refuse (exit 2, within seconds) a Ray cluster address where nothing answers: `ray.init` would retry its
    connection for minutes. `address` None means the RAY_ADDRESS variable if set, else a cluster started here;
    "auto" and "local" are Ray's own. Only that a port answers is checked, not that it is Ray's."""
    import socket

    if address is None:
        address, flag = os.environ.get("RAY_ADDRESS") or None, "RAY_ADDRESS"
    if address is None or address in ("auto", "local"):
        return
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise UserError(f"{flag} {address!r}: expected HOST:PORT (or ray://HOST:PORT)",
                        hint="e.g. --ray-address 10.0.0.5:6379, the address `ray start --head` prints")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=RAY_CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise UserError(f"{flag} {address}: no Ray cluster answers there ({exc.strerror or exc})",
                        hint="start one with `ray start --head`, or leave the address out to start one here") \
            from None
