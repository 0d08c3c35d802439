"""`reflexdsl evaluate`: a residual policy against a = 0 from the same starts, and the inputs a user gets wrong."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from reflexdsl.cli import main

REPO = Path(__file__).resolve().parents[2]
TOPOLOGY = str(REPO / "topologies" / "h0918_rs2.reflex")
PARAMS = str(REPO / "topologies" / "h0918_rs2.speed1.2.params.json")
QUICK = ["--topology", TOPOLOGY, "--params", PARAMS, "--eval-every", "0", "--no-tensorboard",
         "--set", "mpo.hidden_sizes=32,32", "--set", "mpo.batch_size=32", "--set", "mpo.steps_before_batches=100",
         "--set", "mpo.steps_between_batches=100", "--set", "mpo.batch_iterations=2", "--set", "mpo.replay_size=5000"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A residual run whose actor never learned (critic warm-up all along: a = 0 exactly) and a direct run."""
    root = tmp_path_factory.mktemp("evaluate")
    assert main(["train", "--mode", "residual", *QUICK, "--steps", "200", "--set", "mpo.actor_delay_steps=10000",
                 "--checkpoint-every", "100", "--keep-checkpoints", "0", "--env-kwarg", "position_noise=0.01", "--env-kwarg", "velocity_noise=0.05",
                 "--env-kwarg", "random_swap=true", "--out", str(root / "residual")]) == 0
    assert main(["train", "--mode", "direct", *QUICK, "--steps", "40", "--out", str(root / "direct")]) == 0
    return root


def test_an_untrained_residual_policy_is_the_nominal_controller(runs, tmp_path, capsys):
    """Its mean is exactly a = 0, so both columns agree to the last digit; the JSON holds every episode; the
    starts are the training's (noise, random leg) unless overridden."""
    out = tmp_path / "eval.json"
    assert main(["evaluate", str(runs / "residual"), "--episodes", "2", "--duration", "1.5", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "policy better on: nothing" in text and "target 1.20 m/s" in text
    report = json.loads(out.read_text())
    assert [row["seed"] for row in report["episodes"]] == [0, 1]
    for row in report["episodes"]:
        assert row["policy"] == row["nominal"]
        assert row["policy"]["survived_s"] == pytest.approx(1.5) and not row["policy"]["fell"]
        assert 0.8 < row["policy"]["speed"] < 1.6 and row["policy"]["speed_error"] == pytest.approx(
            abs(row["policy"]["speed"] - 1.2))
        assert set(row["policy"]["reward_terms"]) >= {"speed", "muscle_count", "residual_change"}
    assert report["summary"]["policy"] == report["summary"]["nominal"]
    assert report["summary"]["policy"]["survived"] == 2 and report["noise"] == [0.01, 0.05]
    assert report["legs"] == "random" and "random leg in stance" in text


def test_a_policy_on_the_muscles_runs_alone(runs, tmp_path, capsys):
    """An E2E-RL (direct) policy has no reflex controller and so no a = 0: evaluate scores it alone, by the
    paper's reward; --params is ignored with a note; --checkpoints chooses among those that survive."""
    out = tmp_path / "direct.json"
    assert main(["evaluate", str(runs / "direct"), "--episodes", "2", "--duration", "0.3", "--params", PARAMS,
                 "--json", str(out)]) == 0
    captured = capsys.readouterr()
    assert "nominal" not in captured.out and "a direct policy on the muscles" in captured.out
    assert " mean       2/2 (0.3 s)" in captured.out
    assert "is a direct policy on the muscles" in captured.err and "ignores --params" in captured.err
    report = json.loads(out.read_text())
    assert report["mode"] == "direct" and report["params"] is None and set(report["summary"]) == {"policy"}
    assert [set(row) for row in report["episodes"]] == [{"seed", "policy"}] * 2
    assert set(report["episodes"][0]["policy"]["reward_terms"]) >= {"speed", "muscle_count"}
    single = tmp_path / "single.json"
    assert main(["evaluate", str(runs / "direct"), "--episodes", "2", "--duration", "0.3", "--no-batch",
                 "--json", str(single)]) == 0
    assert json.loads(single.read_text())["episodes"] == report["episodes"]
    choice = tmp_path / "choice.json"
    assert main(["evaluate", str(runs / "direct"), "--checkpoints", "--episodes", "2", "--duration", "0.3",
                 "--json", str(choice)]) == 0
    text = capsys.readouterr().out
    assert "(a direct policy: no a = 0)" in text and "a = 0 " not in text.split("(a direct")[1]
    chosen = json.loads(choice.read_text())
    assert chosen["nominal"] is None and chosen["chosen"]["step"] == chosen["checkpoints"][-1]["step"]
    assert chosen["checkpoints"][-1]["qualifies"]


def test_evaluate_takes_the_walk_scenarios(runs, capsys):
    assert main(["evaluate", str(runs / "residual"), "--episodes", "1", "--duration", "1", "--noise", "0", "0",
                 "--weakness", "soleus=0.8", "--push", "50", "--push-start", "0.5", "--speed", "1.0",
                 "--legs", "left"]) == 0
    text = capsys.readouterr().out
    assert "target 1.00 m/s" in text and "start noise 0 rad / 0 rad/s, left leg" in text


def test_bad_inputs(runs, tmp_path, capsys, fails):
    residual = str(runs / "residual")
    fails(["evaluate", str(tmp_path / "nope")], 1, "no such policy file or run directory")
    fails(["evaluate", residual, "--episodes", "0"], 2, "--episodes must be at least 1")
    fails(["evaluate", residual, "--speed", "-1"], 2, "--speed must be a positive number")
    fails(["evaluate", residual, "--noise", "-1", "0"], 2, "--noise takes two standard deviations")
    fails(["evaluate", residual, "--weakness", "bicep=0.5"], 2, "unknown muscle 'bicep'")
    fails(["evaluate", residual, "--episodes", "lots"], 2, "invalid int value")
    fails(["evaluate", residual, "--legs", "both"], 2, "invalid choice: 'both'")
    broken = tmp_path / "broken.ckpt"
    broken.write_bytes(b"not a checkpoint")
    fails(["evaluate", str(broken)], 1, str(broken))
    gym_run = tmp_path / "pendulum"
    assert main(["train", "--env-id", "Pendulum-v1", "--steps", "50", "--set", "mpo.steps_before_batches=100",
                 "--eval-every", "0", "--no-tensorboard", "--out", str(gym_run)]) == 0
    fails(["evaluate", str(gym_run)], 1, "a 'gym' policy (Pendulum-v1) does not drive the walker")
    fails(["evaluate", str(gym_run), "--checkpoints"], 1, "a 'gym' policy (Pendulum-v1) does not drive the walker")


def test_the_shipped_policy_folder_loads_and_walks(capsys):
    """A shipped policy folder (a bundle holding policy.ckpt) is accepted wherever a run folder is, and walks on its
    own nominal."""
    from reflexdsl.agents import load_policy

    shipped = REPO / "policies" / "residual_h0918_rs2_speed1.2_plain"
    policy = load_policy(shipped)
    assert policy.mode == "residual" and policy.act_dim == 4 and policy.source.name == "policy.ckpt"
    assert main(["walk", TOPOLOGY, "--duration", "1", "--policy", str(shipped)]) == 0
    assert "(residual)" in capsys.readouterr().out


# The plain-nominal 1.2 m/s policy from the nominal start (no noise, right leg in stance), 1 s: recorded 2026-12-22 on
# AMD EPYC (2 CPUs), numpy 2 / torch 2.13.0 / mujoco 4.0.1, with `reflexdsl evaluate policies/residual_h0918_rs2_speed1.2_plain
# --episodes 1 --duration 1 --noise 0 0 --legs right --json F`. With the kernels shaken (OPENBLAS_CORETYPE=Nehalem
# ATEN_CPU_CAPABILITY=default) the returns agree to 4e-16 and the speeds to 2e-15 (relative).
ONE_SECOND = {"policy": {"return": 269.03029021673825, "speed": 1.3120768601169663},
              "nominal": {"return": 266.92036634439825, "speed": 1.3012265981264586}}
# Over 25 s the last bit grows: eight starts perturbed by 1e-12 rad and rad/s spread the policy's return over 3.8
# (7021.3-7025.1) and its speed error over 0.0011 m/s; the nominal's over 0.0034 and 3e-6. AMD against Intel:
# 7024.362 against the recorded 7023.167, speed error 0.00258 against 0.00199. Tolerances: twice that spread.
RETURN_TOLERANCE_25S, SPEED_ERROR_TOLERANCE_25S = 8.0, 0.002


def _nominal_start(shipped: Path, out: Path, *extra: str) -> dict:
    assert main(["evaluate", str(shipped), "--episodes", "1", "--noise", "0", "0", "--legs", "right",
                 "--json", str(out), *extra]) == 0
    return json.loads(out.read_text())


@pytest.mark.promise("short-horizon")
def test_the_shipped_policy_reproduces_its_recorded_first_second(tmp_path, capsys):
    """1 s is too short for rounding to grow: return and speed equal the recorded ones to 1e-9 on any machine."""
    got = _nominal_start(REPO / "policies" / "residual_h0918_rs2_speed1.2_plain", tmp_path / "one.json",
                         "--duration", "1")["episodes"][0]
    for who, recorded in ONE_SECOND.items():
        assert got[who]["survived_s"] == 1.0 and not got[who]["fell"]
        assert got[who]["return"] == pytest.approx(recorded["return"], rel=1e-9, abs=0), who
        assert got[who]["speed"] == pytest.approx(recorded["speed"], rel=1e-9, abs=0), who


@pytest.mark.promise("outcome")
def test_the_shipped_policy_reproduces_its_recorded_nominal_start_result(tmp_path, capsys):
    """The 25 s walk from the nominal initial state, recorded in the shipped summary.json (on Intel), by outcome:
    both walk 25 s, the policy beats a = 0, return and speed error within the spread the last bit makes."""
    shipped = REPO / "policies" / "residual_h0918_rs2_speed1.2_plain"
    recorded = json.loads((shipped / "summary.json").read_text())
    recorded = next(v for k, v in recorded.items() if k.startswith("test_results"))["nominal_start"]
    got = _nominal_start(shipped, tmp_path / "nominal.json")["summary"]
    assert "policy better on: return" in capsys.readouterr().out
    for who in ("policy", "nominal"):
        assert got[who]["survived"] == recorded[who]["survived"] == 1
        assert got[who]["return"] == pytest.approx(recorded[who]["return"], abs=RETURN_TOLERANCE_25S)
        assert got[who]["speed_error"] == pytest.approx(recorded[who]["speed_error"], abs=SPEED_ERROR_TOLERANCE_25S)


@pytest.mark.promise("same-machine")
def test_evaluate_twice_is_bit_identical(tmp_path, capsys):
    """Same machine, seeds and versions: two runs of the same evaluation write the same numbers, compared with ==."""
    shipped = REPO / "policies" / "residual_h0918_rs2_speed1.2"
    first, second = (_nominal_start(shipped, tmp_path / f"{k}.json", "--duration", "2", "--episodes", "2",
                                    "--noise", "0.02", "0.1") for k in ("a", "b"))
    assert first["episodes"] == second["episodes"] and first["summary"] == second["summary"]


def test_checkpoints_compares_every_checkpoint_on_validation_starts(runs, tmp_path, capsys):
    """Both checkpoints of the untrained run are a = 0 exactly, so neither earns more than a = 0 and none is
    chosen; the starts are the trainer's evaluation starts unless --first-seed says otherwise."""
    from reflexdsl.agents.checkpoint import list_checkpoints

    steps = [step for step, _ in list_checkpoints(runs / "residual")]
    assert len(steps) == 2
    out = tmp_path / "choice.json"
    assert main(["evaluate", str(runs / "residual"), "--checkpoints", "--episodes", "2", "--duration", "1",
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"2 checkpoints from step {steps[0]}" in text and "no checkpoint survives every start and beats a = 0" in text
    report = json.loads(out.read_text())
    assert [row["step"] for row in report["checkpoints"]] == steps and report["chosen"] is None
    assert report["seeds"] == [1_000_000, 1_000_001]
    assert all(row["return"] == report["nominal"]["return"] and not row["qualifies"] for row in report["checkpoints"])
    assert main(["evaluate", str(runs / "residual"), "--checkpoints", "--episodes", "1", "--duration", "1",
                 "--from-step", str(steps[1]), "--first-seed", "7"]) == 0
    assert f"1 checkpoint from step {steps[1]}, starts 7..7" in capsys.readouterr().out


def test_checkpoints_bad_inputs(runs, capsys, fails):
    ckpt = str(sorted((runs / "residual" / "checkpoints").iterdir())[-1])
    fails(["evaluate", ckpt, "--checkpoints"], 1, "--checkpoints needs a run folder")
    fails(["evaluate", str(runs / "residual"), "--checkpoints", "--from-step", "900"], 1,
          "no checkpoint at or after step 900", "--keep-checkpoints 0")


@pytest.mark.parametrize("scenario", [[], ["--weakness", "soleus=0.6", "--push", "380", "--push-start", "0.6",
                                          "--push-duration", "0.15"]])
def test_the_batched_evaluation_writes_the_json_of_one_env_at_a_time(scenario, tmp_path, capsys):
    """The shipped policy and a = 0 on four starts, 2 s: on a vector env of 3 (envs refilled as episodes end)
    and with the hidden --no-batch (one env, one episode after the other), the JSON is the same to the last bit;
    in the pushed, weakened scenario every episode falls, each at its own time."""
    common = ["evaluate", str(REPO / "policies" / "residual_h0918_rs2_speed1.2"), "--episodes", "4",
              "--duration", "2", *scenario]
    batched, single = tmp_path / "batched.json", tmp_path / "single.json"
    assert main([*common, "--batch", "3", "--json", str(batched)]) == 0
    assert main([*common, "--no-batch", "--json", str(single)]) == 0
    text = capsys.readouterr().out
    assert json.loads(batched.read_text()) == json.loads(single.read_text())
    report = json.loads(batched.read_text())
    falls = [row[who]["survived_s"] for row in report["episodes"] for who in ("policy", "nominal") if row[who]["fell"]]
    assert len(set(falls)) > 4 if scenario else not falls, text


def test_checkpoints_batched_and_one_env_at_a_time_agree(runs, tmp_path):
    batched, single = tmp_path / "batched.json", tmp_path / "single.json"
    common = ["evaluate", str(runs / "residual"), "--checkpoints", "--episodes", "3", "--duration", "0.5"]
    assert main([*common, "--batch", "2", "--json", str(batched)]) == 0
    assert main([*common, "--no-batch", "--json", str(single)]) == 0
    assert json.loads(batched.read_text()) == json.loads(single.read_text())


def test_bad_batch_sizes(runs, fails):
    residual = str(runs / "residual")
    fails(["evaluate", residual, "--batch", "0"], 2, "--batch must be a whole number between 1 and 1024, got 0")
    fails(["evaluate", residual, "--batch", "many"], 2, "invalid int value")
