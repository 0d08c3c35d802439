"""The MPO update as first written, kept as the oracle of the fast one in agents/mpo.py.

`reference_update(agent, batch)` does what `agent.update(batch)` does, on the agent's own parameters,
optimizers and sampling generator, as it was first written: the observations normalized once per use, a
torch Normal distribution (with its argument checks) per likelihood, new tensors for every intermediate of
the first critic layer and the normalizer, Python loops for the dual clamps and the Polyak step. The
networks' forwards are written out here too (not borrowed from agents/networks.py), so that a change to a
fast forward cannot change the oracle with it; they keep the first version's in-place ReLUs, so the oracle
also times like it. tests/agents/test_mpo_reference.py checks that K updates of both leave bit-identical
states (`identical_states`) and statistics; `reflexdsl bench train --breakdown` times both side by side.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from .mpo import MPO, action_bound_cost, constraint_losses, e_step, gaussian_kl, positive


def reference_update(agent: MPO, batch: dict[str, np.ndarray], actor: bool = True) -> dict[str, float]:
    obs = torch.from_numpy(batch["obs"])
    next_obs = torch.from_numpy(batch["next_obs"])
    stats = _critic_step(agent, obs, torch.from_numpy(batch["actions"]), torch.from_numpy(batch["rewards"]),
                         next_obs, torch.from_numpy(batch["discounts"]))
    if actor:
        stats.update(_actor_step(agent, obs))
    _polyak(agent)
    return stats


def _normalize(agent: MPO, obs: torch.Tensor) -> torch.Tensor:
    normalizer = agent.normalizer
    return ((obs - normalizer._mean_t) / normalizer._std_t).clamp(-normalizer.clip, normalizer.clip)


def _actor_forward(actor, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    hidden = obs
    for layer in actor.torso:
        if isinstance(layer, nn.Linear):
            hidden = torch.relu_(layer(hidden))
    mean = torch.tanh(actor.mean_head(hidden))
    std = nn.functional.softplus(actor.std_head(hidden)).clamp(actor.min_std, actor.max_std)
    return mean, std


def _critic_forward(critic, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """Linear([s, a]) as W_s s + b + W_a a, the W_s s half once per state (as the fast forward was first written)."""
    weight_obs = critic.first.weight[:, : critic.obs_dim]
    weight_act = critic.first.weight[:, critic.obs_dim:]
    pre = nn.functional.linear(obs, weight_obs, critic.first.bias) + nn.functional.linear(actions, weight_act)
    hidden = torch.relu_(pre)
    for layer in critic.rest:
        if isinstance(layer, nn.Linear):
            hidden = torch.relu_(layer(hidden))
    return critic.value_head(hidden).squeeze(-1)


def _sample(agent: MPO, mean: torch.Tensor, std: torch.Tensor, count: int) -> torch.Tensor:
    noise = torch.randn((count, *mean.shape), generator=agent.generator)
    return mean + std * noise


def _weighted_log_likelihood(weights, actions, mean, std):
    log_prob = torch.distributions.Normal(mean, std).log_prob(actions).sum(dim=-1)
    return -(weights * log_prob).sum(dim=0).mean()


def _critic_step(agent: MPO, obs, actions, rewards, next_obs, discounts) -> dict[str, float]:
    config = agent.config
    with torch.no_grad():
        next_norm = _normalize(agent, next_obs)
        mean, std = _actor_forward(agent.target_actor, next_norm if config.normalize_actor else next_obs)
        next_actions = _sample(agent, mean, std, config.critic_target_samples)
        next_values = _critic_forward(agent.target_critic, next_norm, next_actions).mean(dim=0)
        targets = rewards + discounts * next_values
    values = _critic_forward(agent.critic, _normalize(agent, obs), actions)
    loss = nn.functional.mse_loss(values, targets)
    agent.critic_optimizer.zero_grad(set_to_none=True)
    loss.backward()
    agent.critic_optimizer.step()
    return {"critic/loss": loss.item(), "critic/q": values.mean().item()}


def _actor_step(agent: MPO, obs: torch.Tensor) -> dict[str, float]:
    config = agent.config
    with torch.no_grad():
        for dual in agent.duals():
            dual.clamp_(min=config.min_log_dual)
        obs_norm = _normalize(agent, obs)
        actor_in = obs_norm if config.normalize_actor else obs
        target_mean, target_std = _actor_forward(agent.target_actor, actor_in)
        actions = _sample(agent, target_mean, target_std, config.action_samples)  # (N, B, A)
        values = _critic_forward(agent.target_critic, obs_norm, actions)  # (N, B)

    temperature = positive(agent.log_temperature)
    weights, temperature_loss = e_step(values, temperature, config.epsilon)
    dual_loss = temperature_loss
    if config.action_penalization:
        penalty_temperature = positive(agent.log_penalty_temperature)
        penalty_weights, penalty_loss = e_step(action_bound_cost(actions), penalty_temperature,
                                               config.epsilon_penalty)
        weights = weights + penalty_weights
        dual_loss = dual_loss + penalty_loss

    mean, std = _actor_forward(agent.actor, actor_in)
    mean_loss = _weighted_log_likelihood(weights, actions, mean, target_std)
    std_loss = _weighted_log_likelihood(weights, actions, target_mean, std)
    kl_mean = gaussian_kl(target_mean, target_std, mean, target_std).mean(dim=0)
    kl_std = gaussian_kl(target_mean, target_std, target_mean, std).mean(dim=0)
    alpha_mean = positive(agent.log_alpha_mean)
    alpha_std = positive(agent.log_alpha_std)
    mean_penalty, alpha_mean_loss = constraint_losses(kl_mean, alpha_mean, config.epsilon_mean)
    std_penalty, alpha_std_loss = constraint_losses(kl_std, alpha_std, config.epsilon_std)

    loss = mean_loss + std_loss + mean_penalty + std_penalty + dual_loss + alpha_mean_loss + alpha_std_loss
    agent.actor_optimizer.zero_grad(set_to_none=True)
    agent.dual_optimizer.zero_grad(set_to_none=True)
    loss.backward()
    agent.actor_optimizer.step()
    agent.dual_optimizer.step()
    return {"actor/mean_loss": mean_loss.item(), "actor/std_loss": std_loss.item(),
            "actor/kl_mean": kl_mean.mean().item(), "actor/kl_std": kl_std.mean().item(),
            "actor/std": std.mean().item(), "dual/temperature": temperature.item(),
            "dual/alpha_mean": alpha_mean.mean().item(), "dual/alpha_std": alpha_std.mean().item()}


@torch.no_grad()
def _polyak(agent: MPO) -> None:
    coeff = agent.config.target_coeff
    for online, target in ((agent.actor, agent.target_actor), (agent.critic, agent.target_critic)):
        for param, target_param in zip(online.parameters(), target.parameters(), strict=True):
            target_param.mul_(1.0 - coeff).add_(param, alpha=coeff)



def identical_states(a, b) -> bool:
    """Whether two nested state dicts (MPO.state_dict()) are equal bit for bit: tensors and arrays by dtype, shape
    and bytes, everything else by ==."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(identical_states(a[key], b[key]) for key in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(identical_states(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, torch.Tensor):
        a, b = a.detach().numpy(), b.detach().numpy()
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    return a == b
