"""A protocol condition whose target speed follows a schedule (experiment "schedule", `speed_profile`)."""

from __future__ import annotations

from pathlib import Path

import pytest

from reflexdsl.errors import UserError
from reflexdsl.protocol import parse_protocol, plan_episodes

REPO = Path(__file__).resolve().parents[2]

TEXT = """name = "t"
duration_s = 30.0

[starts]
noisy = 1

[[controllers]]
label = "family"
method = "cmaes"
speed = 0.8
params = "topologies/h0918_rs2.speeds.params.json"

[[controllers]]
label = "family"
method = "cmaes"
speed = 1.2
params = "topologies/h0918_rs2.speeds.params.json"

[[conditions]]
name = "nominal"

[[conditions]]
name = "ramps"
experiment = "schedule"
speed_profile = "0.8@0, 1.2@10~2, 0.8@20~2"
"""


def _error(text: str) -> str:
    with pytest.raises(UserError) as info:
        parse_protocol(text, "p.toml")
    return info.value.message


def test_a_schedule_condition_runs_the_controllers_at_its_start_speed(monkeypatch):
    monkeypatch.chdir(REPO)
    plan = plan_episodes(parse_protocol(TEXT))
    ramps = [e for e in plan.episodes if e.condition == "ramps"]
    assert [e.controller for e in ramps] == [0, 0]  # the 1.2 m/s controller does not start the schedule
    assert all(e.spec["speed_profile"] == "0.8@0,1.2@10~2,0.8@20~2" for e in ramps)
    nominal = [e for e in plan.episodes if e.condition == "nominal"]
    assert all("speed_profile" not in e.spec for e in nominal)  # the keys of the other episodes are unchanged
    assert len({e.key for e in plan.episodes}) == len(plan.episodes) == 6


@pytest.mark.parametrize("old, new, words", [
    ('speed_profile = "0.8@0, 1.2@10~2, 0.8@20~2"', 'speed_profile = "0.8@0,1.2@10,1.0@5"', "time order"),
    ('speed_profile = "0.8@0, 1.2@10~2, 0.8@20~2"', 'speed_profile = "0.8@0,1.2@31"', "not before the end"),
    ('speed_profile = "0.8@0, 1.2@10~2, 0.8@20~2"', "", "a schedule needs one"),
    ('experiment = "schedule"', 'experiment = "nominal"', "goes with experiment"),
    ('speed_profile = "0.8@0, 1.2@10~2, 0.8@20~2"', 'speed_profile = "1.0@0,1.2@10"', "applies to no controller")])
def test_bad_schedule_conditions_are_refused_with_their_line(old, new, words):
    message = _error(TEXT.replace(old, new))
    assert words in message and message.startswith("p.toml:")
