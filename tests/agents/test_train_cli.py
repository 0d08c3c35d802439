"""`reflexdsl train` end to end: the options a user will get wrong, resume, interruption, learning."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from reflexdsl.agents.checkpoint import list_checkpoints, load_checkpoint
from reflexdsl.cli import main

REPO = Path(__file__).resolve().parents[2]
TOPOLOGY = str(REPO / "topologies" / "h0918_rs2.reflex")
REFLEXDSL = str(Path(sys.executable).with_name("reflexdsl"))
# a small schedule that exercises every piece (updates, eval, checkpoints) in a few seconds
QUICK = ["--env-id", "Pendulum-v1", "--eval-episodes", "1", "--no-tensorboard",
         "--set", "mpo.hidden_sizes=32,32", "--set", "mpo.batch_size=32", "--set", "mpo.steps_before_batches=100",
         "--set", "mpo.steps_between_batches=50", "--set", "mpo.batch_iterations=2"]


def rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.mark.parametrize("argv, code, messages", [
    (["--env-id", "Pendulum-v1", "--steps", "-5"], 2, ["--steps", "must be a positive whole number"]),
    (["--env-id", "Pendulum-v1", "--steps", "lots"], 2, ["expected a whole number"]),
    (["--mode", "walk", "--steps", "10"], 2, ["invalid choice: 'walk'"]),
    (["--steps", "10"], 2, ["choose what to train"]),
    (["--mode", "residual", "--env-id", "Pendulum-v1", "--steps", "10"], 2, ["not allowed with argument"]),
    (["--mode", "residual", "--topology", "nope.reflex", "--steps", "10"], 2, ["topology file not found: nope.reflex"]),
    (["--mode", "direct", "--topology", TOPOLOGY, "--params", "nope.json", "--steps", "10"], 2,
     ["parameter file not found: nope.json"]),
    (["--mode", "residual", "--topology", TOPOLOGY, "--speed", "-1", "--steps", "10"], 2, ["--speed must be a positive speed in m/s, got -1.0"]),
    (["--env-id", "NoSuchEnv-v0", "--steps", "10"], 2, ["--env-id NoSuchEnv-v0", "hint: e.g. Pendulum-v1"]),
    (["--env-id", "CartPole-v1", "--steps", "10"], 2, ["CartPole-v1", "Box (continuous) action space"]),
    (["--env-id", "Pendulum-v1", "--topology", TOPOLOGY, "--steps", "10"], 2, ["--topology is a walker option"]),
    (["--env-id", "Pendulum-v1", "--steps", "10", "--set", "batch_size=5"], 2, ["expected SECTION.NAME=VALUE"]),
    (["--env-id", "Pendulum-v1", "--steps", "10", "--set", "mpo.batchsize=5"], 2, ["unknown hyperparameter"]),
    (["--env-id", "Pendulum-v1", "--steps", "10", "--set", "mpo.batch_size=big"], 2, ["expected a value like 100"]),
    (["--env-id", "Pendulum-v1", "--steps", "10", "--set", "mpo.batch_size=0"], 2, ["mpo.batch_size must be positive"]),
    (["--env-id", "Pendulum-v1", "--steps", "10", "--envs", "0"], 2, ["--envs", "must be a positive whole number"]),
    (["--env-id", "Pendulum-v1", "--steps", "10", "--env-kwarg", "gravity=9"], 2,
     ["unexpected keyword argument 'gravity'", "hint: check the --env-kwarg values"]),
    (["--env-id", "Pendulum-v1", "--steps", "10", "--env-kwarg", "g"], 2, ["expected NAME=VALUE"]),
    (["--mode", "residual", "--topology", TOPOLOGY, "--env-kwarg", "position_noise=\"x\"", "--steps", "10"], 2,
     ["walker residual", "hint: check the --env-kwarg values"]),
])
def test_bad_options(tmp_path, capsys, argv, code, messages, fails):
    fails(["train", *argv, "--out", str(tmp_path / "run")], code, *messages)
    assert not (tmp_path / "run").exists()  # nothing written for a refused command


def test_env_kwargs_reach_the_env_and_the_policy(tmp_path):
    out = tmp_path / "run"
    assert main(["train", *QUICK, "--env-kwarg", "g=9.0", "--steps", "200", "--eval-every", "0", "--out", str(out)]) == 0
    from reflexdsl.agents import load_policy

    assert load_policy(out).config["env_kwargs"] == {"g": 9.0}


def test_speed_message(tmp_path, capsys, fails):
    fails(["train", "--mode", "residual", "--topology", TOPOLOGY, "--speed", "0", "--steps", "10",
                   "--out", str(tmp_path / "r")], 2, "--speed must be a positive speed in m/s, got 0.0")


def test_existing_run_folder_needs_resume(tmp_path, capsys, fails):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "notes.txt").write_text("mine")
    fails(["train", "--env-id", "Pendulum-v1", "--steps", "10", "--out", str(tmp_path / "run")], 2,
          "already exists and is not empty", "hint: add --resume")


def test_resume_without_a_run_or_a_checkpoint(tmp_path, capsys, fails):
    fails(["train", "--steps", "10", "--resume", "--out", str(tmp_path / "none")], 2, "no run folder")
    (tmp_path / "empty").mkdir()
    fails(["train", "--steps", "10", "--resume", "--out", str(tmp_path / "empty")], 2, "no checkpoint in")


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """A 400-step run with checkpoints at 200 and 400."""
    out = tmp_path_factory.mktemp("short") / "run"
    assert main(["train", *QUICK, "--steps", "400", "--checkpoint-every", "200", "--eval-every", "200",
                 "--out", str(out)]) == 0
    return out


def test_a_run_writes_logs_checkpoints_and_a_summary(short_run):
    assert [step for step, _ in list_checkpoints(short_run)] == [200, 400]
    assert [r["step"] for r in rows(short_run / "eval.csv")] == ["0", "200", "400"]
    train = rows(short_run / "train.csv")
    assert train[-1]["step"] == "400" and float(train[-1]["updates"]) > 0
    assert {"steps_per_s", "episode_return", "share_sim", "share_update", "critic/loss"} <= set(train[-1])
    assert (short_run / "config.json").exists() and (short_run / "summary.json").exists()


def test_resume_continues_from_the_exact_step_with_identical_weights(short_run, tmp_path, capsys):
    run = tmp_path / "run"
    subprocess.run(["cp", "-r", str(short_run), str(run)], check=True)
    saved = load_checkpoint(list_checkpoints(run)[-1][1])
    # without the replay buffer, learning pauses for steps_before_batches (100) new steps after a resume,
    # so a 50-step continuation must carry the weights through unchanged
    assert main(["train", "--steps", "450", "--resume", "--out", str(run)]) == 0
    assert "resuming" in capsys.readouterr().out
    resumed = load_checkpoint(list_checkpoints(run)[-1][1])
    assert resumed["counters"]["steps"] == 450 and resumed["counters"]["updates"] == saved["counters"]["updates"]
    for part in ("actor", "critic", "target_actor", "target_critic"):
        for key, value in saved["agent"][part].items():
            assert torch.equal(resumed["agent"][part][key], value), (part, key)
    for key, value in saved["agent"]["duals"].items():
        assert torch.equal(resumed["agent"]["duals"][key], value)
    assert [r["step"] for r in rows(run / "eval.csv")] == ["0", "200", "400", "450"]
    # asking for fewer steps than the run has is not an error, just nothing to do
    assert main(["train", "--steps", "300", "--resume", "--out", str(run)]) == 0
    assert "nothing to do" in capsys.readouterr().out


def test_resume_with_the_replay_buffer_keeps_learning_at_once(tmp_path):
    run = tmp_path / "run"
    assert main(["train", *QUICK, "--steps", "300", "--eval-every", "0", "--save-replay", "--out", str(run)]) == 0
    before = load_checkpoint(list_checkpoints(run)[-1][1])
    assert before["replay"]["size"] == 300 - 4  # gym default n_step 5: the last 4 steps are still in the window
    assert main(["train", "--steps", "400", "--resume", "--out", str(run)]) == 0
    after = load_checkpoint(list_checkpoints(run)[-1][1])
    assert after["counters"]["updates"] > before["counters"]["updates"]


def test_resume_refuses_changed_settings(short_run, capsys, fails):
    fails(["train", "--steps", "900", "--seed", "5", "--resume", "--out", str(short_run)], 2,
          "with --seed 0, not 5", "hint: drop --seed")
    fails(["train", "--steps", "900", "--set", "mpo.batch_size=8", "--resume", "--out", str(short_run)], 2,
          "--set is not allowed")
    fails(["train", "--mode", "direct", "--steps", "900", "--resume", "--out", str(short_run)], 2,
          "--mode")


def test_a_corrupt_checkpoint_is_reported(short_run, tmp_path, capsys, fails):
    run = tmp_path / "run"
    subprocess.run(["cp", "-r", str(short_run), str(run)], check=True)
    newest = list_checkpoints(run)[-1][1]
    newest.write_bytes(newest.read_bytes()[:-1000])
    fails(["train", "--steps", "900", "--resume", "--out", str(run)], 1,
          "is corrupt: its checksum does not match", "hint: delete it to resume from step_000000000200.ckpt")


def test_interrupted_run_saves_a_checkpoint_and_resumes(tmp_path, spawn):
    """Ctrl-C: the run saves where it is and exits 130; --resume continues from that step."""
    run = tmp_path / "run"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    child = spawn([REFLEXDSL, "train", *QUICK, "--steps", "1000000", "--checkpoint-every", "300",
                   "--eval-every", "0", "--out", str(run)], stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 120
    while not list_checkpoints(run) and child.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    child.send_signal(signal.SIGINT)
    _, err = child.communicate(timeout=60)
    assert child.returncode == 130, err
    assert "interrupted at step" in err and "Traceback" not in err
    step = max(s for s, _ in list_checkpoints(run))
    assert step >= 300 and f"interrupted at step {step}" in err
    done = subprocess.run([REFLEXDSL, "train", "--steps", str(step + 100), "--resume", "--out", str(run)],
                          capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    assert f"(step {step})" in done.stdout
    assert max(s for s, _ in list_checkpoints(run)) == step + 100


# final actor and critic weight sums of a 600-step run per schedule, recorded on Intel before the schedules moved out
# of the trainer (agents/schedules.py). Promise "outcome" (docs/RELIABILITY.md): 22 Adam updates amplify the last
# bit (Adam's step for a near-zero gradient follows its sign), so the sums agree only to a tolerance measured here:
# AMD EPYC gives -5.7214389658 (8e-9 relative), the kernels shaken (OPENBLAS_CORETYPE=Nehalem
# ATEN_CPU_CAPABILITY=default) -5.7214383319 (1.1e-7). A real change moves them far more: updates starting 2 steps
# later 3e-2, the actor's learning rate changed by 0.1 % 2.8e-5 (by 1e-6: 3e-9, below the rounding spread; the MPO
# update itself is held to its reference bit for bit, tests/agents/test_mpo_reference.py). Tolerance 1e-5.
SCHEDULE_REFERENCE = {"rounds": (-5.721439012966584, 7.101043725910131),
                      "overlap": (-5.613135667445022, 7.1090106137271505)}


def _schedule_run(out: Path, schedule: str) -> tuple[dict, tuple[float, float]]:
    assert main(["train", *QUICK, "--steps", "600", "--envs", "2", "--eval-every", "300", "--schedule", schedule,
                 "--out", str(out)]) == 0
    payload = load_checkpoint(list_checkpoints(out)[-1][1])
    return payload, tuple(sum(float(v.double().sum()) for v in payload["agent"][part].values())
                          for part in ("actor", "critic"))


@pytest.mark.promise("outcome")
@pytest.mark.parametrize("schedule", SCHEDULE_REFERENCE)
def test_each_schedule_reproduces_its_recorded_run(tmp_path, schedule):
    payload, sums = _schedule_run(tmp_path / schedule, schedule)
    assert payload["counters"]["updates"] == 22  # exact: 2 minibatches per 50 steps from step 100 on, 11 groups
    assert sums == pytest.approx(SCHEDULE_REFERENCE[schedule], rel=1e-5, abs=0)


@pytest.mark.promise("same-machine")
def test_a_training_run_twice_is_bit_identical(tmp_path):
    """Same machine, seed and versions: every weight of two 600-step runs is equal, compared with ==."""
    first, _ = _schedule_run(tmp_path / "a", "overlap")
    second, _ = _schedule_run(tmp_path / "b", "overlap")
    for part in ("actor", "critic"):
        assert first["agent"][part].keys() == second["agent"][part].keys()
        for name, value in first["agent"][part].items():
            assert torch.equal(value, second["agent"][part][name]), (part, name)


def test_schedules_are_the_cli_choices():
    from reflexdsl.agents.config import SCHEDULES
    from reflexdsl.agents.schedules import SCHEDULE_TYPES

    assert tuple(SCHEDULE_TYPES) == SCHEDULES


def test_overlap_schedule_is_reproducible_and_runs_the_reference_rounds(tmp_path):
    """Rounds in a background thread: the same seed gives bitwise the same run whatever the thread's
    timing, the same number of minibatches as "rounds", and acting lags learning by one round."""
    def train(name, *extra):
        out = tmp_path / name
        assert main(["train", *QUICK, "--steps", "400", "--envs", "2", "--eval-every", "200", *extra,
                     "--out", str(out)]) == 0
        return out, load_checkpoint(list_checkpoints(out)[-1][1])

    (run_a, first), (_, second) = train("a", "--schedule", "overlap"), train("b", "--schedule", "overlap")
    _, rounds = train("c", "--schedule", "rounds")
    assert first["options"]["schedule"] == "overlap"
    for key, value in first["agent"]["actor"].items():
        assert torch.equal(second["agent"]["actor"][key], value)
        assert not torch.equal(rounds["agent"]["actor"][key], value)  # acted with a lagging actor
    assert first["counters"]["updates"] == rounds["counters"]["updates"] > 0
    assert first["acting_generator"] is not None and rounds["acting_generator"] is None
    row = rows(run_a / "train.csv")[-1]
    assert float(row["share_update_background"]) > 0 and row["critic/loss"]


def test_overlap_run_resumes(tmp_path):
    out = tmp_path / "run"
    assert main(["train", *QUICK, "--steps", "300", "--schedule", "overlap", "--eval-every", "0",
                 "--checkpoint-every", "150", "--out", str(out)]) == 0
    assert main(["train", "--steps", "450", "--resume", "--out", str(out)]) == 0
    payload = load_checkpoint(list_checkpoints(out)[-1][1])
    assert payload["counters"]["steps"] == 450 and payload["options"]["schedule"] == "overlap"


def test_actor_delay_trains_only_the_critic_first(tmp_path):
    """During mpo.actor_delay_steps after learning begins the actor keeps its initial weights while
    the critic learns; train.csv then has critic columns but no actor statistics."""
    def train(name, delay):
        out = tmp_path / name
        assert main(["train", *QUICK, "--steps", "300", "--eval-every", "0", "--log-every", "300",
                     "--set", f"mpo.actor_delay_steps={delay}", "--out", str(out)]) == 0
        return out, load_checkpoint(list_checkpoints(out)[-1][1])

    from reflexdsl.agents.config import HyperParameters
    from reflexdsl.agents.mpo import MPO

    (delayed_dir, delayed), (_, plain) = train("delayed", 1000), train("plain", 0)
    assert delayed["counters"]["updates"] == plain["counters"]["updates"] > 0
    fresh = MPO(delayed["obs_dim"], delayed["act_dim"],
                HyperParameters.from_dict(delayed["hyperparameters"]).mpo, seed=0)
    for name, value in fresh.actor.state_dict().items():
        assert torch.equal(delayed["agent"]["actor"][name], value)
    assert any(not torch.equal(plain["agent"]["actor"][k], v) for k, v in fresh.actor.state_dict().items())
    assert any(not torch.equal(delayed["agent"]["critic"][k], v) for k, v in fresh.critic.state_dict().items())
    row = rows(delayed_dir / "train.csv")[-1]
    assert row["critic/loss"] and not row.get("actor/kl_mean")


def test_negative_actor_delay_is_refused(capsys, fails):
    fails(["train", *QUICK, "--steps", "300", "--set", "mpo.actor_delay_steps=-1", "--out", "x"], 2,
          "mpo.actor_delay_steps")


LEARN = ["--env-id", "Pendulum-v1", "--steps", "4000", "--seed", "0", "--eval-every", "4000", "--eval-episodes", "3",
         "--no-tensorboard", "--set", "mpo.steps_before_batches=500", "--set", "mpo.steps_between_batches=1",
         "--set", "mpo.batch_iterations=1", "--set", "mpo.n_step=3", "--set", "mpo.lr_actor=1e-3",
         "--set", "mpo.lr_critic=1e-3", "--set", "mpo.target_coeff=0.05", "--set", "mpo.epsilon_mean=1e-2"]


@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    """Pendulum-v1 with one minibatch per step, a faster target and a looser mean constraint (so a CI
    budget of 4000 steps suffices); the paper's 2 x 256 networks."""
    out = tmp_path_factory.mktemp("learn") / "pendulum"
    assert main(["train", *LEARN, "--out", str(out)]) == 0
    return out


@pytest.mark.slow
def test_mpo_learns_pendulum(learned):
    evals = rows(learned / "eval.csv")
    before, after = float(evals[0]["return"]), float(evals[-1]["return"])
    assert evals[0]["step"] == "0" and evals[-1]["step"] == "4000"
    assert before < -1000  # the untrained policy does not swing the pendulum up
    assert after > -600 and after - before > 500, (before, after)


@pytest.mark.slow
def test_loaded_policy_acts_like_the_evaluated_one(learned):
    import gymnasium as gym

    from reflexdsl.agents import load_policy
    from reflexdsl.agents.evaluation import run_episodes
    from reflexdsl.agents.trainer import EVAL_SEED_OFFSET

    policy = load_policy(learned)
    assert policy.mode == "gym" and policy.config["env_id"] == "Pendulum-v1" and policy.config["step"] == 4000
    single = policy.act(np.zeros(3))
    batch = policy.act(np.zeros((5, 3)))
    assert single.shape == (1,) and batch.shape == (5, 1) and np.all(np.abs(batch) <= 2.0)
    assert np.array_equal(policy.act(np.ones(3)), policy.act(np.ones(3)))  # deterministic
    with pytest.raises(ValueError, match="expected observations of shape"):
        policy.act(np.zeros(4))
    result = run_episodes(gym.make("Pendulum-v1"), policy.act, 3, seed=EVAL_SEED_OFFSET)
    assert result["return"] == pytest.approx(float(rows(learned / "eval.csv")[-1]["return"]), rel=1e-4)
    same_file = load_policy(list_checkpoints(learned)[-1][1])
    assert np.array_equal(same_file.act(np.ones(3)), policy.act(np.ones(3)))


def test_load_policy_reports_bad_paths(tmp_path):
    from reflexdsl.agents import CheckpointError, load_policy

    with pytest.raises(CheckpointError, match="no such policy file or run folder"):
        load_policy(tmp_path / "nothing")
    with pytest.raises(CheckpointError, match="no checkpoint in"):
        load_policy(tmp_path)
    (tmp_path / "x.ckpt").write_text("hello")
    with pytest.raises(CheckpointError, match="not a reflexdsl checkpoint"):
        load_policy(tmp_path / "x.ckpt")


def test_a_retired_option_loads_when_it_was_off_and_is_refused_when_it_was_on():
    """The shipped policy's config names mpo.exploration_correlation and mpo.bf16_target_values (removed) at
    their off values."""
    from reflexdsl.agents.config import RETIRED_MPO_OPTIONS, HyperParameters, MPOConfig

    saved = HyperParameters().to_dict()
    saved["mpo"].update(RETIRED_MPO_OPTIONS)
    assert HyperParameters.from_dict(saved).mpo == MPOConfig()
    saved["mpo"]["exploration_correlation"] = 0.9
    with pytest.raises(TypeError, match="mpo.exploration_correlation.*options-before-cleanup"):
        HyperParameters.from_dict(saved)


def test_keep_checkpoints_zero_keeps_every_checkpoint(tmp_path):
    out = tmp_path / "run"
    assert main(["train", *QUICK, "--steps", "400", "--eval-every", "0", "--checkpoint-every", "100",
                 "--keep-checkpoints", "0", "--out", str(out)]) == 0
    assert [step for step, _ in list_checkpoints(out)] == [100, 200, 300, 400]
    assert main(["train", "--steps", "500", "--resume", "--keep-checkpoints", "2", "--out", str(out)]) == 0
    assert [step for step, _ in list_checkpoints(out)] == [400, 500]


def test_negative_keep_checkpoints_is_refused(capsys, fails):
    fails(["train", *QUICK, "--steps", "300", "--keep-checkpoints", "-1", "--out", "x"], 2,
          "must be zero or a positive whole number")


@pytest.mark.slow
def test_init_from_starts_a_new_run_with_the_trained_networks(learned, tmp_path, capsys):
    """A warm start carries the networks, duals and observation statistics over: before its own updates begin
    the new run evaluates exactly like its source did; its counters, optimizers and learning rates are its own."""
    source = load_checkpoint(list_checkpoints(learned)[-1][1])
    out = tmp_path / "tuned"
    assert main(["train", *LEARN[:-2], "--steps", "300", "--eval-every", "300", "--set", "mpo.steps_before_batches=1000",
                 "--set", "mpo.lr_actor=2e-4", "--init-from", str(learned), "--out", str(out)]) == 0
    assert "starting from" in capsys.readouterr().out
    evals = rows(out / "eval.csv")
    assert float(evals[0]["return"]) == pytest.approx(float(rows(learned / "eval.csv")[-1]["return"]), rel=1e-4)
    tuned = load_checkpoint(list_checkpoints(out)[-1][1])
    assert tuned["counters"]["steps"] == 300 and tuned["counters"]["updates"] == 0
    for part in ("actor", "critic", "target_actor", "target_critic"):
        for key, value in source["agent"][part].items():
            assert torch.equal(tuned["agent"][part][key], value), (part, key)
    for key, value in source["agent"]["duals"].items():
        assert torch.equal(tuned["agent"]["duals"][key], value)
    assert tuned["agent"]["actor_optimizer"]["param_groups"][0]["lr"] == 2e-4
    assert not tuned["agent"]["actor_optimizer"]["state"]  # fresh moments
    assert read_config(out)["options"]["init_from"] == str(list_checkpoints(learned)[-1][1])


def read_config(run: Path) -> dict:
    import json

    return json.loads((run / "config.json").read_text())


def test_init_from_bad_inputs(short_run, tmp_path, capsys, fails):
    ckpt = str(list_checkpoints(short_run)[-1][1])
    out = tmp_path / "new"
    fails(["train", *QUICK, "--steps", "300", "--init-from", str(tmp_path / "none"), "--out", str(out)], 1,
          "no such policy file or run folder")
    fails(["train", "--steps", "900", "--resume", "--init-from", ckpt, "--out", str(short_run)], 2,
          "--init-from starts a new run")
    fails(["train", *QUICK, "--steps", "300", "--set", "mpo.hidden_sizes=16,16", "--init-from", ckpt,
                   "--out", str(out)], 2, "its networks do not fit this run's")
    fails(["train", *QUICK[2:], "--env-id", "MountainCarContinuous-v0", "--steps", "300", "--init-from",
                   ckpt, "--out", str(out)], 2, "it has 3 observations and 1 actions, this env 2 and 1")
    broken = tmp_path / "broken.ckpt"
    broken.write_bytes(Path(ckpt).read_bytes()[:-10])
    fails(["train", *QUICK, "--steps", "300", "--init-from", str(broken), "--out", str(out)], 1, "corrupt")
    fails(["train", "--mode", "residual", "--topology", TOPOLOGY, "--steps", "300", "--init-from", ckpt,
                   "--out", str(out)], 2, "it was trained in mode gym, this run is residual")
    assert not out.exists()  # nothing written for a refused start


def test_init_from_the_shipped_walker_policy(tmp_path, capsys):
    """The way a user fine-tunes the shipped policy: a shipped policy folder starts a walker run with its weights."""
    shipped = REPO / "policies" / "residual_h0918_rs2_speed1.2_plain"
    out = tmp_path / "tuned"
    assert main(["train", "--mode", "residual", "--topology", TOPOLOGY, "--steps", "40", "--envs", "2",
                 "--eval-every", "0", "--no-tensorboard", "--set", "mpo.steps_before_batches=1000",
                 "--env-kwarg", 'reward={"speed_sharpness": 6}', "--init-from", str(shipped), "--out", str(out)]) == 0
    assert "policy.ckpt (step 95000 of residual run)" in capsys.readouterr().out
    source = load_checkpoint(shipped / "policy.ckpt")
    tuned = load_checkpoint(list_checkpoints(out)[-1][1])
    for key, value in source["agent"]["actor"].items():
        assert torch.equal(tuned["agent"]["actor"][key], value), key
    assert tuned["env"]["env_kwargs"] == {"reward": {"speed_sharpness": 6}}
