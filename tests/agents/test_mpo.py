"""MPO loss pieces against their definitions, and the update's behaviour on toy critics."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from torch import nn

from reflexdsl.agents.config import MPOConfig
from reflexdsl.agents.mpo import MPO, action_bound_cost, constraint_losses, e_step, gaussian_kl, positive

torch.set_num_threads(1)


class Bowl(nn.Module):
    """A fixed critic Q(s, a) = -scale * ||a - best||^2, whatever the state."""

    def __init__(self, best, scale):
        super().__init__()
        self.best = torch.tensor(best)
        self.scale = scale

    def forward(self, obs, actions):
        return -self.scale * ((actions - self.best) ** 2).sum(-1)


class Flat(nn.Module):
    def forward(self, obs, actions):
        return torch.zeros(actions.shape[:-1])


def kl_to_uniform(weights):
    n = weights.shape[0]
    return (weights * torch.log(weights * n + 1e-30)).sum(0).mean()


@settings(max_examples=40, deadline=None)
@given(values=arrays(np.float64, st.tuples(st.integers(2, 12), st.integers(1, 5)), elements=st.floats(-50, 50)),
       log_eta=st.floats(-2.0, 3.0), epsilon=st.floats(0.01, 0.5))
def test_temperature_dual_gradient_is_epsilon_minus_the_weights_kl(values, log_eta, epsilon):
    """d/d(eta) of the dual = epsilon - KL(weights || uniform): the dual is minimal where that KL = epsilon."""
    eta = torch.tensor(math.exp(log_eta), dtype=torch.float64, requires_grad=True)
    weights, loss = e_step(torch.tensor(values), eta, epsilon)
    loss.backward()
    assert torch.allclose(weights.sum(0), torch.ones(values.shape[1], dtype=torch.float64))
    expected = epsilon - kl_to_uniform(weights).item()
    assert eta.grad.item() == pytest.approx(expected, rel=1e-6, abs=1e-8)


@pytest.mark.parametrize("spread, direction", [(100.0, +1), (0.0, -1)])
def test_temperature_dual_moves_in_the_right_direction(spread, direction):
    """Widely spread Q values give weights far from uniform (KL > epsilon): the temperature rises;
    equal Q values (KL = 0 < epsilon): it falls. Same parameterisation and optimizer as in MPO."""
    log_temperature = nn.Parameter(torch.tensor([1.0]))
    optimizer = torch.optim.Adam([log_temperature], lr=1e-2)
    values = torch.linspace(-spread, spread, 20)[:, None].repeat(1, 8)
    before = positive(log_temperature).item()
    for _ in range(5):
        _, loss = e_step(values, positive(log_temperature), epsilon=0.1)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert direction * (positive(log_temperature).item() - before) > 0


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-2, 2), min_size=4, max_size=4), st.lists(st.floats(0.05, 3), min_size=4, max_size=4))
def test_gaussian_kl_equals_torchs(means, stds):
    p = torch.distributions.Normal(torch.tensor(means[:2]), torch.tensor(stds[:2]))
    q = torch.distributions.Normal(torch.tensor(means[2:]), torch.tensor(stds[2:]))
    expected = torch.distributions.kl_divergence(p, q)
    assert torch.allclose(gaussian_kl(p.loc, p.scale, q.loc, q.scale), expected, rtol=1e-4, atol=1e-5)


def test_kl_multiplier_grows_while_the_constraint_is_violated_and_shrinks_while_slack():
    alpha_param = nn.Parameter(torch.zeros(2))
    _, dual_loss = constraint_losses(torch.tensor([0.5, 0.0]), positive(alpha_param), epsilon=0.1)
    dual_loss.backward()
    assert alpha_param.grad[0] < 0 < alpha_param.grad[1]  # gradient descent: dim 0 up, dim 1 down


def test_action_bound_cost_is_zero_inside_and_the_distance_outside():
    actions = torch.tensor([[0.5, -1.0], [1.5, 0.0], [2.0, -3.0]])
    assert action_bound_cost(actions).tolist() == pytest.approx([0.0, -0.5, -math.sqrt(1 + 4)])


def test_kl_constraint_holds_on_a_toy_case():
    """A critic that pulls the mean hard towards (0.8, -0.8): after the multipliers settle, each
    update's KL(target || online) of the mean stays near epsilon_mean, per dimension; with the
    multipliers held near zero the same pull moves the policy far beyond it."""
    epsilon_mean = 0.01
    obs = torch.randn(64, 3, generator=torch.Generator().manual_seed(0))

    def run(config):
        agent = MPO(3, 2, config, seed=0)
        agent.target_critic = Bowl([0.8, -0.8], scale=100.0)
        kls = []
        for _ in range(300):
            agent.update_actor(obs)  # target networks kept fixed: every update is measured against them
            with torch.no_grad():
                inputs = agent.actor_input(obs)
                target_mean, target_std = agent.target_actor(inputs)
                mean, _ = agent.actor(inputs)
            kls.append(gaussian_kl(target_mean, target_std, mean, target_std).mean(0).numpy())
        return np.array(kls), agent

    kls, agent = run(MPOConfig(epsilon_mean=epsilon_mean, lr_dual=0.1))
    settled = kls[-100:]
    assert np.all(settled.mean(axis=0) > 0.5 * epsilon_mean) and np.all(settled.mean(axis=0) < 1.5 * epsilon_mean)
    assert np.all(settled.max(axis=0) < 2.5 * epsilon_mean)
    unconstrained, _ = run(MPOConfig(epsilon_mean=epsilon_mean, lr_dual=1e-12, init_log_alpha_mean=-18.0))
    assert np.all(unconstrained[-100:].mean(axis=0) > 5 * epsilon_mean)


def _policy_after_updates(penalize: bool) -> tuple[float, float]:
    config = MPOConfig(action_penalization=penalize, epsilon_mean=0.05, lr_dual=0.05, lr_actor=1e-3)
    agent = MPO(2, 1, config, seed=3)
    with torch.no_grad():  # start the policy near the upper bound with a wide std
        for actor in (agent.actor, agent.target_actor):
            actor.mean_head.weight.zero_()
            actor.mean_head.bias.fill_(math.atanh(0.95))
            actor.std_head.weight.zero_()
            actor.std_head.bias.fill_(0.5)
    agent.critic = agent.target_critic = Flat()
    obs = torch.zeros(128, 2)
    for _ in range(150):
        agent.update_actor(obs)
        agent.update_targets()
    with torch.no_grad():
        mean, std = agent.actor(agent.actor_input(obs))
    return mean.mean().item(), std.mean().item()


def test_action_penalty_pulls_the_mean_back_into_the_bounds():
    """With a critic indifferent to actions, only the penalty prefers samples inside [-1, 1]: it
    moves a mean at 0.95 (std ~1) inwards and less of the policy's mass lies outside the bounds;
    without it the mean stays where it was."""
    (penalized, penalized_std), (free, free_std) = _policy_after_updates(True), _policy_after_updates(False)
    assert abs(free - 0.95) < 0.02
    assert penalized < free - 0.04

    def outside(mean, std):
        normal = torch.distributions.Normal(mean, std)
        return 1 - (normal.cdf(torch.tensor(1.0)) - normal.cdf(torch.tensor(-1.0))).item()

    assert outside(penalized, penalized_std) < outside(free, free_std) - 0.02


def test_critic_loss_uses_the_expected_sarsa_target_over_target_policy_samples():
    """Target y = r + d * E_{a' ~ pi'(s')} Q'(s', a'). With Q'(s', a') = -||a' - b||^2 the expectation is
    -(||mu' - b||^2 + sum sigma'^2) in closed form; many samples reproduce it."""
    config = MPOConfig(critic_target_samples=20_000, lr_critic=0.0)
    agent = MPO(3, 2, config, seed=0)
    best = torch.tensor([0.3, -0.2])
    agent.target_critic = Bowl(best.tolist(), scale=1.0)
    with torch.no_grad():  # the target policy differs from the online one
        agent.target_actor.mean_head.bias.fill_(0.5)
        agent.target_actor.std_head.bias.fill_(-1.0)
    rng = np.random.default_rng(0)
    obs, next_obs = (torch.tensor(rng.normal(size=(16, 3)), dtype=torch.float32) for _ in range(2))
    actions = torch.tensor(rng.normal(size=(16, 2)), dtype=torch.float32)
    rewards = torch.tensor(rng.normal(size=16), dtype=torch.float32)
    discounts = torch.tensor(rng.choice([0.0, 0.99], size=16), dtype=torch.float32)
    with torch.no_grad():
        mean, std = agent.target_actor(agent.actor_input(next_obs))
        expected_next = -(((mean - best) ** 2).sum(-1) + (std**2).sum(-1))
        values = agent.critic(agent.normalizer(obs), actions)
    targets = rewards + discounts * expected_next
    stats = agent.update_critic(obs, actions, rewards, next_obs, discounts)
    assert stats["critic/loss"] == pytest.approx(((values - targets) ** 2).mean().item(), rel=2e-3)


def test_critic_accepts_sampled_actions_and_matches_the_concatenated_input():
    agent = MPO(5, 3, MPOConfig(), seed=1)
    obs = torch.randn(4, 5)
    actions = torch.randn(7, 4, 3)
    batched = agent.critic(obs, actions)
    one_by_one = torch.stack([agent.critic(obs, actions[j]) for j in range(7)])
    first = agent.critic.first
    by_hand = agent.critic.value_head(agent.critic.rest(torch.relu(first(torch.cat([obs, actions[2]], -1)))))
    assert batched.shape == (7, 4)
    assert torch.allclose(batched, one_by_one, atol=1e-6)
    assert torch.allclose(batched[2], by_hand.squeeze(-1), atol=1e-5)


def test_target_networks_follow_by_polyak_averaging():
    agent = MPO(3, 1, MPOConfig(target_coeff=0.25), seed=0)
    with torch.no_grad():
        agent.actor.mean_head.bias.fill_(1.0)
        agent.target_actor.mean_head.bias.fill_(0.0)
    agent.update_targets()
    assert torch.allclose(agent.target_actor.mean_head.bias, torch.tensor(0.25))


def test_a_full_update_on_a_random_batch_reports_finite_statistics():
    agent = MPO(6, 2, MPOConfig(batch_size=16), seed=0)
    rng = np.random.default_rng(0)
    batch = {"obs": rng.normal(size=(16, 6)).astype(np.float32), "next_obs": rng.normal(size=(16, 6)).astype(np.float32),
             "actions": rng.normal(size=(16, 2)).astype(np.float32), "rewards": rng.normal(size=16).astype(np.float32),
             "discounts": np.full(16, 0.99, np.float32)}
    stats = agent.update(batch)
    assert {"critic/loss", "actor/kl_mean", "dual/temperature"} <= set(stats)
    assert all(math.isfinite(v) for v in stats.values())


def test_state_round_trip_reproduces_weights_and_sampling():
    config = MPOConfig(batch_size=8)
    agent = MPO(4, 2, config, seed=0)
    rng = np.random.default_rng(0)
    batch = {"obs": rng.normal(size=(8, 4)).astype(np.float32), "next_obs": rng.normal(size=(8, 4)).astype(np.float32),
             "actions": rng.normal(size=(8, 2)).astype(np.float32), "rewards": rng.normal(size=8).astype(np.float32),
             "discounts": np.full(8, 0.99, np.float32)}
    agent.normalizer.record(batch["obs"])
    agent.normalizer.commit()
    for _ in range(3):
        agent.update(batch)
    copy = MPO(4, 2, config, seed=99)
    copy.load_state_dict(agent.state_dict())
    for a, b in zip(agent.actor.parameters(), copy.actor.parameters(), strict=True):
        assert torch.equal(a, b)
    assert np.array_equal(agent.act(batch["obs"]), copy.act(batch["obs"]))  # same sampling RNG state
    assert agent.update(batch) == copy.update(batch)  # and the same next update


def test_residual_mode_starts_exactly_at_the_nominal_controller_and_still_learns():
    """Residual mode zeroes the mean head: the untrained deterministic action is a = 0 for every state
    (p = p0 exactly), the exploration std is 0.3, and one actor update moves the mean off zero."""
    from reflexdsl.agents.config import HyperParameters

    config = HyperParameters.for_mode("residual").mpo
    agent = MPO(121, 4, config, seed=3)
    obs = np.random.default_rng(0).normal(size=(64, 121)).astype(np.float32) * 5
    assert np.array_equal(agent.act(obs, deterministic=True), np.zeros((64, 4), np.float32))
    _, std = agent.actor(agent.actor_input(torch.from_numpy(obs)))
    assert torch.allclose(std, torch.full_like(std, 0.3), atol=0.02)
    batch = {"obs": obs, "next_obs": obs, "actions": np.full((64, 4), 0.5, np.float32),
             "rewards": np.ones(64, np.float32), "discounts": np.full(64, 0.99, np.float32)}
    agent.update(batch)
    assert np.abs(agent.act(obs, deterministic=True)).max() > 0
