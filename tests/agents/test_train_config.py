"""`reflexdsl train --config FILE`: a recorded run's config.json is a recipe. The shipped policy's round-trips,
flags override the file, and a bad file is a message and an exit code, never a traceback."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from reflexdsl.agents.config import RETIRED_MPO_OPTIONS
from reflexdsl.cli import main

REFLEXDSL = str(Path(sys.executable).with_name("reflexdsl"))
# a small Pendulum recipe, written as a user would: only the values that differ from the defaults
PENDULUM = {"env": {"mode": "gym", "env_id": "Pendulum-v1"},
            "hyperparameters": {"mpo": {"hidden_sizes": [32, 32], "batch_size": 32, "steps_before_batches": 100,
                                        "steps_between_batches": 50, "batch_iterations": 2}},
            "options": {"steps": 200, "seed": 3, "eval_every": 0, "tensorboard": False}}


def recipe(tmp_path: Path, data, name: str = "recipe.json") -> str:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return str(path)


def test_the_shipped_config_round_trips(repo_root, tmp_path, capsys):
    """The shipped policy's stage 2 from its config.json, a few hundred steps: the run records the file's
    settings, but for the flags given (and the retired options, which it no longer names)."""
    shipped = repo_root / "policies" / "residual_h0918_rs2_speed1.2_plain"
    config = json.loads((shipped / "config.json").read_text())
    stage1 = str(shipped / "stage1.ckpt")
    out = tmp_path / "again"
    assert main(["train", "--config", str(shipped / "config.json"), "--steps", "300", "--init-from", stage1,
                 "--eval-every", "0", "--no-tensorboard", "--out", str(out)], ) == 0
    assert "starting from" in capsys.readouterr().out
    recorded = json.loads((out / "config.json").read_text())
    expected = json.loads(json.dumps(config))
    for name in RETIRED_MPO_OPTIONS:
        expected["hyperparameters"]["mpo"].pop(name, None)
    # device: every run records its learner's (issue 27); the shipped run predates the option and ran on the cpu
    expected["options"].update(steps=300, init_from=stage1, eval_every=0, tensorboard=False, device="cpu")
    assert recorded["env"] == expected["env"]
    assert recorded["hyperparameters"] == expected["hyperparameters"]
    assert recorded["options"] == expected["options"]


def test_a_recorded_config_runs_again_the_same_and_flags_override_it(tmp_path):
    """A run's own config.json and its seed give the same run; a flag wins over the file, --set and --env-kwarg
    add to it."""
    first, again, other = tmp_path / "first", tmp_path / "again", tmp_path / "other"
    assert main(["train", "--config", recipe(tmp_path, PENDULUM), "--out", str(first)]) == 0
    assert main(["train", "--config", str(first / "config.json"), "--out", str(again)]) == 0
    a, b = (json.loads((run / "config.json").read_text()) for run in (first, again))
    assert a["env"] == b["env"] and a["hyperparameters"] == b["hyperparameters"] and a["options"] == b["options"]
    assert a["options"]["seed"] == 3 and a["hyperparameters"]["mpo"]["batch_size"] == 32
    assert (first / "summary.json").is_file() and (again / "summary.json").is_file()
    assert main(["train", "--config", str(first / "config.json"), "--seed", "4", "--steps", "150",
                 "--set", "mpo.batch_size=16", "--env-kwarg", "g=9.0", "--out", str(other)]) == 0
    c = json.loads((other / "config.json").read_text())
    assert c["options"]["seed"] == 4 and c["options"]["steps"] == 150 and c["options"]["eval_every"] == 0
    assert c["hyperparameters"]["mpo"]["batch_size"] == 16 and c["hyperparameters"]["mpo"]["hidden_sizes"] == [32, 32]
    assert c["env"]["env_kwargs"] == {"g": 9.0}


@pytest.mark.parametrize(("data", "messages"), [
    ({"optionz": {}}, ["unknown key optionz", "did you mean options?"]),
    ({"options": {"stepz": 10}}, ["unknown key options.stepz", "did you mean options.steps?"]),
    ({"hyperparameters": {"mpo": {"batchsize": 3}}}, ["unknown key hyperparameters.mpo.batchsize"]),
    ({"hyperparameters": {"ppo": {}}}, ["unknown key hyperparameters.ppo"]),
    ({"options": {"steps": "many"}}, ["options.steps must be a whole number, got 'many'"]),
    ({"options": {"steps": 2.5}}, ["options.steps must be a whole number, got 2.5"]),
    ({"options": {"save_replay": 1}}, ["options.save_replay must be true or false, got 1"]),
    ({"hyperparameters": {"mpo": {"hidden_sizes": 256}}}, ["hyperparameters.mpo.hidden_sizes must be a list"]),
    ({"hyperparameters": {"mpo": {"hidden_sizes": [256, "wide"]}}}, ["hidden_sizes[1] must be a whole number"]),
    ({"hyperparameters": {"mpo": {"lr_actor": True}}}, ["hyperparameters.mpo.lr_actor must be a number"]),
    ({"hyperparameters": {"mpo": {"exploration_correlation": 0.5}}}, ["an option this version no longer has"]),
    ({"env": {"mode": "walk"}}, ["env.mode must be one of residual, direct, dep, gym, got 'walk'"]),
    ({"env": {"env_kwargs": [1]}}, ["env.env_kwargs must be a JSON object"]),
    ({"options": {"schedule": "sometimes"}}, ["options.schedule must be one of"]),
    ({"options": []}, ["options must be a JSON object"]),
    ([1, 2], ["a training config is a JSON object"]),
    ("{not json", ["not JSON"]),
])
def test_a_bad_config_is_a_message(tmp_path, fails, data, messages):
    path = recipe(tmp_path, data)
    fails(["train", "--config", path, "--out", str(tmp_path / "run")], 1, f"--config {path}: ", *messages)
    assert not (tmp_path / "run").exists()


def test_config_misuse(tmp_path, fails):
    fails(["train", "--config", str(tmp_path / "nope.json"), "--out", str(tmp_path / "run")], 1,
          "nope.json: no such training config")
    no_steps = recipe(tmp_path, {"env": {"mode": "gym", "env_id": "Pendulum-v1"}})
    fails(["train", "--config", no_steps, "--out", str(tmp_path / "run")], 2, "--steps is required")
    fails(["train", "--env-id", "Pendulum-v1", "--out", str(tmp_path / "run")], 2, "--steps is required")
    fails(["train", "--config", recipe(tmp_path, PENDULUM), "--resume", "--out", str(tmp_path / "run")], 2,
          "--config starts a new run")
    # a file's value is the file's mistake (exit 1, the file and key named), not --set's (issue 28)
    fails(["train", "--config", recipe(tmp_path, {"hyperparameters": {"mpo": {"batch_size": 0}}}),
           "--env-id", "Pendulum-v1", "--steps", "10", "--out", str(tmp_path / "run")], 1,
          "recipe.json: hyperparameters.mpo.batch_size must be positive")


def test_train_config_end_to_end(tmp_path):
    """The installed command, as a user runs it: exit code 0 and a run folder; a bad file, exit 1 and one line."""
    path = recipe(tmp_path, PENDULUM)
    done = subprocess.run([REFLEXDSL, "train", "--config", path, "--out", str(tmp_path / "run")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "trained to step 200" in done.stdout and (tmp_path / "run" / "checkpoints").is_dir()
    bad = recipe(tmp_path, {"options": {"steps": "many"}}, "bad.json")
    done = subprocess.run([REFLEXDSL, "train", "--config", bad, "--out", str(tmp_path / "bad")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 1 and "options.steps must be a whole number" in done.stderr
    assert "Traceback" not in done.stderr
