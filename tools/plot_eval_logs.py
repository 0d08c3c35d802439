"""Plot one column of several runs' eval.csv against the training step, one line per run.

    python tools/plot_eval_logs.py docs/results/training_logs/residual12_{ft25,ft8,ft6,ftm10}.eval.csv \\
        --column speed --hline 1.2 --out docs/results/residual_speed1.2/stage2_speed.png

Each file is an `eval.csv` written by `reflexdsl train` (columns step, return, length, fell, survival_s, speed,
reward/...). The label of a line is the file name up to its first dot, without a `residual12_` prefix.
Behind the stage-2 figure of docs/NOTES-2026.md (the 2026-12-13 and 2026-12-14 training entries).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path


def read_column(path: Path, column: str) -> tuple[list[int], list[float]]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows or column not in rows[0]:
        raise SystemExit(f"{path}: no column {column!r} (columns: {', '.join(rows[0]) if rows else 'none'})")
    return [int(r["step"]) for r in rows], [float(r[column]) for r in rows]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("logs", nargs="+", type=Path, help="eval.csv files")
    parser.add_argument("--column", default="speed", help="column to plot (default speed)")
    parser.add_argument("--hline", type=float, help="draw a horizontal reference line at this value")
    parser.add_argument("--title", help="figure title")
    parser.add_argument("--ylabel", help="y-axis label (default: the column)")
    parser.add_argument("--out", type=Path, required=True, help="PNG file to write (an SVG is written beside it)")
    args = parser.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    for path in args.logs:
        if not path.is_file():
            raise SystemExit(f"no such file: {path}")
        steps, values = read_column(path, args.column)
        # a run folder's own eval.csv is labelled by its folder
        label = path.parent.name if path.name == "eval.csv" else path.name.split(".")[0].removeprefix("residual12_")
        ax.plot([s / 1000 for s in steps], values, marker="o", markersize=3, label=label)
    if args.hline is not None:
        ax.axhline(args.hline, color="black", linewidth=1, linestyle="--", label=f"{args.hline:g}")
    ax.set_xlabel("training step (thousands)")
    ax.set_ylabel(args.ylabel or args.column)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if args.title:
        ax.set_title(args.title)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)
    fig.savefig(args.out.with_suffix(".svg"))
    print(f"wrote {args.out} and {args.out.with_suffix('.svg')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
