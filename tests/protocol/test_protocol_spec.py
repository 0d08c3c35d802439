"""The protocol file: the shipped protocols parse and plan; mistakes are reported as file:line: message."""

from __future__ import annotations

from pathlib import Path

import pytest

from reflexdsl.errors import UserError
from reflexdsl.protocol import load_protocol, parse_protocol, plan_episodes
from reflexdsl.protocol.spec import locate

REPO = Path(__file__).resolve().parents[2]

GOOD = """name = "t"
duration_s = 5.0

[starts]
noisy = 1

[[controllers]]
label = "CMA-ES reflex"
method = "cmaes"
speed = 1.2
params = "topologies/h0918_rs2.speed1.2.params.json"

[[controllers]]
label = "RL"
method = "residual"
speed = 1.2
policy = "policies/residual_h0918_rs2_speed1.2_plain"

[[conditions]]
name = "nominal"

[[conditions]]
name = "weak"
experiment = "weakness"
weakness = { soleus = 0.9 }
methods = ["residual"]
"""


def _error(text: str) -> str:
    with pytest.raises(UserError) as info:
        parse_protocol(text, "p.toml")
    return info.value.message


def test_the_shipped_protocols_parse_and_plan(monkeypatch):
    monkeypatch.chdir(REPO)
    quick = plan_episodes(load_protocol("protocols/quick.toml"))
    assert len(quick.episodes) == 28 and len(quick.unique()) == 24  # soleus 100 % is the nominal walk at 1.2 m/s
    assert not any(r.missing for r in quick.controllers)
    paper = plan_episodes(load_protocol("protocols/paper.toml"))
    assert len(paper.protocol.controllers) == 12 and len(paper.protocol.conditions) == 12
    missing = [r for r in paper.controllers if r.missing]
    # exactly the E2E-RL and DEP-RL policies not shipped yet are missing; every reflex and residual one runs
    unshipped = [r for r in paper.controllers if r.controller.policy and not Path(r.controller.policy).exists()]
    assert missing == unshipped and all("not found" in r.missing for r in missing)
    assert {r.controller.method for r in missing} <= {"e2e", "dep"}
    learned = sum(1 for r in paper.controllers if r.controller.method in ("e2e", "dep") and not r.missing)
    # nominal walking for every controller that runs; weakness < 100 % and the pushes for the residual and CMA-ES
    # controllers at 1.2 m/s only, as in the paper's Tables 7-9
    assert len(paper.unique()) == (6 + learned) * 11 + 6 * 2 * 11 + 4 * 2 * 11


def test_a_good_file_plans_each_controller_condition_and_start(monkeypatch):
    monkeypatch.chdir(REPO)
    plan = plan_episodes(parse_protocol(GOOD))
    assert [(e.controller, e.condition, e.start) for e in plan.episodes] == [
        (0, "nominal", 0), (0, "nominal", 1), (1, "nominal", 0), (1, "nominal", 1), (1, "weak", 0), (1, "weak", 1)]
    assert plan.episodes[0].spec["noise"] == [0.0, 0.0] and plan.episodes[1].spec["seed"] == 1000
    assert plan.episodes[4].spec["weakness"] == {"soleus_l": 0.9, "soleus_r": 0.9}
    assert len({e.key for e in plan.episodes}) == 6


def test_a_toml_syntax_error_names_its_line():
    assert _error(GOOD.replace('method = "cmaes"', 'method = cmaes')).startswith("p.toml:9: ")


@pytest.mark.parametrize("old, new, line, words", [
    ('speed = 1.2\nparams', 'sped = 1.2\nparams', 10, "unknown field 'sped'"),
    ('method = "residual"', 'method = "e2e-rl"', 15, "controllers.1.method"),
    ('weakness = { soleus = 0.9 }', 'weakness = { solues = 0.9 }', 25, "unknown muscle 'solues'"),
    ('noisy = 1', 'noisy = -1', 5, "starts.noisy"),
    ('label = "RL"\n', '', 13, "missing field 'label'"),
    ('params = "topologies/h0918_rs2.speed1.2.params.json"\n', '', 7, "needs `params`"),
    ('params = "topologies/h0918_rs2.speed1.2.params.json"\n',
     'params = "topologies/h0918_rs2.speed1.2.params.json"\ncurve = "eval.csv"\n', 7, "`curve` is for policies"),
])
def test_a_mistake_is_reported_at_its_line(old, new, line, words):
    message = _error(GOOD.replace(old, new, 1))
    assert any(m.startswith(f"p.toml:{line}: ") and words in m for m in message.splitlines()), message


def test_a_condition_for_no_controller_is_refused():
    """A protocol copied to another speed that keeps `speeds = [1.2]` in a condition would run nothing for it."""
    text = GOOD.replace('weakness = { soleus = 0.9 }', 'weakness = { soleus = 0.9 }\nspeeds = [0.8]', 1)
    message = _error(text)
    assert "condition 'weak' applies to no controller (its speeds: 0.8" in message, message
    assert "at 1.2 m/s" in message


def test_locate_finds_keys_inside_the_nth_table():
    text = "[[a]]\nx = 1\n[[a]]\ny = 2\nx = 3\n[b]\nx = 4\n"
    assert locate(text, ("a", 1, "x")) == 5
    assert locate(text, ("a", 1, "z")) == 3
    assert locate(text, ("b", "x")) == 7
    assert locate(text, ("nothing",)) == 1


def test_a_missing_file_is_a_user_error(tmp_path):
    with pytest.raises(UserError, match="no such protocol file"):
        load_protocol(tmp_path / "none.toml")
