"""Small file helpers shared by every stage: atomic writes of bytes, text and JSON; the check every file a user
names gets before it is read (a regular file of sane size: stat, never open, so a FIFO cannot make a command wait
and /dev/zero cannot fill memory); and the probe that an output folder really takes a file."""

from __future__ import annotations

import hashlib
import json
import os
import re
import stat
import tempfile
from pathlib import Path
from typing import Any

from reflexdsl.errors import UserError

# the process umask, read once: os.umask can only be read by setting it, which is racy in threaded code
_UMASK = os.umask(0o022)
os.umask(_UMASK)


def atomic_write(path: Path, data: bytes, mode: int | None = None) -> None:
    """Write to a temporary file beside `path`, then rename: a crash never leaves half a file.
    `mode` (permission bits) defaults to the usual 0666 less the umask."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.chmod(tmp, 0o666 & ~_UMASK if mode is None else mode)  # mkstemp makes 0600 files
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


# what atomic_write's temporary files are called: ".NAME.XXXXXXXX.tmp" (tempfile's 8 random characters)
_TEMPORARY = re.compile(r"^\.(?P<name>.+)\.[a-z0-9_]{8}\.tmp$")


def remove_stale_temporaries(folder: str | os.PathLike, names: set[str] | None = None) -> list[Path]:
    """Delete the temporary files that atomic writes killed mid-way (kill -9, power loss) left in `folder`:
    only files named like atomic_write's, and with `names` only those of these target file names. For a
    command to call when it starts on a folder it owns (no write of its own is running yet); returns them."""
    folder = Path(folder)
    removed = []
    try:
        entries = list(folder.iterdir())
    except OSError:
        return removed
    for path in entries:
        match = _TEMPORARY.match(path.name)
        if match is None or (names is not None and match.group("name") not in names):
            continue
        try:
            if path.is_file() and not path.is_symlink():
                path.unlink()
                removed.append(path)
        except OSError:
            pass
    return removed


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    path = Path(path)
    atomic_write(path, data)
    return path


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    return write_bytes_atomic(path, text.encode())


def write_json_atomic(path: str | os.PathLike, obj: Any) -> Path:
    return write_text_atomic(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def sha256_file(path: str | os.PathLike) -> str:
    """The SHA-256 (hex) of a file's bytes, read in blocks of 1 MiB."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


MiB = 1 << 20


def input_file(path: str | os.PathLike, what: str, max_bytes: int, *, folder: bool = False) -> Path:
    """`path` if it is a regular file of at most `max_bytes` (or, with `folder`, a directory); else UserError
    (exit 1) naming `what` ("policy", "training config", ...). Only `stat` is called: opening a FIFO would wait
    for a writer forever, and a device such as /dev/zero has no end."""
    p = Path(path)
    try:
        mode, size = (info := p.stat()).st_mode, info.st_size
    except FileNotFoundError:
        raise UserError(f"{what} {p}: no such file", exit_code=1) from None
    except OSError as exc:
        raise UserError(f"{what} {p}: cannot be read ({exc.strerror or exc})", exit_code=1) from None
    if stat.S_ISDIR(mode):
        if folder:
            return p
        raise UserError(f"{what} {p}: is a folder, not a file", exit_code=1)
    if not stat.S_ISREG(mode):
        raise UserError(f"{what} {p}: not a regular file (a FIFO, socket or device); it is not read",
                        exit_code=1)
    if size > max_bytes:
        raise UserError(f"{what} {p}: {size / MiB:.1f} MiB, more than the {max_bytes / MiB:g} MiB such a file "
                        "can be; it is not read", exit_code=1)
    return p


def read_input(path: str | os.PathLike, what: str, max_bytes: int) -> bytes:
    """The bytes of a file the user named, after `input_file`; never more than `max_bytes` are read (a file
    that grows while it is read is refused, not followed)."""
    p = input_file(path, what, max_bytes)
    chunks, total = [], 0
    try:
        with open(p, "rb") as handle:
            while chunk := handle.read(min(1 << 26, max_bytes + 1 - total)):
                chunks.append(chunk)
                total += len(chunk)
                if total > max_bytes:
                    raise UserError(f"{what} {p}: more than {max_bytes / MiB:g} MiB; it is not read", exit_code=1)
    except OSError as exc:
        raise UserError(f"{what} {p}: cannot be read ({exc.strerror or exc})", exit_code=1) from None
    return b"".join(chunks)


def folder_takes_files(folder: str | os.PathLike) -> str | None:
    """None if a file can be created in the existing `folder` (a temporary one is made and removed), else why
    not. `os.access` is not enough: as root it says yes for /proc and for read-only mounts."""
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".reflexdsl-probe-", suffix=".tmp")
    except OSError as exc:
        return exc.strerror or str(exc)
    os.close(fd)
    try:
        os.unlink(probe)
    except OSError:
        pass
    return None
