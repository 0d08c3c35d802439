"""Recorded walker trajectories: one time column, named data columns, and string/number metadata.

The walker writes them; the gait analysis reads them. Both `.npz` and OpenSim-style `.sto` hold the
same content. Column names (all optional except `time`; docs/TRAJECTORY.md lists them with units):

- coordinates in the figures' convention (x forward, y up; rad and m): pelvis_tilt, pelvis_tx, pelvis_ty,
  hip_flexion_r, knee_angle_r, ankle_angle_r, hip_flexion_l, knee_angle_l, ankle_angle_l; speeds `<name>_u`
- com_pos_x, com_pos_y, com_vel_x, com_vel_y: whole-body centre of mass (m, m/s)
- grf_r_x, grf_r_y, grf_l_x, grf_l_y: ground reaction force per foot (N; y vertical)
- phase_r, phase_l: gait phase per leg, 0..4 = EarlyStance, LateStance, Liftoff, Swing, Landing
- `<muscle>.excitation`, `<muscle>.activation`, `<muscle>.force` (force in N) for muscles like soleus_r
- `limit_torque.<coordinate>`: soft joint-limit torque (N m)
- `residual.<slot>`: residual action per slot (dimensionless, in [-1, 1])

Metadata carries at least `body_weight_N` when GRFs are present.
"""

from __future__ import annotations

import io
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from reflexdsl.errors import UserError
from reflexdsl.fileio import atomic_write as _atomic_write
from reflexdsl.fileio import input_file

# a recording of the longest walk (600 s, 5-ms rows of ~100 columns) is ~100 MB as .sto text or unpacked .npz
MAX_TRAJECTORY_BYTES = 512 << 20

COORDINATES = (
    "pelvis_tilt", "pelvis_tx", "pelvis_ty",
    "hip_flexion_r", "knee_angle_r", "ankle_angle_r",
    "hip_flexion_l", "knee_angle_l", "ankle_angle_l",
)


@dataclass
class Trajectory:
    time: np.ndarray
    columns: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict[str, str | float | int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.time = np.asarray(self.time, dtype=float)
        for name, values in self.columns.items():
            values = np.asarray(values, dtype=float)
            if values.shape != self.time.shape:
                raise ValueError(f"column {name!r} has shape {values.shape}, time has {self.time.shape}")
            self.columns[name] = values

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        return self.columns[name]

    def __contains__(self, name: str) -> bool:
        return name == "time" or name in self.columns

    def __len__(self) -> int:
        return len(self.time)

    @property
    def names(self) -> list[str]:
        return list(self.columns)

    def require(self, *names: str) -> None:
        """Raise a UserError naming every missing column."""
        missing = [n for n in names if n not in self]
        if missing:
            source = self.meta.get("source", "the trajectory")
            raise UserError(
                f"{source} lacks column(s) {', '.join(missing)}",
                hint="record it with `reflexdsl walk ... --sto FILE` (docs/TRAJECTORY.md lists the columns)",
                exit_code=1,
            )

    # ---------------------------------------------------------------- files
    def save(self, path: str | os.PathLike) -> Path:
        """Write `.npz` or `.sto` (by suffix), atomically."""
        path = Path(path)
        if path.suffix == ".npz":
            buffer = io.BytesIO()
            meta_keys = np.array(list(self.meta.keys()), dtype=str)
            meta_values = np.array([str(v) for v in self.meta.values()], dtype=str)
            np.savez_compressed(
                buffer, time=self.time, column_names=np.array(self.names, dtype=str),
                data=np.stack([self.columns[n] for n in self.names], axis=1) if self.columns
                else np.zeros((len(self.time), 0)),
                meta_keys=meta_keys, meta_values=meta_values,
            )
            _atomic_write(path, buffer.getvalue())
        elif path.suffix == ".sto":
            _atomic_write(path, self.to_sto().encode())
        else:
            raise UserError(f"cannot write {path}: the suffix must be .sto or .npz")
        return path

    def to_sto(self) -> str:
        names = ["time", *self.names]
        lines = [str(self.meta.get("name", "reflexdsl")), "version=1", f"nRows={len(self.time)}",
                 f"nColumns={len(names)}", "inDegrees=no"]
        for key, value in self.meta.items():
            if key != "name":
                lines.append(f"{key}={value}")
        lines.append("endheader")
        lines.append("\t".join(names))
        data = np.column_stack([self.time] + [self.columns[n] for n in self.names])
        body = io.StringIO()
        np.savetxt(body, data, delimiter="\t", fmt="%.8g")
        return "\n".join(lines) + "\n" + body.getvalue()

    @classmethod
    def load(cls, path: str | os.PathLike) -> Trajectory:
        """Read `.npz` or `.sto`. Bad files raise UserError (exit code 1), never a traceback."""
        path = Path(path)
        if not path.exists():
            raise UserError(f"{path}: no such file", exit_code=1)
        input_file(path, "trajectory", MAX_TRAJECTORY_BYTES)  # a FIFO or a device is refused unread
        try:
            if path.suffix == ".npz":
                traj = cls._load_npz(path)
            elif path.suffix in (".sto", ".mot"):
                traj = cls._load_sto(path)
            else:
                raise UserError(f"{path}: unknown trajectory format", hint="use a .sto or .npz file", exit_code=2)
        except UserError:
            raise
        except Exception as exc:  # any parse failure of a user file becomes a message
            raise UserError(f"{path}: not a readable trajectory ({exc})", exit_code=1) from exc
        traj.meta.setdefault("source", str(path))
        return traj

    @classmethod
    def _load_npz(cls, path: Path) -> Trajectory:
        import zipfile

        with zipfile.ZipFile(path) as archive:  # np.load would unpack a member of any size
            if sum(info.file_size for info in archive.infolist()) > MAX_TRAJECTORY_BYTES:
                raise UserError(f"{path}: unpacks to more than {MAX_TRAJECTORY_BYTES >> 20} MiB; not a recording",
                                exit_code=1)
        with np.load(path, allow_pickle=False) as z:
            names = [str(n) for n in z["column_names"]]
            data = z["data"]
            meta = {str(k): _parse_meta(str(v)) for k, v in zip(z["meta_keys"], z["meta_values"], strict=True)}
            return cls(z["time"], {n: data[:, i] for i, n in enumerate(names)}, meta)

    @classmethod
    def _load_sto(cls, path: Path) -> Trajectory:
        text = path.read_text()
        head, sep, body = text.partition("endheader")
        if not sep:
            raise UserError(f"{path}: no 'endheader' line; not an OpenSim .sto file", exit_code=1)
        meta: dict[str, str | float | int] = {}
        header_lines = head.strip().splitlines()
        if header_lines:
            meta["name"] = header_lines[0].strip()
        for line in header_lines[1:]:
            key, eq, value = line.partition("=")
            if eq and key.strip() not in ("version", "nRows", "nColumns", "inDegrees"):
                meta[key.strip()] = _parse_meta(value.strip())
        rows = body.strip().splitlines()
        if not rows:
            raise UserError(f"{path}: no column header after 'endheader'", exit_code=1)
        names = rows[0].split("\t") if "\t" in rows[0] else rows[0].split()
        if not names or names[0] != "time":
            raise UserError(f"{path}: the first column must be 'time'", exit_code=1)
        data = np.loadtxt(io.StringIO("\n".join(rows[1:])), ndmin=2) if len(rows) > 1 else np.zeros((0, len(names)))
        if data.shape[1] != len(names):
            raise UserError(f"{path}: {len(names)} column names but {data.shape[1]} values per row", exit_code=1)
        in_degrees = "inDegrees=yes" in head
        columns = {n: data[:, i].copy() for i, n in enumerate(names[1:], start=1)}
        if in_degrees:
            for n in COORDINATES:
                if n in columns and n not in ("pelvis_tx", "pelvis_ty"):
                    columns[n] = np.radians(columns[n])
        return cls(data[:, 0], columns, meta)


def _parse_meta(value: str) -> str | float | int:
    try:
        number = float(value)
    except ValueError:
        return value
    if math.isfinite(number) and number.is_integer() and "." not in value and "e" not in value.lower():
        return int(number)
    return number
