"""Parallel candidate evaluation: a local process pool (default) or Ray actors (`pip install .[ray]`)."""

from __future__ import annotations

import multiprocessing as mp
import os
import signal

import numpy as np

from reflexdsl.errors import UserError

from .objective import EpisodeSettings, Evaluator

# A pool worker builds its Evaluator once, in the initializer; this module-level slot is per process.
_worker_evaluator: Evaluator | None = None


def _init_worker(topology_text: str, topology_name: str, settings: EpisodeSettings, names: list[str]) -> None:
    global _worker_evaluator
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's to handle (it saves, then stops us)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _worker_evaluator = Evaluator(topology_text, topology_name, settings, names)


def _evaluate(job: tuple[list[np.ndarray], int]) -> list[dict]:
    assert _worker_evaluator is not None
    return _worker_evaluator.evaluate_many(*job)


def _shares(xs: list, parts: int) -> list[list]:
    """`xs` in `parts` contiguous runs of near-equal length (none empty), in order."""
    bounds = np.linspace(0, len(xs), min(parts, len(xs)) + 1).round().astype(int)
    return [xs[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


class LocalBackend:
    """A process pool; each worker scores a contiguous share of the population in one batch of walkers. With
    workers = 1 candidates are scored in this process (no pickling, easy to debug)."""

    def __init__(self, topology_text: str, topology_name: str, settings: EpisodeSettings, names: list[str],
                 workers: int):
        self.workers = workers
        if workers <= 1:
            self._evaluator = Evaluator(topology_text, topology_name, settings, names)
            self._pool = None
        else:
            context = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
            self._pool = context.Pool(workers, initializer=_init_worker,
                                      initargs=(topology_text, topology_name, settings, names))

    def map(self, xs: list[np.ndarray], generation: int = 0) -> list[dict]:
        if self._pool is None:
            return self._evaluator.evaluate_many(xs, generation)
        shares = self._pool.map(_evaluate, [(share, generation) for share in _shares(xs, self.workers)],
                                chunksize=1)
        return [result for share in shares for result in share]

    def close(self) -> None:
        if self._pool is not None:
            self._pool.terminate()
            self._pool.join()
            self._pool = None


class RayBackend:
    """One Ray actor per worker, each holding its own compiled kernel and walker."""

    def __init__(self, topology_text: str, topology_name: str, settings: EpisodeSettings, names: list[str],
                 workers: int, address: str | None = None):
        try:
            import ray
        except ImportError as exc:
            raise UserError("the ray backend needs Ray", hint="pip install '.[ray]'", exit_code=2) from exc
        self.ray = ray
        if not ray.is_initialized():
            try:
                ray.init(address=address, num_cpus=None if address else workers, include_dashboard=False,
                         log_to_driver=False, configure_logging=False)
            except Exception as exc:  # Ray's own start-up failures (a temp folder it cannot make, ...): a message
                reason = str(exc).splitlines()[0][:300] if str(exc) else ""
                raise UserError(f"Ray did not start: {type(exc).__name__}: {reason}", exit_code=1,
                                hint="use --backend local, or check the cluster (`ray status`)") from None
        remote = ray.remote(num_cpus=1)(Evaluator)
        self.actors = [remote.remote(topology_text, topology_name, settings, names) for _ in range(workers)]
        self.workers = workers

    def map(self, xs: list[np.ndarray], generation: int = 0) -> list[dict]:
        from ray.util import ActorPool

        pool = ActorPool(self.actors)
        shares = pool.map(lambda actor, share: actor.evaluate_many.remote(share, generation),
                          _shares(xs, len(self.actors)))
        return [result for share in shares for result in share]

    def close(self) -> None:
        for actor in self.actors:
            self.ray.kill(actor)
        self.actors = []


def make_backend(name: str, topology_text: str, topology_name: str, settings: EpisodeSettings,
                 names: list[str], workers: int, address: str | None = None):
    if name == "local":
        return LocalBackend(topology_text, topology_name, settings, names, workers)
    if name == "ray":
        return RayBackend(topology_text, topology_name, settings, names, workers, address)
    raise UserError(f"unknown backend {name!r}", hint="use --backend local or --backend ray")
