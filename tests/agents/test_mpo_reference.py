"""The fast MPO update (agents/mpo.py) against the update as first written (agents/mpo_reference.py): from one
seed and one replay, K updates of each leave bit-identical networks, targets, duals, optimizer moments,
sampling generators and statistics. Not approximately: every change to the fast path so far keeps each
float operation and its order, so any difference is a bug."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from reflexdsl.agents.config import HyperParameters, MPOConfig
from reflexdsl.agents.mpo import MPO, PhaseClock
from reflexdsl.agents.mpo_reference import identical_states, reference_update
from reflexdsl.agents.replay import ReplayBuffer

torch.set_num_threads(1)

RESIDUAL = HyperParameters.for_mode("residual").mpo  # the walker's reference sizes: B 256, N 20, 2 x 256
SMALL = MPOConfig(batch_size=32, hidden_sizes=(48, 32), action_samples=7, critic_target_samples=5)


def _replay(obs_dim: int, act_dim: int, seed: int, size: int = 2000) -> ReplayBuffer:
    """Random transitions, some terminal, with actions partly outside [-1, 1] (the action penalty acts)."""
    rng = np.random.default_rng(seed)
    replay = ReplayBuffer(size, obs_dim, act_dim, n_envs=size)
    replay.store((3 * rng.normal(size=(size, obs_dim))).astype(np.float32),
                 (1.5 * rng.normal(size=(size, act_dim))).astype(np.float32),
                 rng.normal(size=size).astype(np.float32),
                 (3 * rng.normal(size=(size, obs_dim))).astype(np.float32),
                 rng.random(size) < 0.1, np.zeros(size, bool))
    return replay


def _agents_after_updates(config: MPOConfig, obs_dim: int, act_dim: int, critic_only: int, full: int,
                          seed: int = 0):
    replay = _replay(obs_dim, act_dim, seed)
    runs = []
    for update in (None, reference_update):
        agent = MPO(obs_dim, act_dim, config, seed=seed)
        agent.normalizer.record(replay.obs[: len(replay)])
        agent.normalizer.commit()
        rng = np.random.default_rng(seed + 1)
        stats = []
        for index in range(critic_only + full):
            batch = replay.sample(config.batch_size, rng)
            actor = index >= critic_only
            stats.append(agent.update(batch, actor=actor) if update is None else update(agent, batch, actor=actor))
        runs.append((agent, stats))
    return runs


@pytest.mark.promise("same-machine")
@pytest.mark.parametrize("config, obs_dim, act_dim", [
    pytest.param(RESIDUAL, 121, 4, id="residual-walker-sizes"),
    pytest.param(SMALL, 9, 3, id="small"),
    pytest.param(dataclasses.replace(SMALL, action_penalization=False, normalize_actor=False,
                                     hidden_sizes=(16, 24, 8)), 5, 2, id="no-penalty-raw-actor-3-layers"),
    pytest.param(dataclasses.replace(SMALL, min_log_dual=0.5, init_log_temperature=-1.0), 6, 1,
                 id="dual-floor-binds"),
])
def test_fast_update_is_bit_identical_to_the_reference(config, obs_dim, act_dim):
    (fast, fast_stats), (reference, reference_stats) = _agents_after_updates(config, obs_dim, act_dim,
                                                                             critic_only=2, full=4)
    assert fast_stats == reference_stats
    assert identical_states(fast.state_dict(), reference.state_dict())
    # and the states did move: the comparison is not between two untouched agents
    assert not identical_states(fast.state_dict()["actor"], MPO(obs_dim, act_dim, config, seed=0).state_dict()["actor"])


def test_identical_states_sees_a_one_ulp_difference():
    agent = MPO(4, 2, SMALL, seed=0)
    state = agent.state_dict()
    nudged = agent.state_dict()
    nudged["critic"] = {key: value.clone() for key, value in nudged["critic"].items()}
    weight = nudged["critic"]["first.weight"]
    weight[0, 0] = torch.nextafter(weight[0, 0], torch.tensor(np.inf))
    assert identical_states(state, agent.state_dict())
    assert not identical_states(state, nudged)


def test_phase_clock_times_every_phase_of_an_update():
    replay = _replay(5, 2, seed=0)
    agent = MPO(5, 2, SMALL, seed=0)
    agent.clock = clock = PhaseClock()
    agent.update(replay.sample(SMALL.batch_size, np.random.default_rng(0)))
    assert list(clock.seconds) == ["critic target", "critic forward", "critic backward", "critic adam",
                                   "critic stats", "actor target", "e-step", "m-step", "actor backward",
                                   "actor adam", "actor stats", "polyak"]
    assert all(seconds >= 0 for seconds in clock.seconds.values())
