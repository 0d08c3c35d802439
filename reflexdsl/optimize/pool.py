"""Many independent episodes over a process pool: one runner (with its own envs) per worker, built once.

`run_jobs(Runner, settings, jobs, workers)` returns `[Runner(settings)(job) for job in jobs]`, in order, computed
in `workers` processes (in this process when workers is 1, which is easy to debug).  Used by the sensitivity and
readiness tools; the optimizer's candidate pool (backends.py) has its own, with Ray as an alternative.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Sequence
from typing import Any

_runner: Callable[[Any], Any] | None = None  # this worker's runner


def _init(factory, settings) -> None:
    global _runner
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _runner = factory(settings)


def _run(job):
    assert _runner is not None
    return _runner(job)


def run_jobs(factory: Callable[[Any], Callable[[Any], Any]], settings, jobs: Sequence, workers: int = 1,
             progress: Callable[[], None] | None = None) -> list:
    if workers <= 1:
        runner = factory(settings)
        results = []
        for job in jobs:
            results.append(runner(job))
            if progress:
                progress()
        return results
    context = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    with context.Pool(workers, initializer=_init, initargs=(factory, settings)) as pool:
        results = []
        for result in pool.imap(_run, jobs, chunksize=1):
            results.append(result)
            if progress:
                progress()
    return results
