"""`reflexdsl protocol FILE --out DIR`: the paper's evaluation protocol (or yours) as one command: every
(controller, condition, start) episode in parallel, cached under DIR, then the report (Tables 3-9, Figs. 3-13)."""

from __future__ import annotations

import contextlib
import sys
import time
from pathlib import Path

from reflexdsl.errors import UserError
from reflexdsl.fileio import folder_takes_files, remove_stale_temporaries

from . import options
from .common import command_parser

LOCK = ".protocol.lock"  # held (flock) while a run writes the folder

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
    p.add_argument("--workers", type=options.whole(1, 1024), help="worker processes (default: the number of CPUs)")
    p.add_argument("--batch", type=options.whole(1, 1024), default=16, metavar="N",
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
    from reflexdsl.protocol import Cache, load_protocol, plan_episodes
    from reflexdsl.protocol.report import output_problems

    if args.backend == "ray":
        options.ray_address(args.ray_address, "--ray-address")
    elif args.ray_address is not None:
        raise UserError("--ray-address is for --backend ray")
    protocol = load_protocol(args.protocol)
    out = Path(args.out)
    options.output_path(out, "--out", folder=True)  # before any episode runs: a file or /proc is refused now
    problems = output_problems(out)
    if problems:
        raise UserError("; ".join(problems), hint="move it away or choose another --out")
    plan = plan_episodes(protocol)
    with _run_folder(out, create=not args.plan):
        return _run(args, plan, protocol, Cache(out))


def _run(args, plan, protocol, cache) -> int:
    from reflexdsl.protocol import Interrupted, run_plan, write_report

    for r in plan.controllers:
        if r.missing:
            print(f"missing  {r.controller.name}: {r.missing} (its rows say so)", file=sys.stderr)
    unique = plan.unique()
    state = cache.scan(unique)
    names = {e.key: e for e in plan.episodes}
    for key, reason in state.damaged.items():
        e = names[key]
        c = plan.controllers[e.controller].controller
        then = "it runs again" if not (args.plan or args.report_only) else "it counts as not run"
        print(f"damaged  episode {key} ({c.name}, {e.condition}, start {e.start}): {reason}; {then}",
              file=sys.stderr)
    print(f"protocol {args.protocol}: {len(plan.controllers)} controllers, {len(protocol.conditions)} conditions, "
          f"{len(unique)} episodes ({len(state.results)} cached"
          + (f", {len(state.damaged)} damaged" if state.damaged else "") + ")", file=sys.stderr)
    if args.plan:
        for e in plan.episodes:
            c = plan.controllers[e.controller].controller
            status = "cached" if e.key in state.results else "damaged" if e.key in state.damaged else "to run"
            print(f"{e.key}  {status:7}  {c.name:40} {e.condition:24} start {e.start} (seed {e.spec['seed']})")
        return 0
    stats_text = ""
    if not args.report_only:
        try:
            stats = run_plan(plan, args.out, workers=args.workers, backend=args.backend,
                             progress=not args.no_progress, ray_address=args.ray_address, batch=args.batch,
                             state=state)
        except Interrupted as exc:
            print(f"interrupted: {exc.done} of {exc.total} episodes are cached in {cache.folder}; rerun the same "
                  "command to continue", file=sys.stderr)
            return 130
        per = sum(stats.episode_s) / len(stats.episode_s) if stats.episode_s else None
        stats_text = (f"Episodes: {stats.planned} ({stats.cached} from the cache, {stats.ran} run now in "
                      f"{stats.wall_s:.0f} s" + (f", {per:.2f} s of one worker per episode" if per else "")
                      + (f"; {len(stats.damaged)} damaged records run again" if stats.damaged else "") + ").")
        print(stats_text, file=sys.stderr)
        for key, message in stats.errors.items():
            print(f"failed   episode {key}: {message}", file=sys.stderr)
        # the report reads the cache as the run left it: the records it wrote, verified; those verified above stay
        state = cache.scan(plan.episodes, known=state)
    started = time.perf_counter()
    files = write_report(plan, args.out, stats_text, render=not args.no_render, state=state)
    print(f"wrote    {', '.join(str(f) for f in files)} ({time.perf_counter() - started:.0f} s)", file=sys.stderr)
    if args.report_only and state.damaged:
        raise UserError(f"{len(state.damaged)} cached episode record(s) in {cache.folder} are damaged (listed above); "
                        "the report counts them as not run", hint="rerun without --report-only to run them again",
                        exit_code=1)
    return 1 if not args.report_only and stats.errors else 0


@contextlib.contextmanager
def _run_folder(out: Path, create: bool):
    """The run folder, made if `create`, held with a lock for the run, so that two runs never write one cache, and
    then its stale temporaries removed (under the lock: another run's writes in flight are not stale); nothing is
    made or held for --plan."""
    if not create:
        yield
        return
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out}: cannot make the run folder ({exc.strerror})") from None
    why = folder_takes_files(out)
    if why is not None:
        raise UserError(f"--out {out}: nothing can be written there ({why})")
    from reflexdsl.protocol.report import REPORT_HTML, REPORT_MD, RESULTS_JSON

    with _lock(out):
        remove_stale_temporaries(out, {REPORT_MD, REPORT_HTML, RESULTS_JSON})
        yield


@contextlib.contextmanager
def _lock(out: Path):
    """An exclusive flock on DIR/.protocol.lock for the block; UserError if another run holds it."""
    try:
        import fcntl
    except ImportError:  # not on this system: no lock (two runs on one folder are the user's to avoid)
        yield
        return
    with open(out / LOCK, "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise UserError(f"--out {out}: another `reflexdsl protocol` is running on this folder",
                            hint="wait for it, or choose another --out") from None
        yield
