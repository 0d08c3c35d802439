"""The episode cache under a protocol's run folder, and the check of every record read from it.

DIR/episodes/KEY.npz holds an episode's trajectory columns, DIR/episodes/KEY.json its result. The worker writes
the .npz, then the .json (each atomically), and the .json carries `trajectory_sha256` (of the .npz file) and
`digest` (a SHA-256 over the record itself, canonical JSON without the digest). A record is used only when all
of this holds:

- it parses as JSON (not too deep) and is an object with exactly the record's fields, each of its type;
- it is the record of the episode asked for: its key, and its spec's identity (everything in the episode's key
  but the file paths: mode, speed, duration, weakness, pushes, seed, noise, legs, format);
- its digest matches its content and its trajectory's digest the .npz on disk;
- its numbers are ones an episode can produce: time walked in [0, duration], a step count that fits it, a
  realized speed below MAX_REALIZED_SPEED_M_S, residual RMS in [0, 1] (actions lie in [-1, 1]), scores in
  [0, 100];
- the .npz is a trajectory (no larger unpacked than a 600 s walk can be) of the columns a worker keeps, whose
  time column covers what the record says was walked.

A record that fails is *damaged*: it is reported with its key and the reason, and the episode runs again (its
files are overwritten by the rerun). Running again rather than stopping: a record is derived data and an episode
is deterministic, so the rerun restores exactly what the damage lost, and one bad file does not hold back a run of
hundreds; `--report-only` and `--plan` run nothing, so there a damaged record is reported (exit 1 for the
report). The digest detects damage (truncation, a flipped bit, an edit by hand, a replaced .npz), not a forger who
recomputes it; the physical bounds refuse the values no episode produces.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from reflexdsl.errors import UserError
from reflexdsl.fileio import MiB, read_input, remove_stale_temporaries, write_text_atomic
from reflexdsl.limits import MAX_REALIZED_SPEED_M_S, finite
from reflexdsl.trajectory import Trajectory

CACHE_FOLDER = "episodes"
# the trajectory columns the report reads (gait analysis, residual RMS, rendering, the push arrow)
KEPT_PREFIXES = ("residual.", "limit_torque.knee")
KEPT_COLUMNS = ("pelvis_tilt", "pelvis_tx", "pelvis_ty", "hip_flexion_r", "knee_angle_r", "ankle_angle_r",
                "hip_flexion_l", "knee_angle_l", "ankle_angle_l", "com_pos_x", "com_pos_y", "com_vel_x",
                "grf_r_x", "grf_r_y", "grf_l_x", "grf_l_y", "phase_r", "phase_l", "push_force")
PATH_FIELDS = ("topology", "params", "policy")  # in a record's spec, but not in its key (files count by content)
RECORD_FIELDS = ("key", "spec", "survived_s", "fell", "stop_reason", "distance_m", "speed_m_s", "steps", "return",
                 "residual_rms", "residual_params", "metrics", "analysis_error", "wall_s", "pid",
                 "trajectory_sha256", "digest")
MAX_RECORD_BYTES = 1 * MiB  # a record is ~1 KB of JSON
MAX_TRAJECTORY_BYTES = 256 * MiB  # unpacked: 600 s of 5-ms rows of ~30 columns is ~30 MB
MAX_JSON_DEPTH = 32
_HEX64 = re.compile(r"^[0-9a-f]{64}$")


def canonical(obj: Any) -> bytes:
    """The bytes a digest is taken over: JSON with sorted keys and no spaces (floats round-trip by repr)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()


def record_digest(record: dict) -> str:
    return hashlib.sha256(canonical({k: v for k, v in record.items() if k != "digest"})).hexdigest()


def identity(spec: dict) -> bytes:
    """What of an episode's spec its key names (the paths aside), as canonical JSON."""
    return canonical({k: v for k, v in spec.items() if k not in PATH_FIELDS})


class DamagedRecord(Exception):
    """A cached record that cannot be used; `reason` says why."""

    def __init__(self, key: str, reason: str):
        super().__init__(f"episode {key}: {reason}")
        self.key, self.reason = key, reason


@dataclass
class CacheState:
    """What the cache holds for a list of episodes: the verified results by key, and the damaged ones with why."""

    results: dict[str, dict] = field(default_factory=dict)
    damaged: dict[str, str] = field(default_factory=dict)


class Cache:
    def __init__(self, out_dir: str | Path):
        self.folder = Path(out_dir) / CACHE_FOLDER

    def result_path(self, key: str) -> Path:
        return self.folder / f"{key}.json"

    def trajectory_path(self, key: str) -> Path:
        return self.folder / f"{key}.npz"

    def has(self, key: str) -> bool:
        """Both files exist (not verified: `read` and `scan` verify)."""
        return self.result_path(key).is_file() and self.trajectory_path(key).is_file()

    def read(self, key: str, spec: dict) -> dict | None:
        """The verified result of the episode (`key`, `spec`), None when it is not cached; DamagedRecord when a
        record is there but cannot be used."""
        path = self.result_path(key)
        if not path.exists() and not self.trajectory_path(key).exists():
            return None
        record = _parse(key, path)
        check_record(record, key, spec)
        _check_trajectory(key, self.trajectory_path(key), record)
        return record

    def scan(self, episodes, known: CacheState | None = None) -> CacheState:
        """`read` of every episode (objects with `key` and `spec`), each key once; a result `known` holds (an
        earlier scan of this cache, verified then) is taken as it is, not read again."""
        state = CacheState()
        for e in {e.key: e for e in episodes}.values():
            if known is not None and e.key in known.results:
                state.results[e.key] = known.results[e.key]
                continue
            try:
                result = self.read(e.key, e.spec)
            except DamagedRecord as exc:
                state.damaged[e.key] = exc.reason
                continue
            if result is not None:
                state.results[e.key] = result
        return state

    def trajectory(self, key: str) -> Trajectory:
        return Trajectory.load(self.trajectory_path(key))

    def remove_stale(self) -> list[Path]:
        """The temporary files of writes a kill -9 cut short (fileio.remove_stale_temporaries)."""
        return remove_stale_temporaries(self.folder)


def write_record(folder: Path, key: str, spec: dict, result: dict, traj: Trajectory) -> dict:
    """Write an ended episode into the cache folder: its trajectory, then its result with both digests. The
    record is checked as any reader will check it first: one that would read as damaged is a bug (ValueError),
    never a file that reruns forever."""
    folder.mkdir(parents=True, exist_ok=True)
    npz = folder / f"{key}.npz"
    traj.save(npz)
    record = {**result, "trajectory_sha256": _sha256(npz.read_bytes())}
    record["digest"] = record_digest(record)
    try:
        check_record(json.loads(json.dumps(record)), key, spec)
    except DamagedRecord as exc:
        raise ValueError(f"the episode's own record fails the cache's check: {exc.reason}") from None
    write_text_atomic(folder / f"{key}.json", json.dumps(record, indent=2) + "\n")
    return record


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _parse(key: str, path: Path) -> dict:
    if not path.exists():
        raise DamagedRecord(key, f"{path.name} is missing (its trajectory is there)")
    try:  # a FIFO, a folder or a large file is refused unread
        data = read_input(path, "record", MAX_RECORD_BYTES)
    except UserError:
        raise DamagedRecord(key, f"{path.name} is not a record file of at most {MAX_RECORD_BYTES >> 20} MiB") from None
    try:
        return json.loads(data.decode("utf-8"))
    except RecursionError:
        raise DamagedRecord(key, f"{path.name} is nested too deeply") from None
    except ValueError as exc:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        raise DamagedRecord(key, f"{path.name} does not parse ({type(exc).__name__}: {str(exc)[:200]})") from None


# ------------------------------------------------------------------ the record's schema and bounds
def _whole(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _depth(value, depth: int = 0) -> int:
    if depth > MAX_JSON_DEPTH:
        return depth
    if isinstance(value, dict):
        return max((_depth(v, depth + 1) for v in value.values()), default=depth + 1)
    if isinstance(value, list):
        return max((_depth(v, depth + 1) for v in value), default=depth + 1)
    return depth


def check_record(record: Any, key: str, spec: dict) -> None:
    """DamagedRecord unless `record` (parsed JSON) is a sound record of the episode (`key`, `spec`): see the
    module's docstring for what that means."""
    from reflexdsl.agents.environments import WALKER_STEP_S

    def bad(reason: str) -> DamagedRecord:
        return DamagedRecord(key, reason)

    if not isinstance(record, dict):
        raise bad(f"the record is a JSON {type(record).__name__}, not an object")
    if set(record) != set(RECORD_FIELDS):
        missing, extra = sorted(set(RECORD_FIELDS) - set(record)), sorted(set(record) - set(RECORD_FIELDS))
        raise bad("its fields are not a record's" + (f"; missing {', '.join(missing)}" if missing else "")
                  + (f"; unknown {', '.join(map(str, extra))[:200]}" if extra else ""))
    if _depth(record) > MAX_JSON_DEPTH:
        raise bad("it is nested too deeply")
    if not (isinstance(record["digest"], str) and _HEX64.match(record["digest"])) \
            or record["digest"] != record_digest(record):
        raise bad("its digest does not match its content")
    if record["key"] != key:
        raise bad(f"it is the record of episode {str(record['key'])[:40]!r}")
    got = record["spec"]
    if not isinstance(got, dict) or identity(got) != identity(json.loads(json.dumps(spec))):
        raise bad("its spec is not the episode's (mode, speed, condition or start differ)")
    if not all(got.get(k) is None or isinstance(got.get(k), str) for k in PATH_FIELDS):
        raise bad("its spec's file names are not strings")
    duration = float(spec["duration_s"])
    survived, steps = record["survived_s"], record["steps"]
    if not (finite(survived) and 0 <= survived <= duration + 1e-6):
        raise bad(f"survived_s must be a number in [0, {duration:g}] s (the episode's length), got {survived!r}")
    most = math.ceil(duration / WALKER_STEP_S - 1e-9)
    if not (_whole(steps) and 1 <= steps <= most):
        raise bad(f"steps must be a whole number in [1, {most}] (env steps of {WALKER_STEP_S} s), got {steps!r}")
    if not (steps - 1) * WALKER_STEP_S - 1e-6 <= survived <= steps * WALKER_STEP_S + 1e-6:
        raise bad(f"{survived} s walked is not {steps} env steps of {WALKER_STEP_S} s")
    if not isinstance(record["fell"], bool):
        raise bad(f"fell must be true or false, got {record['fell']!r}")
    for name in ("stop_reason", "analysis_error"):
        if not (record[name] is None or (isinstance(record[name], str) and len(record[name]) <= 10_000)):
            raise bad(f"{name} must be null or a text, got a {type(record[name]).__name__}")
    distance, speed = record["distance_m"], record["speed_m_s"]
    if not (finite(speed) and abs(speed) <= MAX_REALIZED_SPEED_M_S):
        raise bad(f"speed_m_s must be a number within ±{MAX_REALIZED_SPEED_M_S:g} m/s (what a walker can "
                  f"average), got {speed!r}")
    if not (finite(distance) and abs(distance - speed * max(survived, 1e-9)) <= 1e-6 * (1 + abs(distance))):
        raise bad(f"distance_m must be speed_m_s x survived_s, got {distance!r}")
    if not finite(record["return"]):
        raise bad(f"return must be a finite number, got {record['return']!r}")
    if not (finite(record["wall_s"]) and record["wall_s"] >= 0) or not (_whole(record["pid"]) and record["pid"] >= 0):
        raise bad("wall_s and pid must be numbers >= 0")
    rms = record["residual_rms"]
    if not (isinstance(rms, dict) and all(finite(v) and 0 <= v <= 1 + 1e-9 for v in rms.values())):
        raise bad("residual_rms must map each slot to an RMS in [0, 1] (actions lie in [-1, 1])")
    slots = record["residual_params"]
    if not (isinstance(slots, dict) and all(isinstance(v, str) for v in slots.values())):
        raise bad("residual_params must map each slot to a parameter name")
    metrics = record["metrics"]
    if (metrics is None) == (record["analysis_error"] is None):
        raise bad("exactly one of metrics and analysis_error must be given")
    if metrics is not None:
        _check_metrics(metrics, bad)
    if not (isinstance(record["trajectory_sha256"], str) and _HEX64.match(record["trajectory_sha256"])):
        raise bad("trajectory_sha256 must be 64 hex digits")


def _check_metrics(metrics: Any, bad) -> None:
    if not isinstance(metrics, dict):
        raise bad(f"metrics must be an object, got a {type(metrics).__name__}")
    for name, value in metrics.items():
        if not _plain_leaves(value):
            raise bad(f"metrics.{name} must hold numbers (finite or NaN), texts, flags or nulls")
        if name.startswith("score_") and finite(value) and not 0 <= value <= 100:
            raise bad(f"metrics.{name} is a score in [0, 100] %, got {value}")
        if name.endswith("speed_m_s") and finite(value) and abs(value) > MAX_REALIZED_SPEED_M_S:
            raise bad(f"metrics.{name} must lie within ±{MAX_REALIZED_SPEED_M_S:g} m/s, got {value}")
        if name.startswith("n_cycles") and not (_whole(value) and value >= 0):
            raise bad(f"metrics.{name} must be a whole number >= 0, got {value!r}")


def _plain_leaves(value) -> bool:
    """Numbers (finite or NaN: `analyze` has no value for some), texts, flags and nulls, in lists and objects."""
    if isinstance(value, dict):
        return all(isinstance(k, str) and _plain_leaves(v) for k, v in value.items())
    if isinstance(value, list):
        return all(_plain_leaves(v) for v in value)
    if isinstance(value, float):
        return not math.isinf(value)
    if isinstance(value, int) and not isinstance(value, bool):
        return finite(value)  # not an integer of hundreds of digits
    return value is None or isinstance(value, str | bool)


def _check_trajectory(key: str, path: Path, record: dict) -> None:
    """The .npz beside a checked record: the file its digest names, a trajectory of the columns the report
    reads, no larger unpacked than MAX_TRAJECTORY_BYTES, whose time covers what the record says was walked."""
    def bad(reason: str) -> DamagedRecord:
        return DamagedRecord(key, reason)

    try:  # a FIFO, a folder or a large file is refused unread
        data = read_input(path, "trajectory", MAX_TRAJECTORY_BYTES)
    except UserError:
        raise bad(f"{path.name} is missing or not a trajectory file") from None
    if _sha256(data) != record["trajectory_sha256"]:
        raise bad(f"{path.name} is not the trajectory its record was written with (digest)")
    try:
        with zipfile.ZipFile(path) as archive:
            if sum(info.file_size for info in archive.infolist()) > MAX_TRAJECTORY_BYTES:
                raise bad(f"{path.name} unpacks to more than {MAX_TRAJECTORY_BYTES >> 20} MiB")
        traj = Trajectory.load(path)
    except (UserError, zipfile.BadZipFile, OSError) as exc:
        raise bad(f"{path.name} is not a trajectory ({getattr(exc, 'message', exc)})") from None
    foreign = [c for c in traj.columns if c not in KEPT_COLUMNS and not c.startswith(KEPT_PREFIXES)]
    if foreign or not traj.columns:
        raise bad(f"{path.name} does not hold the columns a worker keeps" + (f" ({foreign[0][:40]!r})" if foreign
                                                                             else ""))
    time = np.asarray(traj.time)
    if time.ndim != 1 or len(time) == 0 or time.dtype.kind != "f" or not np.isfinite(time).all() \
            or np.any(np.diff(time) <= 0):
        raise bad(f"{path.name}: its time column is not increasing finite seconds")
    if any(np.asarray(v).shape != time.shape for v in traj.columns.values()):
        raise bad(f"{path.name}: its columns differ in length")
    if not -1e-6 <= time[-1] <= record["survived_s"] + 1e-6 or time[-1] < record["survived_s"] - 0.05:
        raise bad(f"{path.name} covers {time[-1]:.3f} s, the record says {record['survived_s']:.3f} s were walked")
