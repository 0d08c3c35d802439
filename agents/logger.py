"""Run logs: one CSV per kind of row (train.csv, eval.csv) and the same scalars in TensorBoard.

A CSV gains a column when a row brings a new key (the file is rewritten with the wider header; rows
are written every few thousand steps, so this stays cheap). Resuming appends to the existing files
after dropping the rows logged past the checkpoint it resumes from.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path


class RunLogger:
    def __init__(self, run_dir: Path, tensorboard: bool = True):
        self.run_dir = Path(run_dir)
        self.writer = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(log_dir=str(self.run_dir / "tensorboard"))

    def write(self, kind: str, step: int, values: dict[str, float]) -> None:
        row = {"step": step, **{key: _format(value) for key, value in values.items()}}
        path = self.run_dir / f"{kind}.csv"
        columns, rows = _read(path)
        new_columns = [key for key in row if key not in columns]
        if new_columns or not path.exists():
            columns = columns + new_columns
            with path.open("w", newline="") as handle:
                writer = csv.DictWriter(handle, fieldnames=columns)
                writer.writeheader()
                writer.writerows(rows + [row])
        else:
            with path.open("a", newline="") as handle:
                csv.DictWriter(handle, fieldnames=columns).writerow(row)
        if self.writer is not None:
            for key, value in values.items():
                if isinstance(value, int | float) and math.isfinite(value):
                    self.writer.add_scalar(f"{kind}/{key}", value, step)

    def truncate_after(self, step: int) -> None:
        """Drop CSV rows logged after `step` (a resumed run repeats the steps after its checkpoint)."""
        for path in self.run_dir.glob("*.csv"):
            columns, rows = _read(path)
            kept = [row for row in rows if float(row["step"]) <= step]
            if len(kept) != len(rows):
                with path.open("w", newline="") as handle:
                    writer = csv.DictWriter(handle, fieldnames=columns)
                    writer.writeheader()
                    writer.writerows(kept)

    def flush(self) -> None:
        if self.writer is not None:
            self.writer.flush()

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


def read_csv(path: Path) -> list[dict[str, str]]:
    return _read(Path(path))[1]


def _read(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    if not path.exists() or path.stat().st_size == 0:
        return [], []
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        rows = list(reader)
        return list(reader.fieldnames or []), rows


def _format(value):
    return f"{value:.6g}" if isinstance(value, float) else value
