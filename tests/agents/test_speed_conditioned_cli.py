"""The speed-conditioned residual policy through the CLI (issue 26, part 3): `train` on the speed family over
random targets with the "speed" observation, then `evaluate`, `walk --policy` and `protocol` on the run; bad
values; and the shipped policies, which keep the standard layout, evaluating exactly as before."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from reflexdsl.cli import main

REPO = Path(__file__).resolve().parents[2]
TOPOLOGY = str(REPO / "topologies" / "h0918_rs2.reflex")
FAMILY = str(REPO / "topologies" / "h0918_rs2.speeds.params.json")
SHIPPED = REPO / "policies" / "residual_h0918_rs2_speed1.2"
SPEED_KWARGS = ["--env-kwarg", "speed_range=[0.8,1.2]", "--env-kwarg", "observation=speed",
                "--env-kwarg", 'speed_changes={"probability": 0.5}']
QUICK = ["--mode", "residual", "--topology", TOPOLOGY, "--params", FAMILY, "--eval-every", "0", "--no-tensorboard",
         "--envs", "2", "--set", "mpo.hidden_sizes=32,32", "--set", "mpo.batch_size=32",
         "--set", "mpo.steps_before_batches=100", "--set", "mpo.steps_between_batches=100",
         "--set", "mpo.batch_iterations=2", "--set", "mpo.replay_size=5000", "--set", "mpo.actor_delay_steps=100"]
# `reflexdsl evaluate policies/residual_h0918_rs2_speed1.2 --episodes 1 --duration 1 --json F`, run on this
# repository's machine (AMD EPYC, 2 CPUs) before the layouts were added: the policy's return and speed
BEFORE_LAYOUTS = {"return": 260.19339143068004, "speed": 1.298142511244592}


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("speed_conditioned") / "run"
    assert main(["train", *QUICK, *SPEED_KWARGS, "--steps", "300", "--out", str(out)]) == 0
    return out


def test_train_records_the_options_and_the_policy_sees_the_target(run):
    from reflexdsl.agents import load_policy

    env = json.loads((run / "config.json").read_text())["env"]
    assert env["params"] == FAMILY and env["env_kwargs"] == {
        "speed_range": [0.8, 1.2], "observation": "speed", "speed_changes": {"probability": 0.5}}
    policy = load_policy(run)
    assert policy.observation == "speed" and policy.obs_dim == 124 and policy.act_dim == 4


def test_evaluate_walk_and_protocol_run_the_policy_on_its_layout(run, tmp_path, capsys):
    out = tmp_path / "e.json"
    assert main(["evaluate", str(run), "--speed", "0.8", "--episodes", "1", "--duration", "0.5",
                 "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["observation"] == "speed" and report["speed"] == 0.8 and report["params"] == FAMILY
    assert main(["walk", TOPOLOGY, "--policy", str(run), "--speed-profile", "0.8@0,1.0@0.25",
                 "--duration", "0.5"]) == 0
    assert "profile 0.8@0,1@0.25" in capsys.readouterr().out
    protocol = tmp_path / "p.toml"
    protocol.write_text(f'''name = "sc"
title = "the speed-conditioned policy"
description = "a smoke test"
duration_s = 0.5
[starts]
nominal = true
noisy = 0
[[controllers]]
label = "speed-conditioned"
method = "residual"
speed = 0.8
policy = "{run}"
[[conditions]]
name = "nominal"
experiment = "nominal"
[[conditions]]
name = "step"
experiment = "schedule"
speed_profile = "0.8@0,1.2@0.25"
''')
    assert main(["protocol", str(protocol), "--out", str(tmp_path / "p"), "--workers", "1", "--no-render",
                 "--no-progress"]) == 0
    records = [json.loads(p.read_text()) for p in (tmp_path / "p" / "episodes").glob("*.json")]
    assert len(records) == 2 and all(r["spec"]["observation"] == "speed" and not r["fell"] for r in records)


@pytest.mark.parametrize("kwarg, message", [
    ("speed_range=[1.2,0.8]", "speed_range must be [low, high] with 0 < low <= high <= 3 m/s"),
    ("speed_range=[0.6,1.2]", "lies outside the knots of the speed family"),
    ("observation=speeds", "observation must be one of 'standard', 'speed'"),
    ('speed_changes={"count": 2}', "give speed_range too"),
])
def test_train_refuses_bad_values_with_exit_2(kwarg, message, tmp_path, fails):
    fails(["train", *QUICK, "--env-kwarg", kwarg, "--steps", "10", "--out", str(tmp_path / "r")], 2, message,
          "hint: check the --env-kwarg values")
    assert not (tmp_path / "r").exists()


def test_evaluate_refuses_a_speed_outside_the_familys_knots(run, fails):
    fails(["evaluate", str(run), "--speed", "1.4", "--episodes", "1", "--duration", "0.5"], 2, "outside the knots")


def _shipped_json(tmp_path: Path) -> dict:
    out = tmp_path / "shipped.json"
    assert main(["evaluate", str(SHIPPED), "--episodes", "1", "--duration", "1", "--json", str(out)]) == 0
    return json.loads(out.read_text())


@pytest.mark.promise("same-machine")
def test_a_shipped_policy_evaluates_as_on_the_standard_layout_named_explicitly(tmp_path):
    """evaluate's episode of the shipped 1.2 m/s policy (default layout) equals, with ==, the same episode in an
    env built with observation="standard"; its JSON names no layout."""
    from reflexdsl.agents import load_policy
    from reflexdsl.agents.evaluation import run_episode
    from reflexdsl.envs import make

    report = _shipped_json(tmp_path)
    assert "observation" not in report
    policy = load_policy(SHIPPED)
    assert policy.observation == "standard"
    env = make("residual", topology=policy.config["topology"], params=policy.config["params"], target_speed=1.2,
               duration_s=1.0, position_noise=0.01, velocity_noise=0.05, random_swap=True, observation="standard")
    episode = run_episode(env, policy.act, 0)
    assert episode["return"] == report["episodes"][0]["policy"]["return"]


@pytest.mark.promise("short-horizon")
def test_a_shipped_policy_evaluates_as_before_the_layouts(tmp_path):
    got = _shipped_json(tmp_path)["episodes"][0]["policy"]
    for key, recorded in BEFORE_LAYOUTS.items():
        assert got[key] == pytest.approx(recorded, rel=1e-9, abs=0), key
