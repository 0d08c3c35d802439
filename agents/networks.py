"""Actor and critic: MLPs with ReLU hidden layers (paper §3.5: 2 x 256 for both).

Both take observations that the agent has already normalized (agents/normalizer.py), so the networks
stay plain functions of their inputs. The actor is a diagonal Gaussian whose mean is squashed by tanh
into [-1, 1] and whose std is softplus(.) clamped to [min_std, max_std]. Samples are *not* squashed:
they may leave [-1, 1], and the MPO action penalty pulls them back (as in the reference).
"""

from __future__ import annotations

import torch
from torch import nn


def mlp(sizes: list[int]) -> nn.Sequential:
    """Linear layers of the given widths with a ReLU after every layer, the last one included."""
    layers: list[nn.Module] = []
    for fan_in, fan_out in zip(sizes[:-1], sizes[1:], strict=True):
        layers += [nn.Linear(fan_in, fan_out), nn.ReLU(inplace=True)]
    return nn.Sequential(*layers)


class GaussianActor(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, hidden_sizes: tuple[int, ...], min_std: float, max_std: float,
                 init_mean_scale: float = 1.0, init_std: float | list[float] | None = None):
        super().__init__()
        self.torso = mlp([obs_dim, *hidden_sizes])
        self.mean_head = nn.Linear(hidden_sizes[-1], act_dim)
        self.std_head = nn.Linear(hidden_sizes[-1], act_dim)
        self.min_std = min_std
        self.max_std = max_std
        with torch.no_grad():
            # a residual policy should start at the nominal controller (mean ≈ 0): shrink the mean head
            self.mean_head.weight.mul_(init_mean_scale)
            self.mean_head.bias.mul_(init_mean_scale)
            if init_std is not None:  # softplus(bias) = init_std (one, or one per action), small weights around it
                stds = torch.as_tensor(init_std, dtype=self.std_head.bias.dtype).expand(act_dim)
                self.std_head.weight.mul_(0.01)
                self.std_head.bias.copy_(torch.log(torch.expm1(stds)))

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and std of the action distribution, each of shape (batch, act_dim)."""
        hidden = self.torso(obs)
        mean = torch.tanh(self.mean_head(hidden))
        std = nn.functional.softplus(self.std_head(hidden)).clamp(self.min_std, self.max_std)
        return mean, std


class QCritic(nn.Module):
    """Q(s, a) from [s, a] (a raw, unclipped); accepts several sampled actions per state at once."""

    def __init__(self, obs_dim: int, act_dim: int, hidden_sizes: tuple[int, ...]):
        super().__init__()
        self.obs_dim = obs_dim
        self.first = nn.Linear(obs_dim + act_dim, hidden_sizes[0])
        self.rest = mlp(list(hidden_sizes))
        self.value_head = nn.Linear(hidden_sizes[-1], 1)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """obs (B, obs_dim) with actions (B, act_dim) -> (B,), or actions (N, B, act_dim) -> (N, B).

        The first layer is Linear([s, a]) = W_s s + W_a a + b. With N actions per state the W_s s half
        is computed once per state and broadcast, which saves most of the first layer's cost; it is added
        in place into the (N, B, hidden) W_a a, which saves allocating and writing a second one.
        """
        weight_obs = self.first.weight[:, : self.obs_dim]
        weight_act = self.first.weight[:, self.obs_dim:]
        state_part = nn.functional.linear(obs, weight_obs, self.first.bias)
        pre = nn.functional.linear(actions, weight_act).add_(state_part)
        hidden = self.rest(torch.relu_(pre))
        return self.value_head(hidden).squeeze(-1)
