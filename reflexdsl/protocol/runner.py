"""Running a protocol's episodes: what the cache lacks, in parallel (a local process pool, or Ray), with a
progress bar and an ETA. Each worker writes its episode into the cache itself, so Ctrl-C or a crash loses only
the episodes still running; a rerun continues from there."""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

from reflexdsl.errors import UserError

from .episodes import Cache, Episode, Plan, run_one


class Interrupted(Exception):
    """Ctrl-C during the run: `done` episodes are in the cache, `total` were planned."""

    def __init__(self, done: int, total: int):
        super().__init__(f"interrupted: {done} of {total} episodes are cached")
        self.done, self.total = done, total


@dataclass
class RunStats:
    planned: int  # unique episodes
    cached: int  # found in the cache before this run
    ran: int  # run now
    wall_s: float
    episode_s: list[float]  # each episode's own wall time (in its worker)
    errors: dict[str, str]  # key -> message, for episodes that could not run


def run_safely(job: tuple[str, dict, str]) -> dict:
    """`run_one`, with a failure returned as {"key", "error"} (not cached: a rerun tries again)."""
    try:
        return run_one(job)
    except UserError as exc:
        return {"key": job[0], "error": exc.message}
    except Exception as exc:  # a bug or a simulator failure in one episode must not end the others
        return {"key": job[0], "error": f"{type(exc).__name__}: {exc}"}


def _init_worker() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's: it stops the pool
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def run_plan(plan: Plan, out_dir, workers: int | None = None, backend: str = "local", progress: bool = True,
             on_result: Callable[[dict], None] | None = None, ray_address: str | None = None) -> RunStats:
    cache = Cache(out_dir)
    unique = plan.unique()
    todo = [e for e in unique if not cache.has(e.key)]
    cached = len(unique) - len(todo)
    started = time.perf_counter()
    times: list[float] = []
    errors: dict[str, str] = {}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(unique), initial=cached, unit="episode", dynamic_ncols=True, file=sys.stderr,
                   desc="episodes", smoothing=0.1)
    jobs = [(e.key, e.spec, str(cache.folder)) for e in _order(todo)]
    workers = max(1, min(workers or os.cpu_count() or 1, len(jobs) or 1))

    def done(result: dict) -> None:
        if "error" in result:
            errors[result["key"]] = result["error"]
        else:
            times.append(result["wall_s"])
        if bar is not None:
            bar.update(1)
        if on_result is not None:
            on_result(result)

    try:
        if not jobs:
            pass
        elif backend == "ray":
            _run_ray(jobs, workers, done, ray_address)
        elif backend != "local":
            raise UserError(f"unknown backend {backend!r}", hint="use --backend local or --backend ray")
        elif workers == 1:
            for job in jobs:
                done(run_safely(job))
        else:
            context = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
            pool = context.Pool(workers, initializer=_init_worker, maxtasksperchild=None)
            try:
                for result in pool.imap_unordered(run_safely, jobs, chunksize=1):
                    done(result)
                pool.close()
            finally:
                pool.terminate()
                pool.join()
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        raise Interrupted(cached + len(times), len(unique)) from None
    finally:
        if bar is not None:
            bar.close()
    return RunStats(len(unique), cached, len(times), time.perf_counter() - started, times, errors)


def _order(episodes: list[Episode]) -> list[Episode]:
    """Longest first is unknowable; group by controller and condition so a worker's env cache is reused."""
    return sorted(episodes, key=lambda e: (e.controller, e.condition, e.start))


def _run_ray(jobs, workers: int, done, address: str | None) -> None:
    try:
        import ray
    except ImportError as exc:
        raise UserError("the ray backend needs Ray", hint="pip install '.[ray]'", exit_code=2) from exc
    if not ray.is_initialized():
        ray.init(address=address, num_cpus=None if address else workers, include_dashboard=False,
                 log_to_driver=False, configure_logging=False)
    remote = ray.remote(num_cpus=1)(run_safely)
    pending = [remote.remote(job) for job in jobs]
    try:
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            done(ray.get(ready[0]))
    except KeyboardInterrupt:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
