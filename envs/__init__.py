"""The H0918 MuJoCo walker and its Gymnasium environments (installed as `reflexdsl.envs`).

    env = reflexdsl.envs.make("residual", params=reflexdsl.resources.SPEED_1_2_PARAMS, target_speed=1.2)

or through Gymnasium: `gymnasium.make("reflexdsl/H0918Residual-v0", topology=..., params=...)`; N of them stepped
together: `reflexdsl.envs.make_vector("residual", 16, params=...)`. The topology
defaults to the shipped h0918_rs2.reflex (reflexdsl/resources.py), from any working directory.
"""

from __future__ import annotations

import gymnasium as gym

ENV_IDS = {
    "reflex": "reflexdsl/H0918Reflex-v0",
    "residual": "reflexdsl/H0918Residual-v0",
    "direct": "reflexdsl/H0918Direct-v0",
}


def make(mode: str = "reflex", **kwargs):
    """Create the walker env in one of the modes "reflex", "residual", "direct" (see envs/env.py)."""
    from .env import H0918WalkEnv

    return H0918WalkEnv(mode=mode, **kwargs)


def make_vector(mode: str = "reflex", num_envs: int | None = None, **kwargs):
    """Create `num_envs` walker envs as one Gymnasium vector env, stepped by one batched walker (see
    envs/vector_env.py); each env is `make(mode, **kwargs)`'s env, bit for bit."""
    from .vector_env import H0918VectorEnv

    return H0918VectorEnv(mode, num_envs, **kwargs)


def _register() -> None:
    for mode, env_id in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="reflexdsl.envs.env:H0918WalkEnv", kwargs={"mode": mode},
                         disable_env_checker=True)


_register()

__all__ = ["make", "make_vector", "ENV_IDS"]
