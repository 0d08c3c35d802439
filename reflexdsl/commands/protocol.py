"""`reflexdsl protocol FILE --out DIR`: the paper's evaluation protocol (or yours) as one command: every
(controller, condition, start) episode in parallel, cached under DIR, then the report (Tables 3-9, Figs. 3-13)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from reflexdsl.errors import UserError

from .common import command_parser

EXAMPLES = """examples:
  reflexdsl protocol protocols/quick.toml --out out/quick            # a few minutes on 2 cores
  reflexdsl protocol protocols/paper.toml --out out/paper --workers 16
  reflexdsl protocol protocols/paper.toml --out out/paper --plan     # episode count and what is cached, no run
  reflexdsl protocol protocols/paper.toml --out out/paper --report-only --no-render
"""


def register(subparsers) -> None:
    p = command_parser(
        subparsers, "protocol", help="run an evaluation protocol (the paper's §4) and write its report",
        description="Run every (controller, condition, start) episode a protocol file lists, in parallel, caching "
                    "each under DIR/episodes (a rerun after Ctrl-C or a crash continues; a changed controller "
                    "reruns only its episodes), then write DIR/report.md and DIR/report.html with the paper's "
                    "Tables 3-9 and Figs. 3-13, the paper's values beside ours. docs/PROTOCOL.md has the format.",
        examples=EXAMPLES)
    p.add_argument("protocol", metavar="FILE", help="a protocol file (.toml), e.g. protocols/quick.toml")
    p.add_argument("--out", required=True, metavar="DIR", help="run folder: the episode cache and the report")
    p.add_argument("--workers", type=int, help="worker processes (default: the number of CPUs)")
    p.add_argument("--batch", type=int, default=16, metavar="N",
                   help="episodes each worker runs side by side in one vector env (default 16, fewer when that "
                        "keeps every worker busy; 1: one env per episode); an episode's result does not depend on it")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local process pool (default) or Ray (pip install '.[ray]')")
    p.add_argument("--ray-address", help="with --backend ray: the cluster to join (default: start one here)")
    p.add_argument("--plan", action="store_true", help="print the episodes and what is cached; run nothing")
    p.add_argument("--report-only", action="store_true", help="write the report from the cache; run nothing")
    p.add_argument("--no-render", action="store_true",
                   help="skip the rendered figures (Figs. 9, 13) and videos (they need MUJOCO_GL=egl headless)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from reflexdsl.protocol import Cache, Interrupted, load_protocol, plan_episodes, run_plan, write_report

    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers must be at least 1, got {args.workers}")
    if not 1 <= args.batch <= 1024:
        raise UserError(f"--batch must be a whole number in [1, 1024], got {args.batch}")
    protocol = load_protocol(args.protocol)
    if not args.plan:
        try:
            Path(args.out).mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"--out {args.out}: cannot make the run folder ({exc.strerror})") from None
    plan = plan_episodes(protocol)
    for r in plan.controllers:
        if r.missing:
            print(f"missing  {r.controller.name}: {r.missing} (its rows say so)", file=sys.stderr)
    unique = plan.unique()
    cache = Cache(args.out)
    cached = sum(cache.has(e.key) for e in unique)
    print(f"protocol {args.protocol}: {len(plan.controllers)} controllers, {len(protocol.conditions)} conditions, "
          f"{len(unique)} episodes ({cached} cached)", file=sys.stderr)
    if args.plan:
        for e in plan.episodes:
            c = plan.controllers[e.controller].controller
            print(f"{e.key}  {'cached' if cache.has(e.key) else 'to run':6}  {c.name:40} {e.condition:24} "
                  f"start {e.start} (seed {e.spec['seed']})")
        return 0
    stats_text = ""
    if not args.report_only:
        try:
            stats = run_plan(plan, args.out, workers=args.workers, backend=args.backend,
                             progress=not args.no_progress, ray_address=args.ray_address, batch=args.batch)
        except Interrupted as exc:
            print(f"interrupted: {exc.done} of {exc.total} episodes are cached in {cache.folder}; rerun the same "
                  "command to continue", file=sys.stderr)
            return 130
        per = sum(stats.episode_s) / len(stats.episode_s) if stats.episode_s else None
        stats_text = (f"Episodes: {stats.planned} ({stats.cached} from the cache, {stats.ran} run now in "
                      f"{stats.wall_s:.0f} s" + (f", {per:.2f} s of one worker per episode" if per else "") + ").")
        print(stats_text, file=sys.stderr)
        for key, message in stats.errors.items():
            print(f"failed   episode {key}: {message}", file=sys.stderr)
    started = time.perf_counter()
    files = write_report(plan, args.out, stats_text, render=not args.no_render)
    print(f"wrote    {', '.join(str(f) for f in files)} ({time.perf_counter() - started:.0f} s)", file=sys.stderr)
    return 1 if not args.report_only and stats.errors else 0
