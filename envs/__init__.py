"""Musculoskeletal walkers in MuJoCo and their Gymnasium environments (installed as `reflexdsl.envs`).

    env = reflexdsl.envs.make("residual", params=reflexdsl.resources.SPEED_1_2_PARAMS, target_speed=1.2)
    env = reflexdsl.envs.make("residual", body="myolegs22")      # another body: its shipped topology and params

or through Gymnasium: `gymnasium.make("reflexdsl/H0918Residual-v0", ...)`, one id per registered body and mode
(`reflexdsl/<Body><Mode>-v0`, e.g. "reflexdsl/Myolegs22Residual-v0"); N of them stepped together:
`reflexdsl.envs.make_vector("residual", 16, params=...)`. A body is a description file (`NAME.body.toml`,
reflexdsl/bodyfile.py); the topology defaults to the body's shipped one (reflexdsl/resources.py), from any
working directory.
"""

from __future__ import annotations

import gymnasium as gym

from reflexdsl.resources import DEFAULT_BODY

MODES = ("reflex", "residual", "direct")


def env_id(body: str, mode: str) -> str:
    """The Gymnasium id of a registered body's walker in a mode: reflexdsl/<Body><Mode>-v0."""
    return f"reflexdsl/{body[:1].upper()}{body[1:]}{mode.capitalize()}-v0"


def _body_ids() -> dict[str, dict[str, str]]:
    from reflexdsl.bodyfile import registered_bodies

    return {body: {mode: env_id(body, mode) for mode in MODES} for body in registered_bodies()}


BODY_ENV_IDS = _body_ids()  # body -> mode -> id
ENV_IDS = BODY_ENV_IDS[DEFAULT_BODY]  # the default body's ids


def make(mode: str = "reflex", **kwargs):
    """Create the walker env in one of the modes "reflex", "residual", "direct" (see envs/env.py)."""
    from .env import WalkEnv

    return WalkEnv(mode=mode, **kwargs)


def make_vector(mode: str = "reflex", num_envs: int | None = None, **kwargs):
    """Create `num_envs` walker envs as one Gymnasium vector env, stepped by one batched walker (see
    envs/vector_env.py); each env is `make(mode, **kwargs)`'s env, bit for bit."""
    from .vector_env import WalkVectorEnv

    return WalkVectorEnv(mode, num_envs, **kwargs)


def _register() -> None:
    for body, ids in BODY_ENV_IDS.items():
        for mode, env_id_ in ids.items():
            if env_id_ not in gym.registry:
                kwargs = {"mode": mode} if body == DEFAULT_BODY else {"mode": mode, "body": body}
                gym.register(id=env_id_, entry_point="reflexdsl.envs.env:WalkEnv", kwargs=kwargs,
                             disable_env_checker=True)


_register()

__all__ = ["make", "make_vector", "ENV_IDS", "BODY_ENV_IDS", "env_id"]
