"""Analyse one synthetic walk the way `reflexdsl walk ... --analyze DIR` analyses a real one.

The walk follows the human reference means, so its kinematic scores are 100 and its left-right
differences and stride variability are 0: a check that the pipeline reads angles, signs and offsets
the way the band expects. Run: .venv/bin/python examples/analysis_synthetic_walk.py --out out/examples/walk
"""

from __future__ import annotations

import argparse
from pathlib import Path

from reflexdsl.analysis import format_table, run_analysis
from reflexdsl.analysis.synthetic import synthetic_gait
from reflexdsl.trajectory import Trajectory


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/examples/analysis_synthetic_walk"))
    args = parser.parse_args(argv)

    walk = synthetic_gait(speed_m_s=1.2, stride_time_s=1.1, n_strides=20, name="synthetic-1.2")
    sto = walk.save(args.out / "walk.sto")  # the same file format the walker records
    result = run_analysis([Trajectory.load(sto)], labels=["synthetic"], out_dir=args.out, target_speed=1.2)
    print(format_table(result))
    run = result["runs"][0]
    print(f"kinematic average {run['score_avg']:.1f}, GRF {run['score_grf']:.1f}, "
          f"{run['n_cycles']} cycles; files in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
