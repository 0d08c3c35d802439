"""The walker's control loop against raw MuJoCo stepping of the same model, in one run.

Four loops over the same kind of states, each counted in 5 ms control steps (= `substeps` physics steps):

- raw:       `mj_step(model, data, nstep=substeps)` with the controls held constant over the control step,
             replayed from the states the reflex walker visited (so the contact count, and with it the solver
             cost, is that of an upright walker, not of a model lying on the ground); restoring a state is
             timed separately and subtracted.
- walker:    `Walker.control_step()`: phases, reflex kernel, physics, health check, sensors.
- reflex:    the Gymnasium env in `reflex` mode (the walker loop plus observation and reward every env step).
- residual:  the env in `residual` mode with a constant action on every slot.

Every loop resets on a fall; only stepping is timed, never a reset. The loops are interleaved over `repeats`
rounds and each reports its best round, so a background job slowing one round does not bias one loop.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from .machine import describe_machine

RAW = "raw mj_step (replayed states)"
WALKER = "walker loop (reflex)"
REFLEX = "env, reflex mode"
# what the env should reach, in control steps/s: a share of raw stepping, and a multiple of simulated time
GOALS = {"env reflex vs raw": 0.7, "realtime": 50.0}


@dataclass
class LoopRow:
    name: str
    control_steps: int
    seconds: float
    mean_contacts: float
    rate: float = 0.0  # control steps per second
    realtime: float = 0.0  # simulated seconds per second
    vs_raw: float = 0.0  # rate over the raw loop's rate


@dataclass
class Ratio:
    """A measured ratio, the goal it is held to and whether it is met."""

    name: str
    value: float
    goal: float

    @property
    def met(self) -> bool:
        return self.value >= self.goal


@dataclass
class Breakdown:
    """Microseconds per control step of each piece of the loop, each timed alone on one mid-walk state."""

    physics_us: float  # mj_step x substeps from that state
    contacts: int  # contacts in that state
    pieces_us: dict[str, float]  # the controller-side pieces

    @property
    def best_ratio(self) -> float:
        """The ratio to raw stepping the env could reach were nothing but these pieces to cost."""
        return self.physics_us / (self.physics_us + sum(self.pieces_us.values()))


@dataclass
class EnvBench:
    topology: str
    params: str | None
    clock: str  # "process CPU" or "wall-clock"
    steps: int
    repeats: int
    substeps: int
    timestep_ms: float
    control_dt_ms: float
    frame_skip: int
    machine: dict
    rows: list[LoopRow]
    ratios: list[Ratio]
    breakdown: Breakdown | None = None
    profile: str | None = None  # cProfile's table of the reflex env loop


def measure_env(topology: str, params: str | None, steps: int = 3000, repeats: int = 5, action: float = 0.5,
                wall: bool = False, breakdown: bool = False, profile_rows: int = 0) -> EnvBench:
    """Run the four loops; with `breakdown` also time each piece of a control step alone, with `profile_rows`
    profile the reflex env loop. ValueError for a topology or parameter file the env refuses."""
    import mujoco
    import numpy as np

    from reflexdsl.envs import make

    # CPU time of this process by default: on a shared machine wall time also counts other jobs' turns on the core
    clock = time.perf_counter if wall else time.process_time
    # a long duration: episodes end by falling (reset, untimed), never by truncation mid-measurement
    common = dict(topology=topology, params=params, duration_s=1e6)
    reflex = make("reflex", **common)
    residual = make("residual", **common)
    try:
        states, spec = record_states(reflex, steps)
        constant = np.full(residual.action_space.shape, action)
        no_action = np.zeros(0)
        best: dict[str, LoopRow] = {}
        for _ in range(repeats):
            for row in (_raw_loop(reflex.walker, states, spec, clock), _walker_loop(reflex, steps, clock),
                        _env_loop(reflex, steps, no_action, REFLEX, clock),
                        _env_loop(residual, steps, constant, f"env, residual mode (a = {action:g})", clock)):
                if row.name not in best or row.rate > best[row.name].rate:
                    best[row.name] = row
        walker = reflex.walker
        dt = walker.control_dt
        raw_rate = best[RAW].rate
        for row in best.values():
            row.realtime, row.vs_raw = row.rate * dt, row.rate / raw_rate
        result = EnvBench(
            topology=topology, params=params, clock="wall-clock" if wall else "process CPU", steps=steps,
            repeats=repeats, substeps=walker.substeps, timestep_ms=walker.model.opt.timestep * 1e3,
            control_dt_ms=dt * 1e3, frame_skip=reflex.frame_skip,
            machine={**describe_machine(), "mujoco": mujoco.__version__}, rows=list(best.values()),
            ratios=[Ratio("env reflex vs raw", best[REFLEX].vs_raw, GOALS["env reflex vs raw"]),
                    Ratio("realtime", best[REFLEX].realtime, GOALS["realtime"])])
        if breakdown:
            result.breakdown = _breakdown(reflex, clock, number=max(100, steps))
        if profile_rows:
            result.profile = _profile(reflex, steps, no_action, profile_rows)
        return result
    finally:
        reflex.close()
        residual.close()


# ---------------------------------------------------------------------------------------------- loops
class _StateTap:
    """Stands in for the walker's recorder: keeps the integration state (controls included) that each control
    step hands to `mj_step`."""

    def __init__(self, model, n_steps: int):
        import mujoco
        import numpy as np

        self.spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self.states = np.zeros((n_steps, mujoco.mj_stateSize(model, self.spec)))
        self.count = 0

    def record(self, walker, residual) -> None:
        import mujoco

        if self.count < len(self.states):
            mujoco.mj_getState(walker.model, walker.data, self.states[self.count], self.spec)
            self.count += 1

    def clear(self) -> None:
        pass


def record_states(env, n_steps: int):
    """The states at the start of `n_steps` reflex control steps, resetting on a fall (as the timed loops do)."""
    walker = env.walker
    tap = _StateTap(walker.model, n_steps)
    walker.recorder = tap
    try:
        env.reset(seed=0)
        while tap.count < n_steps:
            if not walker.control_step():
                env.reset(seed=0)
    finally:
        walker.recorder = None
    return tap.states, tap.spec


def _loop_row(name: str, control_steps: int, seconds: float, mean_contacts: float) -> LoopRow:
    rate = control_steps / seconds if seconds > 0 else math.nan
    return LoopRow(name, control_steps, seconds, mean_contacts, rate=rate)


def _raw_loop(walker, states, spec, clock) -> LoopRow:
    import mujoco

    m, d, n = walker.model, walker.data, walker.substeps
    contacts = 0
    t_restore = clock()
    for s in states:
        mujoco.mj_setState(m, d, s, spec)
    t_restore = clock() - t_restore
    t0 = clock()
    for s in states:
        mujoco.mj_setState(m, d, s, spec)
        mujoco.mj_step(m, d, nstep=n)
        contacts += d.ncon
    elapsed = clock() - t0 - t_restore
    return _loop_row(RAW, len(states), elapsed, contacts / len(states))


def _walker_loop(env, n_steps: int, clock) -> LoopRow:
    walker = env.walker
    env.reset(seed=0)
    elapsed = 0.0
    done = contacts = 0
    while done < n_steps:
        t0 = clock()
        alive = True
        while alive and done < n_steps:
            alive = walker.control_step()
            done += 1
            contacts += walker.data.ncon
        elapsed += clock() - t0
        if not alive:
            env.reset(seed=0)
    return _loop_row(WALKER, done, elapsed, contacts / done)


def _env_loop(env, n_steps: int, action, name: str, clock) -> LoopRow:
    walker = env.walker
    env.reset(seed=0)
    elapsed = 0.0
    done = contacts = env_steps = 0
    while done < n_steps:
        t0 = clock()
        ended = False
        while not ended and done < n_steps:
            before = walker.control_steps
            _, _, terminated, truncated, _ = env.step(action)
            done += walker.control_steps - before
            contacts += walker.data.ncon
            env_steps += 1
            ended = terminated or truncated
        elapsed += clock() - t0
        if ended:
            env.reset(seed=0)
    return _loop_row(name, done, elapsed, contacts / env_steps)


# ---------------------------------------------------------------------------------------------- details
def _profile(env, n_steps: int, action, rows: int) -> str:
    """cProfile's top `rows` functions by own time over one reflex env loop (the profiler itself slows it)."""
    import cProfile
    import io
    import pstats

    profiler = cProfile.Profile()
    profiler.enable()
    _env_loop(env, n_steps, action, "profiled", time.perf_counter)
    profiler.disable()
    out = io.StringIO()
    pstats.Stats(profiler, stream=out).sort_stats("tottime").print_stats(rows)
    return out.getvalue().strip().split("\n", 1)[-1] if out.getvalue() else ""


def _breakdown(env, clock, number: int) -> Breakdown:
    """Each piece timed alone (best of 5 timeit rounds) on a state 1 s into the walk. Observation, reward and
    info run once per env step: divided by `frame_skip`."""
    import timeit

    import mujoco
    import numpy as np

    walker, h, d = env.walker, env.walker.h, env.walker.data
    env.reset(seed=0)
    for _ in range(int(round(1.0 / walker.control_dt))):
        walker.control_step()
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.zeros(mujoco.mj_stateSize(walker.model, spec))
    mujoco.mj_getState(walker.model, d, state, spec)
    s = walker.sensors

    def us(fn, per: float = 1.0) -> float:
        return min(timeit.repeat(fn, timer=clock, number=number, repeat=5)) / number * 1e6 * per

    restore = us(lambda: mujoco.mj_setState(walker.model, d, state, spec))
    physics = us(lambda: (mujoco.mj_setState(walker.model, d, state, spec),
                          mujoco.mj_step(walker.model, d, nstep=walker.substeps))) - restore
    mujoco.mj_setState(walker.model, d, state, spec)
    contacts = d.ncon
    muscle = us(lambda: h.muscle_sensors(d, s["length"][0], s["velocity"][0], s["force"][0]))
    feet = us(lambda: h.foot_forces(d, walker.foot_force))
    per_env_step = 1.0 / env.frame_skip
    return Breakdown(physics, contacts, {
        "gait phases (_update_phase)": us(walker._update_phase),
        "reflex kernel step": us(lambda: walker.kernel.step(s, walker.phase, None)),
        "muscle sensors": muscle,
        "foot forces (contacts)": feet,
        "other sensors (rest of _read_sensors)": max(0.0, us(walker._read_sensors) - muscle - feet),
        "health + fall checks": us(lambda: (walker._healthy(), walker.fallen())),
        "observation / frame_skip": us(env._observation, per_env_step),
        "reward terms / frame_skip": us(lambda: env._reward_terms(walker.excitation, walker.com()[1]), per_env_step),
        "info dict / frame_skip": us(lambda: env._info({}, *walker.com()), per_env_step),
    })
