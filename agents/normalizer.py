"""Running observation normalizer: (obs - mean) / max(std, floor), clipped.

Observations are *recorded* every env step but only *committed* to the statistics the networks use
at the start of each update round, so every minibatch of a round sees the same normalization and
the policy does not drift between rounds without learning. Statistics are merged with Chan et al.'s
parallel formula (count, mean, M2) in float64, which stays exact over millions of samples.
"""

from __future__ import annotations

import numpy as np
import torch


class ObservationNormalizer:
    def __init__(self, obs_dim: int, std_floor: float = 1e-2, clip: float = 10.0, device=None):
        self.device = device  # of the tensors the networks read (None: the CPU)
        self.std_floor = std_floor
        self.clip = clip
        self.count = 0.0
        self.mean = np.zeros(obs_dim)
        self.m2 = np.zeros(obs_dim)
        self.pending_count = 0.0
        self.pending_mean = np.zeros(obs_dim)
        self.pending_m2 = np.zeros(obs_dim)
        self._refresh_tensors()

    def record(self, obs: np.ndarray) -> None:
        """Add a batch (n, obs_dim) to the pending statistics."""
        obs = np.asarray(obs, dtype=np.float64).reshape(-1, self.mean.size)
        if len(obs) == 0:
            return
        batch_mean = obs.mean(axis=0)
        batch_m2 = ((obs - batch_mean) ** 2).sum(axis=0)
        self.pending_count, self.pending_mean, self.pending_m2 = _merge(
            self.pending_count, self.pending_mean, self.pending_m2, float(len(obs)), batch_mean, batch_m2)

    def commit(self) -> None:
        """Fold the pending statistics into the ones used for normalization."""
        if self.pending_count == 0:
            return
        self.count, self.mean, self.m2 = _merge(
            self.count, self.mean, self.m2, self.pending_count, self.pending_mean, self.pending_m2)
        self.pending_count = 0.0
        self.pending_mean = np.zeros_like(self.mean)
        self.pending_m2 = np.zeros_like(self.m2)
        self._refresh_tensors()

    @property
    def std(self) -> np.ndarray:
        if self.count == 0:
            return np.ones_like(self.mean)
        return np.maximum(np.sqrt(self.m2 / self.count), self.std_floor)

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        # in place after the subtraction, which made a new tensor: one allocation instead of three
        return (obs - self._mean_t).div_(self._std_t).clamp_(-self.clip, self.clip)

    def normalize_numpy(self, obs: np.ndarray) -> np.ndarray:
        return np.clip((obs - self.mean) / self.std, -self.clip, self.clip)

    def _refresh_tensors(self) -> None:
        self._mean_t = torch.as_tensor(self.mean, dtype=torch.float32, device=self.device)
        self._std_t = torch.as_tensor(self.std, dtype=torch.float32, device=self.device)

    def state_dict(self) -> dict:
        return {key: getattr(self, key) if np.isscalar(getattr(self, key)) else getattr(self, key).copy()
                for key in ("std_floor", "clip", "count", "mean", "m2", "pending_count", "pending_mean", "pending_m2")}

    def load_state_dict(self, state: dict) -> None:
        for key, value in state.items():
            setattr(self, key, value if np.isscalar(value) else np.array(value, dtype=np.float64))
        self._refresh_tensors()


def _merge(n_a: float, mean_a: np.ndarray, m2_a: np.ndarray, n_b: float, mean_b: np.ndarray, m2_b: np.ndarray):
    total = n_a + n_b
    delta = mean_b - mean_a
    mean = mean_a + delta * (n_b / total)
    m2 = m2_a + m2_b + delta**2 * (n_a * n_b / total)
    return total, mean, m2
