"""`reflexdsl evaluate`'s episodes one env at a time against side by side in the walker's vector env, in one run.

The comparison `evaluate` makes (a residual policy and a = 0 from the same starts, agents/comparison.py), run

- one env:    `compare_with_nominal` on one H0918WalkEnv, one episode after the other (`evaluate --no-batch`);
- vector env: `compare_with_nominal` on an H0918VectorEnv of N envs (`evaluate --batch N`): the policy's and
              a = 0's episodes in one queue, an env refilled as its episode ends, the policy acting on all its
              envs' observations in one forward (`Policy.act_rows`).

Rates are simulated control steps per second of this process's CPU time (episodes only: building the envs and
loading the policy are not timed; the whole command, start-up included, is timed from outside, see
docs/PERFORMANCE.md), best of interleaved rounds. Every loop's episodes must equal the one-env loop's to the
last bit; the result says whether they did.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from .machine import describe_machine

ONE_ENV = "one env (evaluate --no-batch)"


@dataclass
class EvalRow:
    name: str
    n_envs: int  # envs stepped together (1 for the one-env loop)
    control_steps: int  # simulated control steps of one round, every episode of both controllers
    seconds: float  # the best round
    rate: float = 0.0  # control steps per second
    vs_one_env: float = 0.0  # rate over the one-env loop's


@dataclass
class EvalBench:
    policy: str
    episodes: int  # per controller (policy and a = 0)
    duration_s: float
    clock: str
    repeats: int
    machine: dict
    rows: list[EvalRow]
    same_results: bool  # every loop's episodes equal the one-env loop's, to the last bit


def measure_eval(policy_path: str, episodes: int = 4, duration_s: float = 5.0, sizes: tuple[int, ...] = (32,),
                 repeats: int = 3, wall: bool = False) -> EvalBench:
    """Both loops on the policy's training starts (seeds 0..episodes-1); a vector env size above the number of
    episodes (2 × episodes) is cut to it. ValueError for an env the policy's settings do not build."""
    from gymnasium.vector import AutoresetMode

    from reflexdsl.agents.comparison import compare_with_nominal, comparison_setting
    from reflexdsl.agents.policy import load_policy
    from reflexdsl.agents.threads import setup_torch_threads
    from reflexdsl.envs import make, make_vector

    setup_torch_threads(1)
    clock = time.perf_counter if wall else time.process_time
    policy = load_policy(policy_path)
    where = comparison_setting(policy.config)
    kwargs = dict(topology=where["topology"], params=where["params"], target_speed=where["speed"],
                  duration_s=duration_s, position_noise=where["noise"][0], velocity_noise=where["noise"][1],
                  swap_legs=where["legs"] == "left", random_swap=where["legs"] == "random")
    seeds = range(episodes)
    loops = {ONE_ENV: (1, make("residual", **kwargs))}
    for n in sorted({min(size, 2 * episodes) for size in sizes}):
        loops[f"vector env, N = {n}"] = (n, make_vector("residual", n, autoreset_mode=AutoresetMode.DISABLED,
                                                         **kwargs))
    dt = 0.005
    best: dict[str, EvalRow] = {}
    results: dict[str, list] = {}
    for _ in range(repeats):
        for name, (n, env) in loops.items():
            started = clock()
            rows, _ = compare_with_nominal(policy, env, seeds, where["speed"])
            seconds = clock() - started
            results[name] = rows
            steps = sum(round(r[who]["survived_s"] / dt) for r in rows for who in ("policy", "nominal"))
            if name not in best or seconds < best[name].seconds:
                best[name] = EvalRow(name, n, steps, seconds)
    one = best[ONE_ENV]
    for row in best.values():
        row.rate = row.control_steps / row.seconds
        row.vs_one_env = row.rate / (one.control_steps / one.seconds)
    import mujoco
    import torch

    machine = {**describe_machine(), "mujoco": mujoco.__version__, "torch": torch.__version__}
    return EvalBench(policy=str(policy_path), episodes=episodes, duration_s=duration_s,
                     clock="wall-clock" if wall else "process CPU", repeats=repeats, machine=machine,
                     rows=list(best.values()), same_results=all(r == results[ONE_ENV] for r in results.values()))
