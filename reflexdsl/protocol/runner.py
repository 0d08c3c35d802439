"""Running a protocol's episodes: what the cache lacks, in parallel (a local process pool, or Ray), with a
progress bar and an ETA. Each task is a batch: episodes of one mode, topology and policy, run side by side in
one vector env (`run_batch`; `batch` 1: one env per episode, `run_one`). Each worker writes every episode into
the cache itself as it ends, so Ctrl-C or a crash loses only the episodes still running; a rerun continues from
there."""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from reflexdsl.errors import UserError

from .cache import Cache, CacheState
from .episodes import Episode, Plan, run_batch, run_one

DEFAULT_BATCH = 16  # episodes side by side in one worker's vector env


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
    damaged: dict[str, str] = field(default_factory=dict)  # key -> why its cached record was not used (run again)


def run_safely(job: tuple[str, dict, str]) -> dict:
    """`run_one`, with a failure returned as {"key", "error"} (not cached: a rerun tries again)."""
    try:
        return run_one(job)
    except UserError as exc:
        return {"key": job[0], "error": exc.message}
    except Exception as exc:  # a bug or a simulator failure in one episode must not end the others
        return {"key": job[0], "error": f"{type(exc).__name__}: {exc}"}


def run_batch_safely(batch: tuple[list[tuple[str, dict]], str, int]) -> list[dict]:
    """`run_batch`, a failure returned as {"key", "error"} for each episode of the batch that did not end
    (those that did are cached and returned as usual); a batch of one runs `run_one`."""
    jobs, folder, size = batch
    if size == 1 and len(jobs) == 1:
        return [run_safely((jobs[0][0], jobs[0][1], folder))]
    results: list[dict | None] = [None] * len(jobs)
    try:
        run_batch(batch, results)
    except UserError as exc:
        message = exc.message
    except Exception as exc:  # a bug or a simulator failure must not end the other batches
        message = f"{type(exc).__name__}: {exc}"
    else:
        return results  # type: ignore[return-value]
    return [r if r is not None else {"key": key, "error": message} for r, (key, _) in zip(results, jobs, strict=True)]


PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(parent: int, poll_s: float = 1.0) -> str:
    """End this process when `parent` (the driver that started it) ends, however it ends (kill -9 included),
    so no worker goes on writing into the cache of a run that is gone. On Linux the kernel sends SIGKILL
    (prctl PR_SET_PDEATHSIG); elsewhere, or if that fails, a daemon thread looks at the parent pid every `poll_s`
    seconds. Returns how ("prctl" or "watchdog")."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0:
                if os.getppid() != parent:  # the driver ended before the call took effect
                    os._exit(1)
                return "prctl"
        except (OSError, AttributeError):
            pass

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()
    return "watchdog"


def _init_worker(parent: int) -> None:
    die_with_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's: it stops the pool
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def run_plan(plan: Plan, out_dir, workers: int | None = None, backend: str = "local", progress: bool = True,
             on_result: Callable[[dict], None] | None = None, ray_address: str | None = None,
             batch: int = DEFAULT_BATCH, state: CacheState | None = None) -> RunStats:
    """Run the plan's episodes the cache lacks (`state`: a scan of the cache, made here if not given); a damaged
    record (see cache.py) is run again, and listed in the returned stats."""
    cache = Cache(out_dir)
    cache.remove_stale()  # what a kill -9 of an earlier run left half-written
    unique = plan.unique()
    if state is None:
        state = cache.scan(unique)
    todo = [e for e in unique if e.key not in state.results]
    cached = len(unique) - len(todo)
    started = time.perf_counter()
    times: list[float] = []
    errors: dict[str, str] = {}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(unique), initial=cached, unit="episode", dynamic_ncols=True, file=sys.stderr,
                   desc="episodes", smoothing=0.1)
    workers = max(1, min(workers or os.cpu_count() or 1, len(todo) or 1))
    jobs = batches(_order(todo), batch, workers, str(cache.folder))
    workers = min(workers, len(jobs) or 1)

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
                for result in run_batch_safely(job):
                    done(result)
        else:
            context = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
            pool = context.Pool(workers, initializer=_init_worker, initargs=(os.getpid(),), maxtasksperchild=None)
            try:
                for results in pool.imap_unordered(run_batch_safely, jobs, chunksize=1):
                    for result in results:
                        done(result)
                pool.close()
            finally:
                pool.terminate()
                pool.join()
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        raise Interrupted(sum(cache.has(e.key) for e in unique), len(unique)) from None
    finally:
        if bar is not None:
            bar.close()
    return RunStats(len(unique), cached, len(times), time.perf_counter() - started, times, errors,
                    dict(state.damaged))


def _order(episodes: list[Episode]) -> list[Episode]:
    """Longest first is unknowable; group by controller and condition so a worker's env cache is reused."""
    return sorted(episodes, key=lambda e: (e.controller, e.condition, e.start))


def batches(episodes: list[Episode], batch: int, workers: int, folder: str) -> list[tuple[list, str, int]]:
    """The tasks of a run: the episodes, grouped by what one vector env shares (mode, topology, policy), in
    batches of at most `batch`, fewer when that keeps every worker busy; each task is (its (key, spec) pairs,
    the cache folder, the vector env's size)."""
    if batch < 1:
        raise UserError(f"batch must be at least 1, got {batch}")
    size = max(1, min(batch, math.ceil(len(episodes) / workers))) if episodes else 1
    groups: dict[tuple, list[Episode]] = {}
    for e in episodes:
        groups.setdefault((e.spec["mode"], e.spec["topology"], e.spec["policy"]), []).append(e)
    tasks = []
    for group in groups.values():
        for start in range(0, len(group), size):
            chunk = group[start:start + size]
            tasks.append(([(e.key, e.spec) for e in chunk], folder, size))
    return tasks


def _run_ray(jobs, workers: int, done, address: str | None) -> None:
    try:
        import ray
    except ImportError as exc:
        raise UserError("the ray backend needs Ray", hint="pip install '.[ray]'", exit_code=2) from exc
    if not ray.is_initialized():
        try:
            ray.init(address=address, num_cpus=None if address else workers, include_dashboard=False,
                     log_to_driver=False, configure_logging=False)
        except Exception as exc:  # Ray's own start-up failures (ConnectionError, RuntimeError, ...)
            raise UserError(f"Ray did not start: {type(exc).__name__}: {str(exc).splitlines()[0][:300] if str(exc) else ''}",
                            hint="use --backend local, or check the cluster (`ray status`)", exit_code=1) from None
    remote = ray.remote(num_cpus=1)(run_batch_safely)
    pending = [remote.remote(job) for job in jobs]
    try:
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for result in ray.get(ready[0]):
                done(result)
    except KeyboardInterrupt:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
