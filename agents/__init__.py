"""Reinforcement learning for the walker: MPO (PyTorch), DEP exploration, training, trained policies.

One module per idea: config (hyperparameters), networks, normalizer, replay, mpo, dep, environments,
trainer, checkpoint, evaluation, logger, policy, bench. Importing this package is cheap; torch loads
with the first module that needs it, so `reflexdsl --help` stays fast.
"""

from __future__ import annotations

__all__ = ["load_policy", "Policy", "CheckpointError"]


def __getattr__(name: str):
    if name in ("load_policy", "Policy"):
        from . import policy

        return getattr(policy, name)
    if name == "CheckpointError":
        from .checkpoint import CheckpointError

        return CheckpointError
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
