"""The shipped Residual-Reflex RL policy from Python: load it, walk 25 s beside the nominal controller (a = 0),
and see how far it moves each of the four reflex parameters, p = p0·(1 + λa).

    .venv/bin/python examples/agents_shipped_policy.py [--duration 25]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from reflexdsl.agents import load_policy
from reflexdsl.agents.evaluation import run_episode
from reflexdsl.envs import make

ROOT = Path(__file__).resolve().parents[1]
POLICY = ROOT / "policies" / "residual_h0918_rs2_speed1.2_plain"


def walk(env, act) -> tuple[dict, np.ndarray]:
    """One episode from the nominal initial state (agents.evaluation.run_episode) and every action taken."""
    actions = []

    def recorded(obs):
        actions.append(act(obs))
        return actions[-1]

    return run_episode(env, recorded, seed=0), np.array(actions)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=25.0, help="episode length in s")
    args = parser.parse_args()
    policy = load_policy(POLICY)
    config = policy.config  # the env the policy was trained in: mode, topology, params, target speed
    print(f"policy: {policy.source.relative_to(ROOT)}, {config['mode']} mode, trained {config['step']} steps "
          f"(this stage), target {config['speed']} m/s")
    # the paper's reward (no training-only reward options) and the nominal initial state (no start noise)
    env = make(config["mode"], topology=str(ROOT / config["topology"]), params=str(ROOT / config["params"]),
               target_speed=config["speed"], duration_s=args.duration)
    try:
        results = {"policy": walk(env, policy.act),
                   "nominal (a = 0)": walk(env, lambda obs: np.zeros(policy.act_dim))}
        kernel = env.unwrapped.kernel
        slots, params = kernel.residual_names, kernel.residual_params
        p0, lam = np.asarray(kernel.residual_nominal), kernel.residual_scale
    finally:
        env.close()
    for label, (run, _) in results.items():
        info = run["info"]
        speed = info["distance"] / info["time"]
        print(f"{label:>16}: {'fell' if run['fell'] else 'walked'} {info['time']:.2f} s at {speed:.3f} m/s, "
              f"return {run['return']:.1f}")
    actions = results["policy"][1]
    print(f"the policy's reflex parameters over the walk (λ = {lam}):")
    for k, (slot, name) in enumerate(zip(slots, params, strict=True)):
        p = p0[k] * (1 + lam * actions[:, k])
        print(f"  {slot} {name:<18} p0 = {p0[k]:8.4f}   p from {p.min():8.4f} to {p.max():8.4f}   "
              f"RMS a = {np.sqrt(np.mean(actions[:, k] ** 2)):.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
