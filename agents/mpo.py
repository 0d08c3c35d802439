"""Maximum a Posteriori Policy Optimisation (Abdolmaleki et al. 2018), as trained in depRL.

One `MPO.update(batch)` does, on a replayed minibatch:
  1. critic: expected-SARSA target r + d * mean_j Q'(s', a'_j), a'_j ~ pi'(.|s'), MSE loss;
  2. actor, E-step: N actions a_ij ~ pi'(.|s_i) from the *target* policy, weights
     w_ij = softmax_j(Q'(s_i, a_ij) / eta), the temperature eta found by its dual with KL bound epsilon;
     an action-bound penalty adds a second weight set softmax_j(-||a_ij - clip(a_ij)|| / eta_pen);
  3. actor, M-step: weighted maximum likelihood, decoupled: the mean is fitted with the target's std and
     the std with the target's mean, each under its own per-dimension KL bound (Lagrange multipliers
     alpha_mean, alpha_std learned by gradient descent on their duals);
  4. Polyak-average the target networks.
The loss pieces are module-level functions so the tests can check each against its definition.
`device` (a torch device: "cpu", the default, or "cuda") holds the networks, duals, optimizers and the
normalizer's tensors, and runs the updates; observations and minibatches come in as numpy arrays and actions go
out as numpy arrays. The sampling noise is always drawn on the CPU from CPU generators (then moved), so a
run's random numbers, and its checkpoints, do not depend on the device. On the CPU nothing is copied: the
default path is the same as it was before `device` existed.
agents/mpo_reference.py keeps the update as first written; tests/agents/test_mpo_reference.py holds this one
to it bit for bit, so a speed-up here may change how, never what, it computes. A `PhaseClock` on the agent
times the update's phases (`reflexdsl bench train --breakdown`).
"""

from __future__ import annotations

import collections
import copy
import math
import time

import numpy as np
import torch
from torch import nn

from .config import MPOConfig
from .networks import GaussianActor, QCritic
from .normalizer import ObservationNormalizer

DUAL_FLOOR = 1e-8  # added after softplus so temperatures and multipliers stay strictly positive
LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))  # torch.distributions.Normal's constant, computed its way


def positive(log_value: torch.Tensor) -> torch.Tensor:
    """The reference stores duals as unconstrained parameters mapped through softplus (not exp)."""
    return nn.functional.softplus(log_value) + DUAL_FLOOR


def e_step(values: torch.Tensor, temperature: torch.Tensor, epsilon: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Non-parametric E-step over N samples (dim 0) per state (dim 1).

    Returns the sample weights softmax_j(values / eta) (no gradient) and the temperature dual
    g(eta) = eta * epsilon + eta * mean_i log mean_j exp(values_ij / eta), whose minimizer makes the
    weights' KL to the uniform sample distribution equal to epsilon.
    """
    weights = torch.softmax(values / temperature.detach(), dim=0).detach()
    log_mean_exp = torch.logsumexp(values / temperature, dim=0) - math.log(values.shape[0])
    dual_loss = temperature * (epsilon + log_mean_exp.mean())
    return weights, dual_loss.squeeze()


def action_bound_cost(actions: torch.Tensor) -> torch.Tensor:
    """-||a - clip(a, -1, 1)||_2 over the last axis: zero inside the bounds, negative outside."""
    return -torch.linalg.vector_norm(actions - actions.clamp(-1.0, 1.0), dim=-1)


def gaussian_kl(mean_p: torch.Tensor, std_p: torch.Tensor, mean_q: torch.Tensor, std_q: torch.Tensor) -> torch.Tensor:
    """Per-dimension KL(N(mean_p, std_p) || N(mean_q, std_q))."""
    return torch.log(std_q / std_p) + (std_p**2 + (mean_p - mean_q) ** 2) / (2 * std_q**2) - 0.5


def constraint_losses(kl_per_dim: torch.Tensor, multiplier: torch.Tensor, epsilon: float):
    """(penalty on the policy, loss of the multiplier's dual) for a KL bound per action dimension."""
    penalty = (multiplier.detach() * kl_per_dim).sum()
    dual_loss = (multiplier * (epsilon - kl_per_dim.detach())).sum()
    return penalty, dual_loss


def gaussian_log_prob(actions: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """Per-dimension log N(a; mean, std), as torch.distributions.Normal(mean, std).log_prob(a) computes it (the
    same ops in the same order), without the distribution object and its argument checks."""
    return -((actions - mean) ** 2) / (2 * std**2) - std.log() - LOG_SQRT_2PI


def weighted_log_likelihood(weights: torch.Tensor, actions: torch.Tensor, mean: torch.Tensor, std: torch.Tensor):
    """-mean_i sum_j w_ij log N(a_ij; mean_i, std_i), log-probabilities summed over action dimensions."""
    log_prob = gaussian_log_prob(actions, mean, std).sum(dim=-1)
    return -(weights * log_prob).sum(dim=0).mean()


class PhaseClock:
    """Seconds per phase of `MPO.update`, summed over updates (`reflexdsl bench train --breakdown`).

    torch on the CPU has finished an op when it returns, so a lap times exactly the ops issued since the
    previous lap. The default timer is this process's CPU time, which leaves out the time other jobs on a
    shared machine take the cores. An agent's clock is `NO_CLOCK` unless a benchmark sets one.
    """

    def __init__(self, timer=time.process_time):
        self.seconds: dict[str, float] = collections.defaultdict(float)
        self.timer = timer
        self._last = 0.0

    def start(self) -> None:
        self._last = self.timer()

    def lap(self, phase: str) -> None:
        now = self.timer()
        self.seconds[phase] += now - self._last
        self._last = now


class _NoClock:
    def start(self) -> None:
        pass

    def lap(self, phase: str) -> None:
        pass


NO_CLOCK = _NoClock()


class MPO:
    """Actor, critic, their targets, the observation normalizer, the duals and the three optimizers."""

    def __init__(self, obs_dim: int, act_dim: int, config: MPOConfig, seed: int = 0,
                 device: str | torch.device = "cpu"):
        self.config = config
        self.obs_dim = obs_dim
        self.act_dim = act_dim
        self.device = torch.device(device)
        self.on_cpu = self.device.type == "cpu"
        self.normalizer = ObservationNormalizer(obs_dim, config.obs_std_floor, config.obs_clip, device=self.device)
        with torch.random.fork_rng(devices=[]):  # deterministic init without touching global RNG state
            torch.manual_seed(seed)  # on the CPU whatever the device: the same initial networks everywhere
            self.actor = GaussianActor(obs_dim, act_dim, config.hidden_sizes, config.min_std, config.max_std,
                                       config.init_mean_scale, config.initial_stds(act_dim)).to(self.device)
            self.critic = QCritic(obs_dim, act_dim, config.hidden_sizes).to(self.device)
        self.target_actor = copy.deepcopy(self.actor).requires_grad_(False)
        self.target_critic = copy.deepcopy(self.critic).requires_grad_(False)
        self.log_temperature = nn.Parameter(torch.tensor([config.init_log_temperature], device=self.device))
        self.log_penalty_temperature = nn.Parameter(torch.tensor([config.init_log_penalty_temperature],
                                                                 device=self.device))
        self.log_alpha_mean = nn.Parameter(torch.full((act_dim,), config.init_log_alpha_mean, device=self.device))
        self.log_alpha_std = nn.Parameter(torch.full((act_dim,), config.init_log_alpha_std, device=self.device))
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=config.lr_actor, fused=True)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=config.lr_critic, fused=True)
        self.dual_optimizer = torch.optim.Adam(self.duals(), lr=config.lr_dual, fused=True)
        self.generator = torch.Generator().manual_seed(seed)
        self.clock: PhaseClock | _NoClock = NO_CLOCK

    def on_device(self, tensor: torch.Tensor) -> torch.Tensor:
        """A CPU tensor on the agent's device (on the CPU: the tensor itself, no copy)."""
        return tensor if self.on_cpu else tensor.to(self.device)

    def tensor(self, array: np.ndarray) -> torch.Tensor:
        """A numpy array as a tensor on the agent's device (on the CPU: the array's own memory, no copy)."""
        return self.on_device(torch.from_numpy(array))

    def _noise(self, shape, generator: torch.Generator | None = None) -> torch.Tensor:
        """Standard normal noise drawn on the CPU from `generator` (default: the agent's), on the agent's device."""
        return self.on_device(torch.randn(shape, generator=generator or self.generator))

    def duals(self) -> list[nn.Parameter]:
        return [self.log_temperature, self.log_penalty_temperature, self.log_alpha_mean, self.log_alpha_std]

    # ---- acting

    def actor_input(self, obs: torch.Tensor) -> torch.Tensor:
        return self.normalizer(obs) if self.config.normalize_actor else obs

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = False, actor: nn.Module | None = None,
            generator: torch.Generator | None = None) -> np.ndarray:
        """Actions in the policy's space [-1, 1]^k (samples may leave it) for a batch of observations.
        `actor`/`generator` replace the agent's own (the "overlap" schedule acts with a snapshot of the
        actor and its own generator while a background thread updates the agent)."""
        obs_t = self.on_device(torch.as_tensor(np.asarray(obs), dtype=torch.float32))
        mean, std = (actor or self.actor)(self.actor_input(obs_t))
        if deterministic:
            return mean.cpu().numpy()
        return (mean + std * self._noise(mean.shape, generator)).cpu().numpy()

    def _sample(self, mean: torch.Tensor, std: torch.Tensor, count: int) -> torch.Tensor:
        return mean + std * self._noise((count, *mean.shape))

    # ---- learning

    def update(self, batch: dict[str, np.ndarray], actor: bool = True) -> dict[str, float]:
        """One minibatch: critic, then (unless `actor` is False, the critic warm-up) actor and duals, then
        the Polyak step of both targets."""
        self.clock.start()
        obs = self.tensor(batch["obs"])
        with torch.no_grad():
            obs_norm = self.normalizer(obs)  # the critic's input, and the actor's: normalized once
        stats = self.update_critic(obs, self.tensor(batch["actions"]), self.tensor(batch["rewards"]),
                                   self.tensor(batch["next_obs"]), self.tensor(batch["discounts"]),
                                   obs_norm=obs_norm)
        if actor:
            stats.update(self.update_actor(obs, obs_norm=obs_norm))
        self.update_targets()
        self.clock.lap("polyak")
        return stats

    def update_critic(self, obs, actions, rewards, next_obs, discounts, obs_norm=None) -> dict[str, float]:
        config, clock = self.config, self.clock
        with torch.no_grad():
            next_norm = self.normalizer(next_obs)
            mean, std = self.target_actor(next_norm if config.normalize_actor else next_obs)
            next_actions = self._sample(mean, std, config.critic_target_samples)
            next_values = self.target_critic(next_norm, next_actions).mean(dim=0)
            targets = rewards + discounts * next_values
        clock.lap("critic target")
        values = self.critic(self.normalizer(obs) if obs_norm is None else obs_norm, actions)
        loss = nn.functional.mse_loss(values, targets)
        clock.lap("critic forward")
        self.critic_optimizer.zero_grad(set_to_none=True)
        loss.backward()
        clock.lap("critic backward")
        self.critic_optimizer.step()
        clock.lap("critic adam")
        stats = {"critic/loss": loss.item(), "critic/q": values.mean().item()}
        clock.lap("critic stats")
        return stats

    def update_actor(self, obs: torch.Tensor, obs_norm: torch.Tensor | None = None) -> dict[str, float]:
        config, clock = self.config, self.clock
        with torch.no_grad():
            torch._foreach_clamp_min_(self.duals(), config.min_log_dual)
            if obs_norm is None:
                obs_norm = self.normalizer(obs)
            actor_in = obs_norm if config.normalize_actor else obs
            target_mean, target_std = self.target_actor(actor_in)
            actions = self._sample(target_mean, target_std, config.action_samples)  # (N, B, A)
            values = self.target_critic(obs_norm, actions)  # (N, B)
        clock.lap("actor target")

        temperature = positive(self.log_temperature)
        weights, temperature_loss = e_step(values, temperature, config.epsilon)
        dual_loss = temperature_loss
        if config.action_penalization:
            penalty_temperature = positive(self.log_penalty_temperature)
            penalty_weights, penalty_loss = e_step(action_bound_cost(actions), penalty_temperature,
                                                   config.epsilon_penalty)
            weights = weights + penalty_weights
            dual_loss = dual_loss + penalty_loss
        clock.lap("e-step")

        mean, std = self.actor(actor_in)
        mean_loss = weighted_log_likelihood(weights, actions, mean, target_std)
        std_loss = weighted_log_likelihood(weights, actions, target_mean, std)
        kl_mean = gaussian_kl(target_mean, target_std, mean, target_std).mean(dim=0)
        kl_std = gaussian_kl(target_mean, target_std, target_mean, std).mean(dim=0)
        alpha_mean = positive(self.log_alpha_mean)
        alpha_std = positive(self.log_alpha_std)
        mean_penalty, alpha_mean_loss = constraint_losses(kl_mean, alpha_mean, config.epsilon_mean)
        std_penalty, alpha_std_loss = constraint_losses(kl_std, alpha_std, config.epsilon_std)
        loss = mean_loss + std_loss + mean_penalty + std_penalty + dual_loss + alpha_mean_loss + alpha_std_loss
        clock.lap("m-step")
        self.actor_optimizer.zero_grad(set_to_none=True)
        self.dual_optimizer.zero_grad(set_to_none=True)
        loss.backward()
        clock.lap("actor backward")
        self.actor_optimizer.step()
        self.dual_optimizer.step()
        clock.lap("actor adam")
        # .item() on the CPU is a copy, no device sync: cheaper than stacking the statistics first
        stats = {"actor/mean_loss": mean_loss.item(), "actor/std_loss": std_loss.item(),
                 "actor/kl_mean": kl_mean.mean().item(), "actor/kl_std": kl_std.mean().item(),
                 "actor/std": std.mean().item(), "dual/temperature": temperature.item(),
                 "dual/alpha_mean": alpha_mean.mean().item(), "dual/alpha_std": alpha_std.mean().item()}
        clock.lap("actor stats")
        return stats

    @torch.no_grad()
    def update_targets(self) -> None:
        """target <- (1 - c) target + c online, over all parameters of both networks at once."""
        coeff = self.config.target_coeff
        online = [*self.actor.parameters(), *self.critic.parameters()]
        targets = [*self.target_actor.parameters(), *self.target_critic.parameters()]
        torch._foreach_mul_(targets, 1.0 - coeff)
        torch._foreach_add_(targets, online, alpha=coeff)

    # ---- checkpoints

    def state_dict(self) -> dict:
        """Everything a checkpoint keeps; on the CPU whatever the device, so that it loads anywhere."""
        state = {
            "actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
            "target_actor": self.target_actor.state_dict(), "target_critic": self.target_critic.state_dict(),
            "duals": {name: getattr(self, name).detach().clone() for name in self.dual_names},
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "dual_optimizer": self.dual_optimizer.state_dict(),
            "normalizer": self.normalizer.state_dict(),
            "generator": self.generator.get_state(),
        }
        return state if self.on_cpu else _on_cpu(state)

    def load_state_dict(self, state: dict) -> None:
        self.load_learned_state(state)
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.dual_optimizer.load_state_dict(state["dual_optimizer"])
        self.generator.set_state(state["generator"])

    def load_learned_state(self, state: dict) -> None:
        """What training has learned: networks, target networks, duals and observation statistics; not the
        optimizers' moments and learning rates, nor the sampling generator (a warm start keeps its own)."""
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.target_actor.load_state_dict(state["target_actor"])
        self.target_critic.load_state_dict(state["target_critic"])
        with torch.no_grad():
            for name in self.dual_names:
                getattr(self, name).copy_(state["duals"][name])
        self.normalizer.load_state_dict(state["normalizer"])

    dual_names = ("log_temperature", "log_penalty_temperature", "log_alpha_mean", "log_alpha_std")


def _on_cpu(tree):
    """`tree` (dicts, lists, tensors and plain values) with every tensor copied to the CPU."""
    if isinstance(tree, torch.Tensor):
        return tree.detach().cpu()
    if isinstance(tree, dict):
        return {key: _on_cpu(value) for key, value in tree.items()}
    if isinstance(tree, list | tuple):
        return type(tree)(_on_cpu(value) for value in tree)
    return tree
