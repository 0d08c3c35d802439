"""The optimizer's checkpoint `NAME.ckpt.npz`: data only, so loading one can never run code.

Layout (one `.npz`, read with `allow_pickle=False`; written atomically):
    meta      uint8   the UTF-8 JSON below
    asks      float64 (G, λ, n)  every generation's CMA samples z, in the order `es.ask()` gave them
    costs     float64 (G, λ)     the costs told back for them
    best_x, space_x0, space_std  float64 (n,)
meta = {"format": FORMAT, "cma_version", "generation": G, "best", "history", "wall_s", "space_names", "config",
        "digest": sha256 of the arrays}.

The CMA-ES state is not stored as an object: it is *replayed*. A fresh `CMAEvolutionStrategy` with the run's
options and seed is asked and told generation by generation with the recorded samples and costs; each replayed
`ask()` must reproduce the recorded samples bit for bit (else the checkpoint is refused), so the resumed strategy,
its random generator included, is exactly the one that wrote the checkpoint and `--resume` stays bit-identical to
an uninterrupted run. Replaying costs milliseconds per generation. Old pickle checkpoints (`NAME.ckpt.pkl`) are
refused with a message and never unpickled.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from reflexdsl.errors import UserError
from reflexdsl.fileio import atomic_write

FORMAT = "reflexdsl.cma-checkpoint/2"
ARRAYS = ("asks", "costs", "best_x", "space_x0", "space_std")
MAX_BYTES = 2 * 1024**3  # a checkpoint's arrays, uncompressed; more is refused before anything is read
LEGACY_SUFFIX = ".ckpt.pkl"


def legacy_path(path: Path) -> Path:
    """The pickle checkpoint an older version wrote beside the same --out."""
    return Path(str(path)[: -len(".ckpt.npz")] + LEGACY_SUFFIX) if str(path).endswith(".ckpt.npz") else path


def _digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in ARRAYS:
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _plain(value: Any) -> Any:
    """JSON-ready copy: numpy scalars and arrays become Python numbers and lists."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


def write(path: Path, state: dict) -> None:
    """Write `state` (the optimizer's run state; its "es" is not stored, its "asks"/"told" are)."""
    import cma

    n = len(state["space_names"])
    asks = np.asarray(state["asks"], dtype=np.float64).reshape(len(state["asks"]), -1, n) if state["asks"] \
        else np.zeros((0, 0, n))
    costs = np.asarray(state["told"], dtype=np.float64).reshape(asks.shape[:2])
    arrays = {"asks": asks, "costs": costs, "best_x": np.asarray(state["best_x"], dtype=np.float64),
              "space_x0": np.asarray(state["space_x0"], dtype=np.float64),
              "space_std": np.asarray(state["space_std"], dtype=np.float64)}
    meta = {"format": FORMAT, "cma_version": cma.__version__, "generation": int(state["generation"]),
            "best": _plain(state["best"]), "history": _plain(state["history"]), "wall_s": float(state["wall_s"]),
            "space_names": list(state["space_names"]), "config": _plain(state["config"]),
            "digest": _digest(arrays)}
    buffer = io.BytesIO()
    np.savez(buffer, meta=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8), **arrays)
    atomic_write(Path(path), buffer.getvalue())


def _corrupt(path: Path, why: str) -> UserError:
    return UserError(f"{path} is not a readable optimizer checkpoint ({why})", hint="delete it to start over",
                     exit_code=1)


def _finite_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def read(path: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """(meta, arrays) of a checkpoint, checked for shape, types and checksum; anything else is a UserError."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path} is not a regular file", exit_code=1)
    try:
        with zipfile.ZipFile(path) as archive:
            infos = archive.infolist()
            if sum(info.file_size for info in infos) > MAX_BYTES:
                raise _corrupt(path, f"over {MAX_BYTES >> 30} GiB uncompressed")
            names = {info.filename for info in infos}
        if names != {f"{name}.npy" for name in ("meta", *ARRAYS)}:
            raise _corrupt(path, "unexpected members")
        with np.load(path, allow_pickle=False) as data:
            raw = data["meta"]
            arrays = {name: data[name] for name in ARRAYS}
    except UserError:
        raise
    except (zipfile.BadZipFile, OSError, ValueError, KeyError, EOFError, RuntimeError, NotImplementedError) as exc:
        with open(path, "rb") as handle:
            if handle.read(1) == b"\x80":
                raise _corrupt(path, "a pickle, which is never loaded") from None
        raise _corrupt(path, f"{type(exc).__name__}: {exc}") from None
    if raw.dtype != np.uint8 or raw.ndim != 1:
        raise _corrupt(path, "meta is not text")
    try:
        meta = json.loads(raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise _corrupt(path, f"meta is not JSON: {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise _corrupt(path, f"not format {FORMAT}")
    for name, a in arrays.items():
        if a.dtype != np.float64:
            raise _corrupt(path, f"{name} is {a.dtype}, not float64")
    if meta.get("digest") != _digest(arrays):
        raise _corrupt(path, "checksum mismatch")
    names = meta.get("space_names")
    if not (isinstance(names, list) and all(isinstance(s, str) for s in names)):
        raise _corrupt(path, "space_names is not a list of names")
    n = len(names)
    generation = meta.get("generation")
    if not (isinstance(generation, int) and not isinstance(generation, bool) and generation >= 0):
        raise _corrupt(path, "generation is not a count")
    asks, costs = arrays["asks"], arrays["costs"]
    if asks.ndim != 3 or asks.shape[0] != generation or (generation and asks.shape[2] != n) \
            or costs.shape != asks.shape[:2]:
        raise _corrupt(path, "sample arrays do not match the generation count")
    for name in ("best_x", "space_x0", "space_std"):
        if arrays[name].shape != (n,):
            raise _corrupt(path, f"{name} has shape {arrays[name].shape}, not ({n},)")
    if not _finite_number(meta.get("wall_s")) or meta["wall_s"] < 0:
        raise _corrupt(path, "wall_s is not a number of seconds")
    best = meta.get("best")
    if best is not None and not (isinstance(best, dict) and _finite_number(best.get("cost"))
                                 and isinstance(best.get("terms"), dict)):
        raise _corrupt(path, "best is not a scored candidate")
    history = meta.get("history")
    if not (isinstance(history, list) and len(history) == generation and all(isinstance(r, dict) for r in history)):
        raise _corrupt(path, "history does not match the generation count")
    if not isinstance(meta.get("config"), dict):
        raise _corrupt(path, "config is not an object")
    return meta, arrays


def replay(path: Path, es, asks: np.ndarray, costs: np.ndarray) -> None:
    """Bring a fresh strategy to the checkpoint's state by asking and telling every recorded generation."""
    for g in range(asks.shape[0]):
        zs = es.ask()
        if len(zs) != asks.shape[1] or not all(np.array_equal(z, r) for z, r in zip(zs, asks[g], strict=True)):
            raise UserError(f"{path}: replaying CMA-ES does not reproduce generation {g + 1}",
                            hint="it was written with other options, seed or cma version; delete it to start over",
                            exit_code=1)
        es.tell(zs, [float(c) for c in costs[g]])
