"""`reflexdsl bench env`: the walker's control loop against raw MuJoCo stepping of the same model, in one run.

Four loops over the same kind of states, each counted in 5 ms control steps (= `substeps` physics steps):

- raw:       `mj_step(model, data, nstep=substeps)` with the controls held constant over the control step,
             replayed from the states the reflex walker visited (so the contact count, and with it the solver
             cost, is that of an upright walker, not of a model lying on the ground); restoring a state is
             timed separately and subtracted.
- walker:    `Walker.control_step()`: phases, reflex kernel, physics, health check, sensors.
- reflex:    the Gymnasium env in `reflex` mode (the walker loop plus observation and reward every env step).
- residual:  the env in `residual` mode with a constant action on every slot.

Every loop resets on a fall; only stepping is timed, never a reset. The loops are interleaved over `--repeats`
rounds and each reports its best round, so a background job slowing one round does not bias one loop.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

from reflexdsl.errors import UserError

DEFAULT_TOPOLOGY = "topologies/h0918_rs2.reflex"
DEFAULT_PARAMS = "topologies/h0918_rs2.hyfydy.params.json"
TARGET_RATIO = 0.7  # issue 3: the reflex env runs at >= 0.7x raw stepping
TARGET_REALTIME = 50.0  # issue 3: and >= 50x realtime


@dataclass
class LoopResult:
    name: str
    control_steps: int
    seconds: float
    mean_contacts: float

    @property
    def rate(self) -> float:
        """Control steps per second."""
        return self.control_steps / self.seconds if self.seconds > 0 else math.nan


def register_bench(subparsers) -> None:
    p = subparsers.add_parser(
        "env", help="reflex env vs raw MuJoCo stepping (control steps/s, realtime factor)",
        description=__doc__.split("\n\n")[0] + "\n\n" + __doc__.split("\n\n")[1],
        formatter_class=_formatter())
    p.add_argument("--topology", default=DEFAULT_TOPOLOGY, help=f"a .reflex topology (default {DEFAULT_TOPOLOGY})")
    p.add_argument("--params", default=None,
                   help=f"a parameter file (default {DEFAULT_PARAMS} with the default topology, else none)")
    p.add_argument("--steps", type=int, default=3000, metavar="N",
                   help="control steps per loop and round (default 3000 = 15 s simulated)")
    p.add_argument("--repeats", type=int, default=5, metavar="R", help="interleaved rounds; best kept (default 5)")
    p.add_argument("--action", type=float, default=0.5, metavar="A",
                   help="constant residual action on every slot, in [-1, 1] (default 0.5)")
    p.add_argument("--profile", type=int, nargs="?", const=20, default=0, metavar="ROWS",
                   help="also profile the reflex env loop with cProfile and print the top ROWS functions "
                        "(default 20)")
    p.add_argument("--wall", action="store_true",
                   help="time with the wall clock instead of this process's CPU time (use on an idle machine)")
    p.add_argument("--breakdown", action="store_true",
                   help="also time each piece of a control step in isolation (timeit, on a mid-walk state)")
    p.set_defaults(func=run)


def _formatter():
    import argparse

    return argparse.RawDescriptionHelpFormatter


def _check_args(args) -> str | None:
    if args.steps < 10:
        raise UserError(f"--steps must be at least 10, got {args.steps}")
    if args.repeats < 1:
        raise UserError(f"--repeats must be at least 1, got {args.repeats}")
    if not (-1.0 <= args.action <= 1.0):
        raise UserError(f"--action must lie in [-1, 1], got {args.action}")
    if not Path(args.topology).exists():
        raise UserError(f"{args.topology}: no such topology file", exit_code=1)
    params = args.params
    if params is None and args.topology == DEFAULT_TOPOLOGY and Path(DEFAULT_PARAMS).exists():
        params = DEFAULT_PARAMS
    if params is not None and not Path(params).exists():
        raise UserError(f"{params}: no such parameter file", exit_code=1)
    return params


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


def _record_states(env, n_steps: int):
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


def _raw_loop(walker, states, spec, clock) -> LoopResult:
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
    return LoopResult("raw mj_step (replayed states)", len(states), elapsed, contacts / len(states))


def _walker_loop(env, n_steps: int, clock) -> LoopResult:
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
    return LoopResult("walker loop (reflex)", done, elapsed, contacts / done)


def _env_loop(env, n_steps: int, action, name: str, clock) -> LoopResult:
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
    return LoopResult(name, done, elapsed, contacts / env_steps)


# ---------------------------------------------------------------------------------------------- run
def run(args) -> int:
    import platform

    import mujoco
    import numpy as np
    from reflexdsl.envs import make

    params = _check_args(args)
    # CPU time of this process by default: on a shared machine wall time also counts other jobs' turns on the core
    clock = time.perf_counter if args.wall else time.process_time
    # a long duration: episodes end by falling (reset, untimed), never by truncation mid-measurement
    common = dict(topology=args.topology, params=params, duration_s=1e6)
    try:
        reflex = make("reflex", **common)
        residual = make("residual", **common)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    states, spec = _record_states(reflex, args.steps)
    action = np.full(residual.action_space.shape, args.action)
    no_action = np.zeros(0)

    best: dict[str, LoopResult] = {}
    for _ in range(args.repeats):
        for result in (_raw_loop(reflex.walker, states, spec, clock), _walker_loop(reflex, args.steps, clock),
                       _env_loop(reflex, args.steps, no_action, "env, reflex mode", clock),
                       _env_loop(residual, args.steps, action, f"env, residual mode (a = {args.action:g})",
                                 clock)):
            if result.name not in best or result.rate > best[result.name].rate:
                best[result.name] = result

    dt = reflex.walker.control_dt
    raw = best["raw mj_step (replayed states)"]
    print(f"reflexdsl bench env: {args.topology}" + (f"  params {params}" if params else ""))
    print(f"machine: {_cpu_model()}, {_cpu_count()} CPUs; python {platform.python_version()}, "
          f"mujoco {mujoco.__version__}, numpy {np.__version__}")
    print(f"{reflex.walker.substeps} physics steps of {reflex.walker.model.opt.timestep * 1e3:g} ms per "
          f"{dt * 1e3:g} ms control step; env step = {reflex.frame_skip} control steps; "
          f"{args.steps} control steps per loop, best of {args.repeats}; "
          f"{'wall-clock' if args.wall else 'process CPU'} time")
    print()
    print(f"{'loop':<34}{'control steps/s':>16}{'realtime':>10}{'vs raw':>8}{'contacts':>10}")
    for result in best.values():
        print(f"{result.name:<34}{result.rate:>16,.0f}{result.rate * dt:>9.1f}x{result.rate / raw.rate:>8.2f}"
              f"{result.mean_contacts:>10.2f}")
    env_reflex = best["env, reflex mode"]
    ratio, realtime = env_reflex.rate / raw.rate, env_reflex.rate * dt
    print()
    print(f"target (issue 3): env reflex >= {TARGET_RATIO:g}x raw -> {ratio:.2f}x "
          f"{'met' if ratio >= TARGET_RATIO else 'MISSED'}; >= {TARGET_REALTIME:g}x realtime -> {realtime:.1f}x "
          f"{'met' if realtime >= TARGET_REALTIME else 'MISSED'}")
    if args.breakdown:
        _breakdown(reflex, raw.rate, clock, number=max(100, args.steps))
    if args.profile:
        _profile(reflex, args.steps, no_action, args.profile)
    reflex.close()
    residual.close()
    return 0


def _profile(env, n_steps: int, action, rows: int) -> None:
    import cProfile
    import io
    import pstats

    profiler = cProfile.Profile()
    profiler.enable()
    _env_loop(env, n_steps, action, "profiled", time.perf_counter)
    profiler.disable()
    out = io.StringIO()
    stats = pstats.Stats(profiler, stream=out)
    stats.sort_stats("tottime").print_stats(rows)
    print()
    print(f"cProfile of the reflex env loop ({n_steps} control steps; the profiler itself slows it), by own time:")
    print(out.getvalue().strip().split("\n", 1)[-1] if out.getvalue() else "")


def _breakdown(env, raw_rate: float, clock, number: int) -> None:
    """Microseconds per control step of each piece of the loop, each timed alone (best of 5 timeit rounds) on a
    state 1 s into the walk. Observation, reward and info run once per env step: divided by `frame_skip`."""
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
    muscle = us(lambda: h.muscle_sensors(d, s["length"][0], s["velocity"][0], s["force"][0]))
    feet = us(lambda: h.foot_forces(d, walker.foot_force))
    per_env_step = 1.0 / env.frame_skip
    pieces = {
        "gait phases (_update_phase)": us(walker._update_phase),
        "reflex kernel step": us(lambda: walker.kernel.step(s, walker.phase, None)),
        "muscle sensors": muscle,
        "foot forces (contacts)": feet,
        "other sensors (rest of _read_sensors)": max(0.0, us(walker._read_sensors) - muscle - feet),
        "health + fall checks": us(lambda: (walker._healthy(), walker.fallen())),
        "observation / frame_skip": us(env._observation, per_env_step),
        "reward terms / frame_skip": us(lambda: env._reward_terms(walker.excitation, *walker.com()), per_env_step),
        "info dict / frame_skip": us(lambda: env._info({}, *walker.com()), per_env_step),
    }
    overhead = sum(pieces.values())
    print()
    print(f"breakdown, microseconds per control step (each piece timed alone; {d.ncon} contacts in this state):")
    print(f"  {'mj_step x substeps (this state)':<40}{physics:>8.1f}")
    for name, value in pieces.items():
        print(f"  {name:<40}{value:>8.1f}")
    print(f"  {'sum of the controller-side pieces':<40}{overhead:>8.1f}  "
          f"(=> at most {physics / (physics + overhead):.2f}x raw, were nothing else to cost)")
    print(f"  the raw loop above: {1e6 / raw_rate:.1f} us per control step")


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or platform.machine()


def _cpu_count() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
