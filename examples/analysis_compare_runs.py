"""Compare several runs side by side, as the paper compares controllers at target speeds.

Three synthetic "controllers" walk at 0.8 and 1.2 m/s: one close to the human means, one with a stiff
knee and a left-right hip offset, one with irregular strides and noisy joints. The figures put the
runs next to each other and the tables group them by target speed, best values in bold.
Run: .venv/bin/python examples/analysis_compare_runs.py --out out/examples/compare
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from reflexdsl.analysis import format_table, run_analysis
from reflexdsl.analysis.synthetic import synthetic_gait


def controllers(speed: float, rng: np.random.Generator) -> dict:
    stride = 1.26 if speed < 1.0 else 1.11
    return {
        "human-like": synthetic_gait(speed_m_s=speed + 0.01, stride_time_s=stride, n_strides=14),
        "stiff knee": synthetic_gait(speed_m_s=speed + 0.08, stride_time_s=stride * 0.9, n_strides=14,
                                     shift_deg={"knee": -9.0, "ankle": 4.0}, left_shift_deg={"hip": 3.0},
                                     grf_scale=1.25),
        "irregular": synthetic_gait(speed_m_s=speed - 0.04, stride_times_s=stride * rng.uniform(0.9, 1.1, 14),
                                    noise_deg=2.0, shift_deg={"hip": 6.0}, seed=int(rng.integers(1 << 31))),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/examples/analysis_compare_runs"))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    rng = np.random.default_rng(args.seed)
    walks, labels, speeds = [], [], []
    for speed in (0.8, 1.2):
        for label, walk in controllers(speed, rng).items():
            walks.append(walk)
            labels.append(label)
            speeds.append(speed)
    result = run_analysis(walks, labels=labels, out_dir=args.out, target_speed=speeds)
    print(format_table(result))
    print(f"files in {args.out}: {', '.join(result['files'])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
