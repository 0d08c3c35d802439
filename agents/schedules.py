"""When the MPO updates run, relative to the env steps: one small object per schedule, asked by the trainer.

Both schedules run the reference's number of minibatch updates: once `steps_before_batches` steps are
collected, a group of `batch_iterations` minibatches every `steps_between_batches` steps (counted as
transitions over all envs), with the normalizer's statistics committed before each group.
- `Synchronous` ("rounds", the reference): the group runs at once, in the loop's thread.
- `Overlapped` ("overlap"): the group runs in a background thread while the envs go on stepping with a
  snapshot of the actor taken when the previous group finished, so acting lags learning by one group. The
  group's minibatches are drawn before the thread starts, and the snapshot is replaced only at group starts,
  evaluations and checkpoints, so a seed still gives one trajectory whatever the thread's timing.

The trainer calls `act` for the exploring actions, `after_step` after every vector step, and `finish` before
anything reads or saves the agent (evaluation, checkpoint, the end of the run).
"""

from __future__ import annotations

import collections
import copy
import threading
import time
from typing import Any

import numpy as np
import torch

from .config import MPOConfig


class UpdateSchedule:
    name: str
    # CPU seconds of the loop's own work (Timers.sim_cpu); the process clock, unless a learner thread shares it
    cpu_clock = staticmethod(time.process_time)

    def __init__(self, agent, replay, rng: np.random.Generator, mpo: MPOConfig, counters, timers, seed: int):
        self.agent, self.replay, self.rng, self.mpo = agent, replay, rng, mpo
        self.counters, self.timers = counters, timers
        self.update_stats: dict[str, float] = {}  # means over the last complete group of minibatches

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.agent.act(obs)

    def after_step(self) -> None:
        """Run (or start) a group of minibatches if the step count has earned one."""
        counters, mpo = self.counters, self.mpo
        learning = counters.steps >= counters.updates_from_step and len(self.replay) >= mpo.batch_size
        if not learning or counters.steps - counters.last_update_step < mpo.steps_between_batches:
            return
        # False during the critic warm-up (`mpo.actor_delay_steps` after updates begin)
        actor = counters.steps >= counters.updates_from_step + mpo.actor_delay_steps
        self._run_group(actor)
        counters.last_update_step = counters.steps

    def _run_group(self, actor: bool) -> None:
        raise NotImplementedError

    def finish(self) -> None:
        """Make the agent current: nothing is left running."""

    def refresh_actor(self) -> None:
        """The agent's networks were replaced (resume, warm start): act with them from now on."""

    def state(self) -> Any:
        """What a checkpoint keeps to continue acting identically (None: the agent's own state suffices)."""
        return None

    def load_state(self, state: Any) -> None:
        pass

    def close(self) -> None:
        pass


class Synchronous(UpdateSchedule):
    name = "rounds"

    def _run_group(self, actor: bool) -> None:
        start, start_cpu = time.perf_counter(), time.process_time()
        self.agent.normalizer.commit()
        totals: dict[str, float] = collections.defaultdict(float)
        for _ in range(self.mpo.batch_iterations):
            batch = self.replay.sample(self.mpo.batch_size, self.rng)
            for key, value in self.agent.update(batch, actor=actor).items():
                totals[key] += value
        self.counters.updates += self.mpo.batch_iterations
        self.update_stats = {key: value / self.mpo.batch_iterations for key, value in totals.items()}
        self.timers.update += time.perf_counter() - start
        self.timers.update_cpu += time.process_time() - start_cpu


class Overlapped(UpdateSchedule):
    name = "overlap"
    # the process clock would also count the learner thread
    cpu_clock = staticmethod(time.thread_time)

    def __init__(self, agent, replay, rng, mpo, counters, timers, seed: int):
        super().__init__(agent, replay, rng, mpo, counters, timers, seed)
        self.acting_actor = copy.deepcopy(agent.actor)
        self.generator = torch.Generator().manual_seed(seed + 1)  # the acting actor's own sampling
        self._thread: threading.Thread | None = None
        self._result: tuple | None = None
        self._error: BaseException | None = None

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.agent.act(obs, actor=self.acting_actor, generator=self.generator)

    def _run_group(self, actor: bool) -> None:
        """Finish the running group, then draw the next group's minibatches here (so the draws follow the
        step count alone) and update the agent with them in a background thread."""
        self.finish()
        self.agent.normalizer.commit()
        batches = [self.replay.sample(self.mpo.batch_size, self.rng) for _ in range(self.mpo.batch_iterations)]
        self._thread = threading.Thread(target=self._updates, args=(batches, actor), name="mpo-updates",
                                        daemon=True)
        self._thread.start()

    def _updates(self, batches: list[dict[str, np.ndarray]], actor: bool) -> None:
        start, start_cpu = time.perf_counter(), time.thread_time()
        try:
            totals: dict[str, float] = collections.defaultdict(float)
            for batch in batches:
                for key, value in self.agent.update(batch, actor=actor).items():
                    totals[key] += value
            self._result = (totals, len(batches), time.perf_counter() - start, time.thread_time() - start_cpu)
        except BaseException as error:  # handed to the loop's thread by finish()
            self._error = error

    def finish(self) -> None:
        """Wait for the background group (if any), count it, and act with the updated actor from now on."""
        if self._thread is None:
            return
        start = time.perf_counter()
        self._thread.join()
        self.timers.update += time.perf_counter() - start  # only the time the loop waited
        self._thread = None
        if self._error is not None:
            error, self._error = self._error, None
            raise error
        totals, count, wall, cpu = self._result
        self.counters.updates += count
        self.update_stats = {key: value / count for key, value in totals.items()}
        self.timers.update_background += wall
        self.timers.update_cpu += cpu
        self.refresh_actor()

    def refresh_actor(self) -> None:
        self.acting_actor.load_state_dict(self.agent.actor.state_dict())

    def state(self) -> Any:
        return self.generator.get_state()

    def load_state(self, state: Any) -> None:
        if state is not None:
            self.generator.set_state(state)

    def close(self) -> None:
        """After an error elsewhere: let the thread end before the process does (its result is dropped)."""
        if self._thread is not None:
            self._thread.join()
            self._thread = None


SCHEDULE_TYPES = {kind.name: kind for kind in (Synchronous, Overlapped)}
