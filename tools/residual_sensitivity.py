"""How many perturbed starts the walker falls from when one residual slot is held at a constant value.

    python tools/residual_sensitivity.py --offsets 0,0.013,0,0 0,-0.013,0,0 0.05,0,0,0 --episodes 12

Each row runs the residual env with a fixed action a (p = p0·(1 + λ·a) for the whole episode) from the
starts seeds FIRST..FIRST+N-1 (training-like noise and a random stance leg by default) and prints the falls
and the mean return. Behind docs/NOTES-2026.md (the 2026-12-13 and 2026-12-14 training entries).
"""

from __future__ import annotations

import argparse

import numpy as np

from reflexdsl.agents.evaluation import run_episode
from reflexdsl.envs import make


def falls_with_constant_action(action, *, topology, params, speed, noise, episodes, first_seed):
    env = make("residual", topology=topology, params=params, target_speed=speed, position_noise=noise[0],
               velocity_noise=noise[1], random_swap=True)
    try:
        runs = [run_episode(env, lambda obs: action, seed) for seed in range(first_seed, first_seed + episodes)]
    finally:
        env.close()
    return sum(run["fell"] for run in runs), float(np.mean([run["return"] for run in runs]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--offsets", nargs="+", required=True, metavar="A1,A2,A3,A4",
                        help="constant residual actions, one comma-separated vector each")
    parser.add_argument("--topology", default="topologies/h0918_rs2.reflex")
    parser.add_argument("--params", default="topologies/h0918_rs2.speed1.2.params.json")
    parser.add_argument("--speed", type=float, default=1.2)
    parser.add_argument("--noise", type=float, nargs=2, default=(0.01, 0.05), metavar=("POS", "VEL"))
    parser.add_argument("--episodes", type=int, default=12)
    parser.add_argument("--first-seed", type=int, default=100)
    args = parser.parse_args()
    print(f"{'constant a':>24}  falls  mean return  ({args.episodes} starts from seed {args.first_seed}, "
          f"noise {args.noise[0]:g}/{args.noise[1]:g}, random leg)")
    for text in args.offsets:
        action = np.array([float(x) for x in text.split(",")])
        falls, mean_return = falls_with_constant_action(
            action, topology=args.topology, params=args.params, speed=args.speed, noise=args.noise,
            episodes=args.episodes, first_seed=args.first_seed)
        print(f"{text:>24}  {falls:>3}/{args.episodes}  {mean_return:>11.1f}")


if __name__ == "__main__":
    main()
