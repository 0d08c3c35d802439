"""The compiled kernel against the reference interpreter, in one run.

For each batch size the kernel steps over a cycle of pre-generated random sensors and phases, with and
without a residual action; rounds are interleaved and the best round is kept (the machine is shared).
The interpreter runs the same inputs at one env and at 64 envs (it is linear in envs; 1024 would take
minutes).  Reported: µs per step, µs per env-step, and the interpreter/kernel ratio at the same batch.
Times are this process's CPU time by default (the machine is shared with long optimizations, whose
scheduling would otherwise dominate wall-clock numbers); `wall` uses the wall clock.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from .machine import describe_machine


@dataclass
class KernelRow:
    n_envs: int
    variant: str  # "kernel", "kernel+residual" or "interpreter"
    us_per_step: float
    us_per_env_step: float
    # the interpreter's µs/env-step at the nearest measured batch, times n_envs, over the kernel's µs/step
    vs_interpreter: float | None = None


@dataclass
class KernelBench:
    topology: str
    terms: int
    repeats: int
    clock: str  # "CPU time" or "wall clock"
    machine: dict
    rows: list[KernelRow]


def measure_kernel(topology: str, envs: list[int], repeats: int = 5, budget: float = 0.2, seed: int = 0,
                   wall: bool = False) -> KernelBench:
    """Best µs per step of the kernel (without and with a residual action) at each batch size in `envs`, and of
    the interpreter at 1 and 64 envs (those of them in `envs`, else 1), each measured for `budget` s a round."""
    import numpy as np

    from reflexdsl.lang.api import compile as compile_topology
    from reflexdsl.lang.api import load
    from reflexdsl.lang.backend.interpreter import ReferenceInterpreter

    topo = load(topology)
    rng = np.random.default_rng(seed)
    kernels, feeds = {}, {}
    for n in envs:
        kernels[n] = compile_topology(topo, n_envs=n)
        k = len(kernels[n].residual_names)
        feeds[n] = _inputs(rng, n, len(kernels[n].muscles), len(kernels[n].dofs), k, 16 if n <= 64 else 4)
    interp_envs = [n for n in (1, 64) if n in envs] or [1]
    interps = {n: ReferenceInterpreter(topo, n_envs=n) for n in interp_envs}
    for n in interp_envs:
        if n not in feeds:
            feeds[n] = _inputs(rng, n, len(kernels[envs[0]].muscles), len(kernels[envs[0]].dofs),
                               len(kernels[envs[0]].residual_names), 16)
    clock = time.perf_counter if wall else time.process_time
    best: dict[tuple[str, int], float] = {}
    for _ in range(repeats):
        for n in envs:
            for residual in (False, True):
                key = ("kernel+residual" if residual else "kernel", n)
                t = _time_steps(kernels[n].step, feeds[n], residual, budget, clock)
                best[key] = min(best.get(key, float("inf")), t)
        for n in interp_envs:
            t = _time_steps(interps[n].step, feeds[n][:4 if n == 1 else 1], False, budget / 4, clock)
            best[("interpreter", n)] = min(best.get(("interpreter", n), float("inf")), t)
    interp_per_env = {n: best[("interpreter", n)] / n for n in interp_envs}
    rows = []
    for n in envs:
        ref = interp_per_env.get(n, interp_per_env.get(64, interp_per_env[min(interp_per_env)])) * n
        for variant in ("kernel", "kernel+residual"):
            t = best[(variant, n)]
            rows.append(KernelRow(n, variant, t, t / n, ref / t))
    rows += [KernelRow(n, "interpreter", best[("interpreter", n)], best[("interpreter", n)] / n)
             for n in interp_envs]
    return KernelBench(topo.name, len(kernels[envs[0]].plan.terms), repeats, "wall clock" if wall else "CPU time",
                       describe_machine(), rows)


def _inputs(rng, n_envs: int, n_muscles: int, n_dofs: int, k: int, count: int):
    out = []
    for _ in range(count):
        sensors = {"length": rng.uniform(0.4, 1.6, (n_envs, n_muscles)), "velocity": rng.normal(0, 1, (n_envs, n_muscles)),
                   "force": rng.uniform(0.0, 1.2, (n_envs, n_muscles)), "trunk_pitch": rng.normal(-0.1, 0.1, n_envs),
                   "trunk_pitch_rate": rng.normal(0, 0.5, n_envs), "dof_pos": rng.normal(0, 0.5, (n_envs, n_dofs)),
                   "dof_vel": rng.normal(0, 2, (n_envs, n_dofs))}
        out.append((sensors, rng.integers(0, 5, (n_envs, 2)), rng.uniform(-1, 1, (n_envs, k))))
    return out


def _time_steps(step, inputs, residual: bool, seconds: float, clock=time.process_time) -> float:
    """µs per call over whole passes through `inputs` until `seconds` of `clock` have passed."""
    n = 0
    start = clock()
    while True:
        for sensors, phase, action in inputs:
            step(sensors, phase, action if residual else None)
        n += len(inputs)
        elapsed = clock() - start
        if elapsed >= seconds:
            return elapsed / n * 1e6
