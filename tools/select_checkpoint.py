"""Choose a residual run's checkpoint on validation starts, by the issue's criteria, without touching test starts.

    python tools/select_checkpoint.py runs/residual12_D2 --first-seed 1000000 --episodes 5 --from-step 100000

Every checkpoint of the run (keep them with `reflexdsl train --keep-checkpoints 0`) is compared with a = 0 on the
same validation starts (by default the trainer's own evaluation starts, seeds 1 000 000 + e, with the run's start
noise and random leg). A checkpoint qualifies when it survives every start and earns more of the paper's reward
than a = 0; among those the one with the smallest speed error is chosen. Report the chosen checkpoint on other
seeds (`reflexdsl evaluate CKPT --first-seed 100 --episodes 20`). Behind docs/RESULTS.md §2.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from reflexdsl.agents.threads import setup_torch_threads


def main() -> None:
    setup_torch_threads(1)  # before torch loads: one thread, idle OpenMP threads asleep
    from reflexdsl.agents import load_policy
    from reflexdsl.agents.checkpoint import list_checkpoints

    from reflexdsl.commands.evaluate import compare_with_nominal, score_episodes
    from reflexdsl.commands.walk import make_walker_env

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", help="a `reflexdsl train --mode residual` run folder")
    parser.add_argument("--first-seed", type=int, default=1_000_000)
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--from-step", type=int, default=0, help="ignore earlier checkpoints")
    args = parser.parse_args()
    found = [(step, path) for step, path in list_checkpoints(Path(args.run)) if step >= args.from_step]
    if not found:
        raise SystemExit(f"no checkpoint at or after step {args.from_step} in {args.run}")
    config = load_policy(found[0][1]).config
    kwargs = config["env_kwargs"] or {}
    env = make_walker_env("residual", config["topology"], config["params"], config["speed"], 25.0, [], {}, None,
                          (kwargs.get("position_noise", 0.0), kwargs.get("velocity_noise", 0.0)),
                          random_swap=bool(kwargs.get("random_swap")))
    seeds = range(args.first_seed, args.first_seed + args.episodes)
    act_dim = env.action_space.shape[0]
    nominal_rows = score_episodes(env, lambda obs: np.zeros(act_dim), seeds, config["speed"])  # a = 0, once
    print(f"{'step':>8} {'survived':>8} {'speed err':>9} {'return':>8}   (a = 0 on the same starts below)")
    qualified = []
    try:
        for step, path in found:
            _, summary = compare_with_nominal(load_policy(path), env, seeds, config["speed"], nominal=nominal_rows)
            nominal = summary["nominal"]
            p = summary["policy"]
            ok = p["survived"] == p["episodes"] and p["return"] > nominal["return"]
            print(f"{step:>8} {p['survived']:>5}/{p['episodes']} {p['speed_error']:>9.4f} {p['return']:>8.1f}"
                  + ("  qualifies" if ok else ""))
            if ok:
                qualified.append((p["speed_error"], step, path))
    finally:
        env.close()
    print(f"{'a = 0':>8} {nominal['survived']:>5}/{nominal['episodes']} {nominal['speed_error']:>9.4f} "
          f"{nominal['return']:>8.1f}")
    if qualified:
        error, step, path = min(qualified)
        print(f"chosen: step {step} ({path}), speed error {error:.4f} on the validation starts")
    else:
        print("no checkpoint survives every start and beats a = 0 on reward")


if __name__ == "__main__":
    main()
