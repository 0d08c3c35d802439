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

from reflexdsl.limits import MAX_DURATION_S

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
    # the longest episode the env takes: an episode ends by falling or by its time (either resets, untimed)
    common = dict(topology=topology, params=params, duration_s=MAX_DURATION_S)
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


def record_states(env, n_steps: int, watch=None):
    """The states at the start of `n_steps` reflex control steps, resetting on a fall (as the timed loops do).
    `watch(alive, last)`, if given, is called after every control step, before a fall's reset (`last`: the step
    was the last one recorded)."""
    walker = env.walker
    tap = _StateTap(walker.model, n_steps)
    walker.recorder = tap
    try:
        env.reset(seed=0)
        while tap.count < n_steps:
            alive = walker.control_step()
            if watch is not None:
                watch(alive, tap.count >= n_steps)
            if not alive:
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
        "observation / frame_skip": us(lambda: env._observation(walker.com()[1]), per_env_step),
        "reward terms / frame_skip": us(lambda: env._reward_terms(walker.excitation, walker.com()[1]), per_env_step),
        "info dict / frame_skip": us(lambda: env._info({}, *walker.com()), per_env_step),
    })


# ---------------------------------------------------------------------------------------------- batched walker
BATCH_GOAL_N = 16
BATCH_GOAL = 0.9  # the batched walker at N = 16 against raw stepping of the same N states


@dataclass
class BatchRow:
    """One batch size: env control steps per second of each loop over the same states."""

    n_envs: int
    env_steps: int  # env control steps per loop and round (an ended env is not stepped: fewer than calls × N)
    mean_contacts: float
    walker_rate: float  # BatchWalker.step
    raw_rate: float  # mj_step on one MjData per env, replayed
    rollout_rate: float  # mujoco.rollout over the same states, one thread
    vs_raw: float = 0.0
    rollout_vs_raw: float = 0.0
    vs_walker: float = 0.0  # over one Walker's control-step rate


@dataclass
class BatchBench:
    topology: str
    params: str | None
    clock: str
    steps: int  # env control steps per loop, round and batch size
    repeats: int
    substeps: int
    control_dt_ms: float
    machine: dict
    walker_rate: float  # Walker.control_step, one env, for comparison
    rows: list[BatchRow]
    best_n: int  # the batch size with the highest batched-walker throughput
    ratios: list[Ratio]


def measure_batch(topology: str, params: str | None, sizes: list[int], steps: int = 3000, repeats: int = 5,
                  wall: bool = False, noise: float = 0.01) -> BatchBench:
    """The batched walker at each batch size N against raw `mj_step` and `mujoco.rollout` of the states it
    visits, N MjData each, and one `Walker` for comparison. Each loop runs about `steps` env control steps;
    the envs start from the parameter file's initial state with noise (std `noise`, one seed per env) and
    restart when they fall (untimed). ValueError for a topology or parameter file the walker refuses."""
    import mujoco

    import reflexdsl
    from reflexdsl.envs.batch_walker import BatchWalker
    from reflexdsl.envs.walker import Walker

    clock = time.perf_counter if wall else time.process_time
    topo = reflexdsl.load(topology)
    param_file = reflexdsl.read_params(params, topo) if params is not None else None
    single = reflexdsl.compile(topo, dt=0.005)
    extra = {}  # the file's initial state, if it has one
    if param_file is not None:
        param_file.apply(single)
        extra = param_file.extra
    walker = Walker(single)
    setups = {}
    for n in sizes:
        kernel = reflexdsl.compile(topo, dt=0.005, n_envs=n, per_env_params=True)
        kernel.set_params(single.params)
        walkers, init = BatchWalker(kernel), _BatchInit(noise, n, extra)
        calls = max(1, math.ceil(steps / n))
        setups[n] = (walkers, init, calls, _BatchStates(walkers, calls, init))
    best: dict[int, BatchRow] = {}
    best_walker = 0.0
    for _ in range(repeats):
        best_walker = max(best_walker, _single_walker_rate(walker, steps, _BatchInit(noise, 1, extra).state, clock))
        for n, (walkers, init, calls, states) in setups.items():
            raw_seconds, contacts = states.replay(clock)
            rollout_seconds = states.rollout(clock)
            walker_seconds, env_steps = _batch_loop(walkers, calls, init, clock)
            row = BatchRow(n, env_steps, contacts / states.env_steps, env_steps / walker_seconds,
                           states.env_steps / raw_seconds, states.env_steps / rollout_seconds)
            if n not in best:
                best[n] = row
            else:  # best of the rounds, loop by loop
                b = best[n]
                b.walker_rate, b.raw_rate = max(b.walker_rate, row.walker_rate), max(b.raw_rate, row.raw_rate)
                b.rollout_rate = max(b.rollout_rate, row.rollout_rate)
    for row in best.values():
        row.vs_raw, row.rollout_vs_raw = row.walker_rate / row.raw_rate, row.rollout_rate / row.raw_rate
        row.vs_walker = row.walker_rate / best_walker
    rows = [best[n] for n in sizes]
    ratios = [Ratio(f"batched walker vs raw at N = {BATCH_GOAL_N}", best[BATCH_GOAL_N].vs_raw, BATCH_GOAL)] \
        if BATCH_GOAL_N in best else []
    return BatchBench(topology=topology, params=params, clock="wall-clock" if wall else "process CPU", steps=steps,
                      repeats=repeats, substeps=walker.substeps, control_dt_ms=walker.control_dt * 1e3,
                      machine={**describe_machine(), "mujoco": mujoco.__version__, "load": _load_average()},
                      walker_rate=best_walker, rows=rows, best_n=max(rows, key=lambda r: r.walker_rate).n_envs,
                      ratios=ratios)


class _BatchInit:
    """The starts of a batch loop: env e draws its initial-state noise from seed e, and restarts from its next
    draw, so every loop from `start` visits the same states."""

    def __init__(self, noise: float, n_envs: int, extra: dict | None = None):
        from reflexdsl.envs.env import initial_state_from_extra

        self.state = initial_state_from_extra(extra or {}, position_noise=noise, velocity_noise=noise)
        self.n_envs = n_envs
        self.rngs: list = []

    def start(self, walkers) -> None:
        import numpy as np

        self.rngs = [np.random.default_rng(e) for e in range(self.n_envs)]
        walkers.reset(inits=self.state, rngs=self.rngs)

    def restart(self, walkers, ended) -> None:
        index = walkers.env_index(ended)
        walkers.reset(index, inits=self.state, rngs=[self.rngs[e] for e in index.tolist()])


class _BatchStates:
    """The integration states at the start of each env's control steps in a batch loop, recorded once, and the
    raw loops that replay them: `mj_step` on one MjData per env, and `mujoco.rollout` on one thread."""

    def __init__(self, walkers, calls: int, init: _BatchInit):
        import mujoco
        import numpy as np

        self.models = walkers.models
        m = self.models[0]
        spec = self.spec = mujoco.mjtState.mjSTATE_INTEGRATION
        full, ctrl = mujoco.mjtState.mjSTATE_FULLPHYSICS, mujoco.mjtState.mjSTATE_CTRL
        self.datas = [mujoco.MjData(model) for model in self.models]
        self.calls: list[tuple[list[int], np.ndarray]] = []
        self.rollout_inputs = []
        init.start(walkers)
        scratch = mujoco.MjData(m)
        for _ in range(calls):
            envs = np.flatnonzero(walkers.active).tolist()
            n, nstep = len(envs), walkers.substeps
            states = np.zeros((n, mujoco.mj_stateSize(m, spec)))
            for k, e in enumerate(envs):
                mujoco.mj_getState(walkers.models[e], walkers.datas[e], states[k], spec)
            walkers.step()
            # rollout takes the physics state, the controls (held over the substeps) and the warm start apart
            initial, control = np.zeros((n, mujoco.mj_stateSize(m, full))), np.zeros((n, mujoco.mj_stateSize(m, ctrl)))
            warmstart = np.zeros((n, m.nv))
            for k, e in enumerate(envs):  # each state with the controls this step held (set after it was read)
                mujoco.mj_setState(walkers.models[e], scratch, states[k], spec)
                mujoco.mj_getState(walkers.models[e], walkers.datas[e], control[k], ctrl)
                mujoco.mj_setState(walkers.models[e], scratch, control[k], ctrl)
                mujoco.mj_getState(walkers.models[e], scratch, states[k], spec)
                mujoco.mj_getState(walkers.models[e], scratch, initial[k], full)
                warmstart[k] = scratch.qacc_warmstart
            self.calls.append((envs, states))
            control = np.ascontiguousarray(np.repeat(control[:, None, :], nstep, axis=1))
            outputs = (np.zeros((n, nstep, initial.shape[1])), np.zeros((n, nstep, m.nsensordata)))
            self.rollout_inputs.append(([walkers.models[e] for e in envs], (initial, control, warmstart), outputs))
            if not walkers.active.all():
                init.restart(walkers, ~walkers.active)
        self.env_steps = sum(len(envs) for envs, _ in self.calls)
        self.substeps = walkers.substeps
        self._rollout_data = mujoco.MjData(m)

    def replay(self, clock) -> tuple[float, int]:
        """(seconds, contacts summed over env steps) of mj_step over every recorded state, restoring untimed."""
        import mujoco

        models, datas, spec, n = self.models, self.datas, self.spec, self.substeps
        t_restore = clock()
        for envs, states in self.calls:
            for k, e in enumerate(envs):
                mujoco.mj_setState(models[e], datas[e], states[k], spec)
        t_restore = clock() - t_restore
        contacts = 0
        t0 = clock()
        for envs, states in self.calls:
            for k, e in enumerate(envs):
                mujoco.mj_setState(models[e], datas[e], states[k], spec)
                mujoco.mj_step(models[e], datas[e], nstep=n)
                contacts += datas[e].ncon
        return clock() - t0 - t_restore, contacts

    def rollout(self, clock) -> float:
        """Seconds of `mujoco.rollout` over the recorded states, one call per control step of the batch."""
        import mujoco
        from mujoco import rollout

        data, ctrl_spec = self._rollout_data, mujoco.mjtState.mjSTATE_CTRL
        t0 = clock()
        for models, (initial, control, warmstart), (state, sensordata) in self.rollout_inputs:
            rollout.rollout(models, data, initial, control, control_spec=ctrl_spec, nstep=self.substeps,
                            initial_warmstart=warmstart, state=state, sensordata=sensordata, skip_checks=True)
        return clock() - t0


def _batch_loop(walkers, calls: int, init: _BatchInit, clock) -> tuple[float, int]:
    """(seconds, env steps) of `calls` BatchWalker.step calls from the recorded start; restarts untimed."""
    init.start(walkers)
    elapsed = 0.0
    env_steps = 0
    for _ in range(calls):
        env_steps += int(walkers.active.sum())
        t0 = clock()
        alive = walkers.step()
        elapsed += clock() - t0
        if not alive.all():
            init.restart(walkers, ~alive)
    return elapsed, env_steps


def _single_walker_rate(walker, steps: int, init, clock) -> float:
    """Control steps per second of one Walker from the same kind of start (restarting untimed on a fall)."""
    import numpy as np

    rng = np.random.default_rng(0)
    walker.reset(init, rng=rng)
    elapsed = 0.0
    for _ in range(steps):
        t0 = clock()
        alive = walker.control_step()
        elapsed += clock() - t0
        if not alive:
            walker.reset(init, rng=rng)
    return steps / elapsed


def _load_average() -> float | None:
    import os

    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None
