"""`reflexdsl bench kernel`: the compiled kernel against the reference interpreter, in one run.

For each batch size the kernel steps over a cycle of pre-generated random sensors and phases, with and
without a residual action; rounds are interleaved and the best round is kept (the machine is shared).
The interpreter runs the same inputs at one env and at 64 envs (it is linear in envs; 1024 would take
minutes).  Reported: µs per step, µs per env-step, and the interpreter/kernel ratio at the same batch.
Times are this process's CPU time by default (the machine is shared with long optimizations, whose
scheduling would otherwise dominate wall-clock numbers); `--wall` uses the wall clock.
"""

from __future__ import annotations

import argparse
import time

DEFAULT_TOPOLOGY = "topologies/h0918_rs2.reflex"


def register_bench(subparsers) -> None:
    p = subparsers.add_parser("kernel", help="compiled reflex kernel vs the reference interpreter (µs per step)",
                              description=__doc__.split("\n\n")[0] + "\n\n" + __doc__.split("\n\n")[1],
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--topology", default=DEFAULT_TOPOLOGY, help=f"a .reflex topology (default {DEFAULT_TOPOLOGY})")
    p.add_argument("--envs", default="1,64,1024", help="comma-separated batch sizes (default 1,64,1024)")
    p.add_argument("--repeats", type=int, default=5, metavar="R", help="interleaved rounds, best kept (default 5)")
    p.add_argument("--budget", type=float, default=0.2, metavar="S",
                   help="seconds per kernel measurement and round (default 0.2)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--wall", action="store_true", help="time with the wall clock instead of CPU time")
    p.set_defaults(func=run)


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


def measure(topology: str, envs: list[int], repeats: int = 5, budget: float = 0.2, seed: int = 0,
            wall: bool = False) -> dict:
    import numpy as np

    from reflexdsl.lang.api import compile as compile_topology
    from reflexdsl.lang.api import load
    from reflexdsl.lang.interpreter import ReferenceInterpreter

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
    return {"topology": topo.name, "terms": len(kernels[envs[0]].plan.terms), "best_us": best,
            "interp_envs": interp_envs}


def run(args) -> int:
    import platform

    from reflexdsl.errors import UserError

    try:
        envs = [int(x) for x in args.envs.split(",") if x.strip()]
    except ValueError:
        raise UserError(f"--envs must be comma-separated integers, not {args.envs!r}", hint="e.g. --envs 1,64,1024") from None
    if not envs or min(envs) < 1:
        raise UserError("--envs needs positive batch sizes", hint="e.g. --envs 1,64,1024")
    if args.repeats < 1 or not args.budget > 0:
        raise UserError("--repeats and --budget must be positive")
    result = measure(args.topology, envs, args.repeats, args.budget, args.seed, args.wall)
    best = result["best_us"]
    print(f"kernel benchmark: {result['topology']} ({result['terms']} terms), best of {args.repeats} rounds, "
          f"{'wall clock' if args.wall else 'CPU time'}, python {platform.python_version()}, "
          f"numpy {__import__('numpy').__version__}")
    print(f"{'n_envs':>7} {'variant':<16} {'µs/step':>10} {'µs/env-step':>12} {'× interpreter':>14}")
    interp_per_env = {n: best[("interpreter", n)] / n for n in result["interp_envs"]}
    for n in envs:
        ref = interp_per_env.get(n, interp_per_env.get(64, interp_per_env[min(interp_per_env)])) * n
        for variant in ("kernel", "kernel+residual"):
            t = best[(variant, n)]
            print(f"{n:>7} {variant:<16} {t:>10.2f} {t / n:>12.4f} {ref / t:>13.0f}×")
    for n in result["interp_envs"]:
        t = best[("interpreter", n)]
        print(f"{n:>7} {'interpreter':<16} {t:>10.1f} {t / n:>12.2f}")
    print("(× interpreter: the interpreter's µs/env-step at the nearest measured batch, times n_envs, over the "
          "kernel's µs/step)")
    return 0
