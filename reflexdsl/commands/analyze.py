"""`reflexdsl analyze TRAJ [TRAJ ...] --out DIR`: the paper's gait metrics, reference scores, tables, figures."""

from __future__ import annotations

import sys

from . import options


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "analyze",
        help="gait metrics, human-reference scores, tables and figures from recorded walks",
        description="Detect gait cycles in recorded trajectories (.sto or .npz), score hip, knee, ankle and "
                    "vertical GRF against a human reference band, measure speed, stride, symmetry and "
                    "variability, and write metrics.json, table.md and figures (PNG and SVG) to DIR. "
                    "docs/ANALYSIS.md defines every number. Put the trajectories first: --labels and "
                    "--speed take several values.",
    )
    parser.add_argument("trajectories", nargs="+", metavar="TRAJ", help="trajectory files (.sto or .npz)")
    parser.add_argument("--labels", nargs="+", metavar="LABEL", help="one name per trajectory (default: file names)")
    parser.add_argument("--reference", default="bovi2011", metavar="NAME|FILE",
                        help="shipped band name (bovi2011) or a band file (default: bovi2011)")
    parser.add_argument("--speed", type=float, nargs="+", metavar="V",
                        help="target speed in m/s: one for all trajectories or one per trajectory")
    parser.add_argument("--skip-first", type=int, default=2, metavar="N",
                        help="gait cycles dropped at the start, both legs counted (default: 2)")
    parser.add_argument("--skip-last", type=int, default=1, metavar="N",
                        help="gait cycles dropped at the end (default: 1)")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    parser.add_argument("--no-figures", action="store_true", help="write metrics and tables only")
    parser.set_defaults(func=run)


def run(args) -> int:
    from reflexdsl.analysis import format_table, run_analysis
    from reflexdsl.errors import UserError
    from reflexdsl.trajectory import Trajectory

    for name in ("skip_first", "skip_last"):
        if getattr(args, name) < 0:
            raise UserError(f"--{name.replace('_', '-')} must be >= 0 (got {getattr(args, name)})", exit_code=2)
    if args.labels is not None and len(args.labels) != len(args.trajectories):
        raise UserError(f"--labels gives {len(args.labels)} name(s) for {len(args.trajectories)} trajectories",
                        hint="give one label per trajectory", exit_code=2)
    if args.speed is not None:
        if len(args.speed) not in (1, len(args.trajectories)):
            raise UserError(f"--speed gives {len(args.speed)} value(s) for {len(args.trajectories)} trajectories",
                            hint="give one speed for all or one per trajectory", exit_code=2)
        if any(not v > 0 for v in args.speed):
            raise UserError("--speed must be positive (m/s)", exit_code=2)
    options.check_all(args, {"--speed": options.speed, "--skip-first": options.whole(0, 10_000),
                             "--skip-last": options.whole(0, 10_000)})
    options.output_path(args.out, "--out", folder=True)
    trajectories = [Trajectory.load(path) for path in args.trajectories]
    result = run_analysis(trajectories, labels=args.labels, reference=args.reference, out_dir=args.out,
                          target_speed=args.speed, skip_first=args.skip_first, skip_last=args.skip_last,
                          figures=not args.no_figures)
    print(format_table(result))
    print(f"wrote {', '.join(result['files'])} to {args.out}", file=sys.stderr)
    return 0
