"""Checkpoint files: one self-contained file per save, checksummed, written atomically.

Layout of `RUN_DIR/checkpoints/step_<012d>.ckpt`:

    reflexdsl-checkpoint 1\n
    sha256 <64 hex digits of the payload>\n
    <payload: torch.save of a tree of tensors, dicts, lists, str, int, float, bool, None>

The payload holds no numpy objects or custom classes, so it loads with torch's `weights_only=True`
(no arbitrary pickle code runs): a numpy array is stored as {"__ndarray__": tensor} and comes back as
the same numpy array; numpy scalars come back as Python numbers, tuples as lists. Every tensor loads on the CPU,
whatever device trained the run (`reflexdsl train --device cuda` saves CPU copies, and older files are mapped).
"""

from __future__ import annotations

import hashlib
import io
import re
from pathlib import Path
from typing import Any

import numpy as np
import torch

from reflexdsl.errors import UserError
from reflexdsl.fileio import atomic_write, read_input

MAGIC = b"reflexdsl-checkpoint 1\n"
# a checkpoint with its replay buffer (--save-replay) of mpo.replay_size <= 1e7 walker transitions is ~10 GB;
# no regular file larger is one of ours
MAX_CHECKPOINT_BYTES = 32 << 30
SUFFIX = ".ckpt"
NAME = re.compile(r"^step_(\d+)\.ckpt$")
NDARRAY = "__ndarray__"


class CheckpointError(UserError):
    """A checkpoint file that is missing, truncated, altered or not a checkpoint at all: a bad input file, so
    the CLI reports it like any other (exit code 1)."""

    def __init__(self, message: str, hint: str | None = None):
        super().__init__(message, hint=hint, exit_code=1)


def checkpoint_dir(run_dir: Path) -> Path:
    return Path(run_dir) / "checkpoints"


def checkpoint_path(run_dir: Path, step: int) -> Path:
    return checkpoint_dir(run_dir) / f"step_{step:012d}{SUFFIX}"


def list_checkpoints(run_dir: Path) -> list[tuple[int, Path]]:
    """(step, path) of every checkpoint file in the run, oldest first."""
    folder = checkpoint_dir(run_dir)
    if not folder.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in folder.iterdir() if (m := NAME.match(p.name))]
    return sorted(found)


def save_checkpoint(path: Path, payload: dict[str, Any]) -> Path:
    buffer = io.BytesIO()
    torch.save(_to_torch(payload), buffer)
    data = buffer.getvalue()
    digest = hashlib.sha256(data).hexdigest().encode()
    atomic_write(Path(path), MAGIC + b"sha256 " + digest + b"\n" + data)
    return Path(path)


def load_checkpoint(path: Path) -> dict[str, Any]:
    path = Path(path)
    try:  # a FIFO or a device (/dev/zero) is refused unread: a read would wait forever or never end
        raw = read_input(path, "checkpoint", MAX_CHECKPOINT_BYTES)
    except UserError as exc:
        raise CheckpointError(exc.message) from None
    if not raw.startswith(MAGIC):
        raise CheckpointError(f"{path} is not a reflexdsl checkpoint (no header)")
    header_end = raw.find(b"\n", len(MAGIC))
    header = raw[len(MAGIC):header_end]
    if header_end < 0 or not header.startswith(b"sha256 ") or len(header) != 7 + 64:
        raise CheckpointError(f"{path}: damaged checkpoint header")
    data = raw[header_end + 1:]
    if hashlib.sha256(data).hexdigest().encode() != header[7:]:
        raise CheckpointError(f"{path} is corrupt: its checksum does not match its content "
                              f"({len(data)} payload bytes; the file was truncated or altered)")
    try:
        # map_location: a run trained on a GPU loads on a machine without one (its tensors come back on the CPU)
        return _from_torch(torch.load(io.BytesIO(data), weights_only=True, map_location="cpu"))
    except Exception as exc:  # the checksum matched, so this is a writer bug or a foreign file
        lines = str(exc).strip().splitlines()  # some unpickling errors have no text ("", "3"): name the kind too
        raise CheckpointError(f"{path}: checksum is fine but the payload does not load: {type(exc).__name__}"
                              + (f": {lines[0][:300]}" if lines else "")) from None


def prune_checkpoints(run_dir: Path, keep: int) -> None:
    """Delete all but the newest `keep` checkpoints."""
    for _, path in list_checkpoints(run_dir)[:-keep] if keep > 0 else []:
        path.unlink(missing_ok=True)


def _to_torch(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {key: _to_torch(value) for key, value in obj.items()}
    if isinstance(obj, list | tuple):
        return [_to_torch(value) for value in obj]
    if isinstance(obj, np.ndarray):
        return {NDARRAY: torch.from_numpy(np.ascontiguousarray(obj))}
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def _from_torch(obj: Any) -> Any:
    if isinstance(obj, dict):
        if len(obj) == 1 and NDARRAY in obj:
            return obj[NDARRAY].numpy()
        return {key: _from_torch(value) for key, value in obj.items()}
    if isinstance(obj, list):
        return [_from_torch(value) for value in obj]
    return obj
