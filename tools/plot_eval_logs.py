"""Plot columns of several runs' eval.csv against the training step, one line per run, one panel per column.

    python tools/plot_eval_logs.py docs/results/training_logs/residual12_{ft25,ft8,ft6,ftm10}.eval.csv \\
        --column speed --hline 1.2 --out docs/results/residual_speed1.2/stage2_speed.png
    python tools/plot_eval_logs.py docs/results/campaign/{dep,e2e}_speed1.2/eval.csv \\
        policies/residual_h0918_rs2_speed1.2/eval.csv --labels DEP-RL,E2E-RL,Residual-Reflex \\
        --column survival_s --hline 25 --column return --hline nan --column speed --hline 1.2 --out F.png

`--hline` pairs with `--column` in order (nan: no line in that panel).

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


def _label(path: Path) -> str:
    # a run folder's own eval.csv is labelled by its folder
    return path.parent.name if path.name == "eval.csv" else path.name.split(".")[0].removeprefix("residual12_")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("logs", nargs="+", type=Path, help="eval.csv files")
    parser.add_argument("--column", action="append", help="column to plot, one panel each (default speed)")
    parser.add_argument("--hline", type=float, action="append", default=[],
                        help="a horizontal reference line in the panel of the same position (nan: none)")
    parser.add_argument("--labels", help="comma-separated labels of the logs, in order (default: from the names)")
    parser.add_argument("--title", help="figure title")
    parser.add_argument("--ylabel", help="y-axis label (default: the column)")
    parser.add_argument("--out", type=Path, required=True, help="PNG file to write (an SVG is written beside it)")
    args = parser.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = args.column or ["speed"]
    labels = args.labels.split(",") if args.labels else [_label(path) for path in args.logs]
    if len(labels) != len(args.logs):
        raise SystemExit(f"--labels gives {len(labels)} labels for {len(args.logs)} logs")
    fig, axes = plt.subplots(len(columns), 1, figsize=(7, 2.2 + 2.2 * len(columns)), constrained_layout=True,
                             sharex=True, squeeze=False)
    for k, (ax, column) in enumerate(zip(axes[:, 0], columns)):
        for path, label in zip(args.logs, labels):
            if not path.is_file():
                raise SystemExit(f"no such file: {path}")
            steps, values = read_column(path, column)
            ax.plot([s / 1000 for s in steps], values, marker="o", markersize=3, label=label)
        line = args.hline[k] if k < len(args.hline) else None
        if line is not None and line == line:  # nan: none
            ax.axhline(line, color="black", linewidth=1, linestyle="--", label=f"{line:g}")
        ax.set_ylabel(args.ylabel if args.ylabel and len(columns) == 1 else column)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel("training step (thousands)")
    if args.title:
        axes[0, 0].set_title(args.title)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)
    fig.savefig(args.out.with_suffix(".svg"))
    print(f"wrote {args.out} and {args.out.with_suffix('.svg')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
