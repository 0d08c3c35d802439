"""Evaluation on the walker's vector env: the policy's batched actions equal its one-observation actions bit for
bit, and `run_batched_episodes` gives, episode for episode, what `run_episode` gives on the single env (more
episodes than envs, so envs are refilled; two actors; an episode that falls early; settings per episode)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode

from reflexdsl.agents import load_policy
from reflexdsl.agents.comparison import compare_with_nominal
from reflexdsl.agents.evaluation import EpisodeJob, run_batched_episodes, run_episode, walk_outcome
from reflexdsl.envs import make, make_vector
from reflexdsl.envs.walker import Push

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "policies" / "residual_h0918_rs2_speed1.2"
PARAMS = REPO / "topologies" / "h0918_rs2.speed1.2.params.json"
FALLS = REPO / "topologies" / "h0918_rs2.hyfydy.params.json"  # falls after about 2 s


@pytest.fixture(scope="module")
def policy():
    return load_policy(SHIPPED)


def test_a_batched_forward_is_not_the_one_row_forward(policy):
    """Why act_rows exists: torch's (n, k) @ (k, m) rounds unlike n (1, k) @ (k, m) products (MKL), in the last
    bits of nearly every row; act_rows does not."""
    obs = np.random.default_rng(0).normal(size=(16, policy.obs_dim))
    rows = np.stack([policy.act(o) for o in obs])
    assert not np.array_equal(policy.act(obs), rows)  # if this ever holds, act itself would do
    assert np.abs(policy.act(obs) - rows).max() < 1e-6


@pytest.mark.parametrize("n", [1, 2, 3, 7, 16, 20, 33, 64])
def test_act_rows_equals_act_row_by_row(policy, n):
    rng = np.random.default_rng(n)
    for scale in (0.1, 1.0, 10.0):
        obs = rng.normal(size=(n, policy.obs_dim)) * scale
        assert np.array_equal(policy.act_rows(obs), np.stack([policy.act(o) for o in obs]))
    assert policy.batched_rows


def test_act_rows_falls_back_to_rows_when_a_batched_row_differs(monkeypatch):
    policy = load_policy(SHIPPED)
    real = policy._one_row_products
    monkeypatch.setattr(policy, "_one_row_products", lambda obs: real(obs) + 1e-7)
    obs = np.random.default_rng(1).normal(size=(5, policy.obs_dim))
    exact = np.stack([policy.act(o) for o in obs])
    assert np.array_equal(policy.act_rows(obs), exact) and not policy.batched_rows
    assert np.array_equal(policy.act_rows(obs), exact)  # row by row from then on
    with pytest.raises(ValueError, match=r"expected observations of shape \(n, 121\), got \(121,\)"):
        policy.act_rows(obs[0])


def test_act_rows_of_an_actor_with_other_layers_acts_row_by_row(policy):
    from copy import deepcopy

    other = deepcopy(policy)
    other.actor.torso[1] = torch.nn.Tanh()
    obs = np.random.default_rng(2).normal(size=(4, policy.obs_dim))
    assert np.array_equal(other.act_rows(obs), np.stack([other.act(o) for o in obs])) and not other.batched_rows


def test_batched_episodes_are_the_single_envs(policy):
    """Seven episodes on three envs: two actors (the policy, a = 0), one episode with settings that fall early,
    one pushed; each result equals run_episode's on a single env built with that episode's settings."""
    settings = {"params": str(PARAMS), "target_speed": 1.2, "duration_s": 2.0, "position_noise": 0.01,
                "velocity_noise": 0.05, "random_swap": True}
    venv = make_vector("residual", 3, autoreset_mode=AutoresetMode.DISABLED, **settings)
    falls = {**settings, "params": str(FALLS), "duration_s": 3.0}
    pushed = {**settings, "pushes": [Push(150.0, 0.5, 0.1)], "weakness": {"soleus_r": 0.8}}
    jobs = [EpisodeJob(0, policy.act_rows), EpisodeJob(1, None), EpisodeJob(2, policy.act_rows, falls),
            EpisodeJob(3, None, pushed), EpisodeJob(4, policy.act_rows, settings), EpisodeJob(5, None, settings),
            EpisodeJob(6, policy.act_rows, pushed)]
    ended = []
    runs = run_batched_episodes(venv, jobs, on_end=lambda j, e, run: ended.append(j))
    assert sorted(ended) == list(range(7))
    for job, run in zip(jobs, runs, strict=True):
        env = make("residual", **(job.settings or settings))
        act = policy.act if job.actor is not None else (lambda obs: np.zeros(4))
        alone = run_episode(env, act, job.seed)
        assert run["survived_s"] == env.walker.time and run["wall_s"] > 0
        for key in ("return", "length", "fell", "speed", "terms", "info"):
            assert run[key] == alone[key], (job.seed, key)
        assert run["reset_info"].keys() == alone["reset_info"].keys()
        assert walk_outcome(env, alone)["distance"] == run["info"]["distance"] - run["reset_info"]["distance"]
    assert runs[2]["fell"] and runs[2]["info"]["stop_reason"].startswith("fell")
    assert not runs[0]["fell"] and runs[0]["length"] == 80


def test_compare_with_nominal_on_the_vector_env_is_the_single_envs(policy):
    kwargs = {"params": str(PARAMS), "duration_s": 1.0, "position_noise": 0.01, "velocity_noise": 0.05}
    seeds = range(3, 6)
    single = compare_with_nominal(policy, make("residual", **kwargs), seeds, 1.2)
    batched = compare_with_nominal(policy, make_vector("residual", 4, autoreset_mode=AutoresetMode.DISABLED,
                                                       **kwargs), seeds, 1.2)
    assert batched == single


def test_batched_episodes_need_a_vector_env_that_waits():
    with pytest.raises(ValueError, match="autoreset_mode DISABLED"):
        run_batched_episodes(make_vector("reflex", 2, params=str(PARAMS)), [EpisodeJob(0)])
