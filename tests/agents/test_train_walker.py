"""`reflexdsl train` on the walker: residual, direct (E2E-RL) and dep (DEP-RL) modes, short runs
through the CLI, and the trained policy driving `reflexdsl walk --policy`."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from reflexdsl.agents import load_policy
from reflexdsl.agents.checkpoint import list_checkpoints, load_checkpoint
from reflexdsl.cli import main

REPO = Path(__file__).resolve().parents[2]
TOPOLOGY = str(REPO / "topologies" / "h0918_rs2.reflex")
PARAMS = str(REPO / "topologies" / "h0918_rs2.hyfydy.params.json")  # walks ~2 s, then falls: short episodes
QUICK = ["--topology", TOPOLOGY, "--params", PARAMS, "--eval-episodes", "1", "--no-tensorboard",
         "--set", "mpo.hidden_sizes=32,32", "--set", "mpo.batch_size=32", "--set", "mpo.steps_before_batches=100",
         "--set", "mpo.steps_between_batches=100", "--set", "mpo.batch_iterations=2", "--set", "mpo.replay_size=5000"]


def rows(path):
    with Path(path).open(newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.mark.parametrize("mode, act_dim", [("residual", 4), ("direct", 18)])
def test_walker_modes_train_evaluate_and_load(tmp_path, mode, act_dim):
    out = tmp_path / mode
    assert main(["train", "--mode", mode, *QUICK, "--steps", "240", "--envs", "2", "--vector", "sync",
                 "--eval-every", "120", "--out", str(out)]) == 0
    evals = rows(out / "eval.csv")
    assert [r["step"] for r in evals] == ["0", "120", "240"]
    last = evals[-1]
    assert float(last["survival_s"]) == pytest.approx(float(last["length"]) * 0.025)
    assert 0 < float(last["speed"]) < 3 and "reward/speed" in last  # the env's own reward terms
    policy = load_policy(out)
    assert policy.mode == mode and policy.act_dim == act_dim and policy.obs_dim == 121
    assert policy.config["topology"] == TOPOLOGY and policy.config["params"] == PARAMS
    assert policy.config["speed"] == 1.2
    actions = policy.act(np.zeros((3, 121)))
    low, high = (-1.0, 1.0) if mode == "residual" else (0.0, 1.0)
    assert actions.shape == (3, act_dim) and np.all((actions >= low) & (actions <= high))


def test_dep_mode_prefills_with_dep_then_mixes(tmp_path):
    out = tmp_path / "dep"
    assert main(["train", "--mode", "dep", *QUICK, "--set", "dep.steps_dep_only=120",
                 "--set", "dep.intervention_proba=0.2", "--steps", "400", "--envs", "2", "--vector", "async", "--schedule", "rounds",
                 "--eval-every", "0", "--log-every", "200", "--save-replay", "--out", str(out)]) == 0
    payload = load_checkpoint(list_checkpoints(out)[-1][1])
    actions = payload["replay"]["actions"]
    # DEP's output is nearly bang-bang (stored as is, not clipped); the policy's Gaussian samples are not
    dep_rows = np.mean(np.abs(actions) > 0.99, axis=1) > 0.6
    assert dep_rows[40:120].mean() > 0.9  # the pre-fill is DEP's, once it has a few steps of history
    assert 0.05 < dep_rows[140:].mean() < 0.9  # then the policy acts, with DEP interventions
    assert payload["dep"]["count"] > 100 and np.any(payload["dep"]["controller"] != 0)
    train = rows(out / "train.csv")
    assert 0.6 <= float(train[0]["dep_share"]) < 1.0  # first 200 steps: 120 of pre-fill, then mixing
    assert load_policy(out).mode == "dep"


def test_walk_runs_a_trained_policy(tmp_path, capsys):
    out = tmp_path / "residual"
    assert main(["train", "--mode", "residual", *QUICK, "--steps", "120", "--eval-every", "0", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["walk", TOPOLOGY, "--params", PARAMS, "--duration", "0.5", "--policy", str(out)]) == 0
    assert "residual" in capsys.readouterr().out


@pytest.mark.parametrize("mode", ["residual", "direct"])
def test_batch_vectorization_trains_exactly_as_sync(tmp_path, mode):
    """`--vector batch` (one BatchWalker for the K envs) is an engine change only: with the same seed the run's
    replay and weights equal the sync run's bit for bit (the walker falls every ~2 s here, so the envs end and
    restart at different steps)."""
    payloads = {}
    for vector in ("sync", "batch"):
        out = tmp_path / vector
        assert main(["train", "--mode", mode, *QUICK, "--steps", "400", "--envs", "3", "--vector", vector,
                     "--schedule", "rounds", "--eval-every", "0", "--save-replay", "--out", str(out)]) == 0
        payloads[vector] = load_checkpoint(list_checkpoints(out)[-1][1])
        assert json.loads((out / "config.json").read_text())["options"]["vectorization"] == vector
    sync, batch = payloads["sync"], payloads["batch"]
    for key in ("obs", "actions", "rewards", "next_obs", "discounts"):
        assert np.array_equal(sync["replay"][key], batch["replay"][key]), key
    for name, value in sync["agent"]["actor"].items():
        assert np.array_equal(value.numpy(), batch["agent"]["actor"][name].numpy()), name


def test_batch_vectorization_is_refused_for_a_gym_env(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--env-id", "Pendulum-v1", "--steps", "10", "--vector", "batch", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--vector batch is for the walker" in err and "Traceback" not in err
    assert not out.exists()
