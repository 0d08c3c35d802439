"""A trained policy, ready to act: `load_policy(RUN_DIR or checkpoint file) -> Policy`.

`Policy.act` is the deterministic evaluation policy: the Gaussian's mean, mapped into the env's action
space exactly as during training. For the walker that is the action `reflexdsl walk --policy` feeds to
the env built from `Policy.config` (mode, topology, params, speed).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from .checkpoint import CheckpointError, list_checkpoints, load_checkpoint
from .config import HyperParameters
from .environments import ActionMap, EnvSpec
from .networks import GaussianActor
from .normalizer import ObservationNormalizer


class Policy:
    def __init__(self, actor: GaussianActor, normalizer: ObservationNormalizer | None, action_map: ActionMap,
                 spec: EnvSpec, step: int, source: Path):
        self.actor = actor.eval()
        self.normalizer = normalizer
        self.action_map = action_map
        self.spec = spec
        self.step = step
        self.source = source
        self.obs_dim = actor.torso[0].in_features
        self.act_dim = actor.mean_head.out_features

    @property
    def mode(self) -> str:
        """"residual", "direct", "dep" or "gym"."""
        return self.spec.mode

    @property
    def config(self) -> dict[str, Any]:
        """How to rebuild the env: mode, topology, params, speed, env_id, env_kwargs (and the step)."""
        return {**self.spec.to_dict(), "step": self.step}

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action (the mean) for obs of shape (obs_dim,) -> (act_dim,), or (n, obs_dim) -> (n, act_dim)."""
        obs = np.asarray(obs, dtype=np.float32)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        if batch.ndim != 2 or batch.shape[1] != self.obs_dim:
            raise ValueError(f"expected observations of shape ({self.obs_dim},) or (n, {self.obs_dim}), "
                             f"got {obs.shape}")
        inputs = torch.from_numpy(batch)
        if self.normalizer is not None:
            inputs = self.normalizer(inputs)
        mean, _ = self.actor(inputs)
        actions = self.action_map(mean.numpy())
        return actions[0] if single else actions


SHIPPED_POLICY = "policy.ckpt"  # the checkpoint of a shipped policy folder (policies/NAME/policy.ckpt)


def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint file, a run folder's newest checkpoint, or a shipped policy folder's policy.ckpt."""
    path = Path(path)
    if path.is_dir():
        found = list_checkpoints(path)
        if found:
            return found[-1][1]
        if (path / SHIPPED_POLICY).is_file():
            return path / SHIPPED_POLICY
        raise CheckpointError(f"no checkpoint in {path / 'checkpoints'} and no {SHIPPED_POLICY} in {path}")
    if not path.exists():
        raise CheckpointError(f"no such policy file or run folder: {path}")
    return path


def load_policy(path: str | Path) -> Policy:
    """Load the deterministic policy from a run folder (its newest checkpoint) or a checkpoint file.

    Raises CheckpointError (with a message for the user) for a missing, corrupt or foreign file.
    """
    file = resolve_checkpoint(path)
    payload = load_checkpoint(file)
    try:
        hparams = HyperParameters.from_dict(payload["hyperparameters"])
        spec = EnvSpec.from_dict(payload["env"])
        obs_dim, act_dim = int(payload["obs_dim"]), int(payload["act_dim"])
        config = hparams.mpo
        actor = GaussianActor(obs_dim, act_dim, config.hidden_sizes, config.min_std, config.max_std,
                                       config.init_mean_scale, config.init_std)
        actor.load_state_dict(payload["agent"]["actor"])
        normalizer = None
        if config.normalize_actor:
            normalizer = ObservationNormalizer(obs_dim, config.obs_std_floor, config.obs_clip)
            normalizer.load_state_dict(payload["agent"]["normalizer"])
        action_map = ActionMap.from_dict(payload["action_map"])
    except (KeyError, TypeError, RuntimeError) as exc:
        raise CheckpointError(f"{file} does not hold a policy this version can read: {exc}") from None
    return Policy(actor, normalizer, action_map, spec, int(payload["counters"]["steps"]), file)
