"""The optimizer's robustness options: slot-perturbed episodes and the slot-activity term."""

import math
from pathlib import Path

import numpy as np
import pytest

import reflexdsl
from reflexdsl.cli import main
from reflexdsl.optimize.objective import (
    EpisodeSettings,
    Evaluator,
    ObjectiveWeights,
    SearchSpace,
    SlotPerturbation,
    perturbed_episodes,
)

TOPOLOGY = "topologies/h0918_rs2.reflex"
PARAMS = "policies/residual_h0918_rs2_speed1.2_plain/nominal.params.json"  # the plain 1.2 file: a1 silent, a2 fragile


def _with_slots(text: str, slots: dict[str, str]) -> str:
    """The RS2 text with its residual block replaced (the parameters, and so the search space, stay the same)."""
    head = text[:text.index("residual scale")]
    body = "\n".join(f"  {name} = {ref}" for name, ref in slots.items())
    return f"{head}residual scale 0.5 {{\n{body}\n}}\n"


def test_ou_perturbation_has_the_stated_spread_and_is_seeded():
    p = SlotPerturbation("ou", amplitude=0.2, seed=7)
    a = p.actions(40_000, 4, 0.005, 0.5)
    assert a.shape == (40_000, 4)
    assert np.std(a) == pytest.approx(0.2, rel=0.15)
    lag = int(0.5 / 0.005)  # correlation after one time constant ≈ e^-1
    r = np.mean([np.corrcoef(a[:-lag, k], a[lag:, k])[0, 1] for k in range(4)])
    assert r == pytest.approx(math.exp(-1), abs=0.1)
    assert np.array_equal(a, p.actions(40_000, 4, 0.005, 0.5))
    offset = SlotPerturbation("offset", slot=2, amplitude=-0.2).actions(5, 4, 0.005, 0.5)
    assert np.all(offset[:, 2] == -0.2) and not np.any(offset[:, [0, 1, 3]])


def test_perturbed_episodes_are_per_generation_and_alternate():
    s = EpisodeSettings(perturbed_states=4, slot_offset=0.2, slot_ou_std=0.2)
    g0 = perturbed_episodes(s, {}, 0.0, 4, generation=0)
    assert [p.kind for _, p in g0] == ["offset", "ou", "offset", "ou"]
    assert all(abs(p.amplitude) == 0.2 for _, p in g0)
    again = perturbed_episodes(s, {}, 0.0, 4, generation=0)
    assert [(p.slot, p.amplitude, p.seed) for _, p in g0] == [(p.slot, p.amplitude, p.seed) for _, p in again]
    g1 = perturbed_episodes(s, {}, 0.0, 4, generation=1)
    assert [i.velocity_offsets for i, _ in g0] != [i.velocity_offsets for i, _ in g1]
    assert perturbed_episodes(EpisodeSettings(perturbed_states=3), {}, 0.0, 4, 0) == []  # no amplitude, none
    assert perturbed_episodes(s, {}, 0.0, 0, 0) == []  # a topology without slots


def test_every_slot_design_covers_each_slot_and_sign_and_can_be_fixed():
    s = EpisodeSettings(perturbed_states=2, slot_offset=0.2, slot_ou_std=0.15, perturbation_design="every-slot",
                        resample_perturbations=False)
    g0 = perturbed_episodes(s, {}, 0.0, 4, generation=0)
    offsets = [(p.slot, p.amplitude) for _, p in g0 if p.kind == "offset"]
    assert sorted(offsets) == sorted((k, a) for k in range(4) for a in (0.2, -0.2))
    assert [p.kind for _, p in g0][-2:] == ["ou", "ou"] and len(g0) == 10
    g7 = perturbed_episodes(s, {}, 0.0, 4, generation=7)  # fixed: every generation sees generation 0's set
    assert [(i.velocity_offsets, p.seed) for i, p in g0] == [(i.velocity_offsets, p.seed) for i, p in g7]


@pytest.fixture(scope="module")
def candidate():
    text = Path(TOPOLOGY).read_text()
    topo = reflexdsl.loads(text)
    kernel = reflexdsl.compile(topo)
    pf = reflexdsl.read_params(PARAMS, topo)
    pf.apply(kernel)
    space = SearchSpace.from_kernel(kernel, pf.extra["init_offsets"], pf.extra["pelvis_height_offset"])
    return text, space


def test_a_candidate_that_falls_under_slot_perturbations_scores_worse(candidate):
    """Toy case: one parameter vector, two choices of slots.  On a harmless pathway (st.rect_fem.KL carries
    0.1 % of its target's stimulation) ±50 % changes nothing; on st.iliopsoas.L0 it topples the walker."""
    text, space = candidate
    settings = EpisodeSettings(target_speed=1.2, duration_s=4.0, n_initial_states=1, perturbed_states=2,
                               slot_offset=1.0, weights=ObjectiveWeights(grf=100, joint_limit=0.5))
    harmless = Evaluator(_with_slots(text, {"a1": "st.rect_fem.KL"}), "harmless", settings, space.names)
    fragile = Evaluator(_with_slots(text, {"a1": "st.iliopsoas.L0"}), "fragile", settings, space.names)
    plain = Evaluator(text, "plain", EpisodeSettings(target_speed=1.2, duration_s=4.0, n_initial_states=1,
                                                     weights=settings.weights), space.names)
    a, b, c = harmless(space.x0, 0), fragile(space.x0, 0), plain(space.x0, 0)
    assert a["episodes"] == b["episodes"] == 3 and c["episodes"] == 1
    assert a["survived"] == 3 and b["survived_perturbed"] < 2
    assert b["cost"] > a["cost"] + 10  # falling costs up to 100 × the lost share of the episode
    assert a["survived_plain"] == b["survived_plain"] == c["survived"] == 1


def test_slot_activity_term_penalizes_a_silent_slot(candidate):
    text, space = candidate
    settings = EpisodeSettings(target_speed=1.2, duration_s=3.0, n_initial_states=1,
                               weights=ObjectiveWeights(slot_activity=10.0))
    result = Evaluator(text, "rs2", settings, space.names)(space.x0)
    # a1 (sw.hamstrings.KL, its L0 at 1.97) is silent: 10 × 0.2; the other three are active
    assert result["terms"]["slot_activity"] == pytest.approx(2.0)
    x = space.x0.copy()
    x[space.names.index("sw.hamstrings.L0")] = 0.9
    assert Evaluator(text, "rs2", settings, space.names)(x)["terms"]["slot_activity"] < 2.0


def test_slot_reach_term_sees_a_slot_clamped_under_the_output_floor(candidate):
    """Signed length: with sw.hamstrings.L0 above every swing length the a1 term is active (non-zero) the whole
    swing, so slot_activity is satisfied, but it pulls the swing hamstrings under the 0.01 floor: slot_reach
    charges the full 10 × 0.2 for it."""
    _, space = candidate
    signed = Path("topologies/h0918_rs2_signed.reflex").read_text()
    settings = EpisodeSettings(target_speed=1.2, duration_s=3.0, n_initial_states=1,
                               weights=ObjectiveWeights(slot_activity=10.0, slot_reach=10.0))
    x = space.x0.copy()
    x[space.names.index("sw.hamstrings.L0")] = 2.0
    terms = Evaluator(signed, "signed", settings, space.names)(x)["terms"]
    assert terms["slot_activity"] == pytest.approx(0.0) and terms["slot_reach"] == pytest.approx(2.0)
    x[space.names.index("sw.hamstrings.L0")] = 0.5  # below every length: the term adds, the muscle leaves the floor
    assert Evaluator(signed, "signed", settings, space.names)(x)["terms"]["slot_reach"] < 2.0


def test_slot_authority_term_charges_what_a2_moves_beyond_the_cap(candidate):
    """On the plain 1.2 file a2 moves the stance iliopsoas by ~0.4 at a = ±0.5 (docs/RESULTS.md); the term is the excess over
    `slot_authority_max`, the authorities recomputed from the episode's recorded inputs, and a lower gain and
    threshold (KL·L0 smaller) cost less."""
    from reflexdsl.lang.backend.activity import sensor_rows, slot_authority
    from reflexdsl.optimize.objective import initial_states, run_episode

    text, space = candidate
    weights = ObjectiveWeights(slot_authority=10.0, slot_authority_max=0.1)
    settings = EpisodeSettings(target_speed=1.2, duration_s=3.0, n_initial_states=1, weights=weights)
    evaluator = Evaluator(text, "rs2", settings, space.names)
    result = evaluator(space.x0)
    params, offsets, height = space.split(space.x0)
    episode = run_episode(evaluator.walkers, initial_states(settings, offsets, height)[0], settings,
                          keep_inputs=True, params=params)
    inputs = episode["inputs"]
    plan = evaluator.kernel.plan
    moves = slot_authority(plan, params, sensor_rows(plan, inputs["sensors"]), inputs["phases"])
    assert moves[1] > 0.3 and max(moves[0], moves[2], moves[3]) < 0.1  # a2 alone exceeds the cap
    assert result["terms"]["slot_authority"] == pytest.approx(10.0 * sum(max(0.0, m - 0.1) for m in moves))
    x = space.x0.copy()
    x[space.names.index("st.iliopsoas.KL")] = 1.0
    x[space.names.index("st.iliopsoas.L0")] = 0.3
    assert evaluator(x)["terms"]["slot_authority"] < 0.5 * result["terms"]["slot_authority"]


@pytest.mark.parametrize(("argv", "message"), [
    (["--perturbed-states", "2"], "needs a perturbation"),
    (["--slot-offset", "2"], "--slot-offset must be a number in [0, 1]"),
    (["--slot-ou-std", "nan"], "--slot-ou-std must be a number in [0, 1]"),
    (["--slot-ou-tau", "0"], "--slot-ou-tau must be a positive"),
    (["--perturbed-states", "-1"], "--perturbed-states must be 0 or more"),
    (["--every-slot"], "--every-slot needs --slot-offset"),
    (["--slot-offset", "0.2", "--perturbed-episode", "0.5"], "--perturbed-episode must be longer than 1 s"),
])
def test_bad_robustness_options(argv, message, tmp_path, capsys):
    code = main(["optimize", TOPOLOGY, "--speed", "1.2", "--out", str(tmp_path / "x.params.json"), *argv])
    assert code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x.params.json").exists()


def test_a_robust_run_records_its_settings(tmp_path):
    out = tmp_path / "r.params.json"
    code = main(["optimize", TOPOLOGY, "--speed", "1.2", "--init", PARAMS, "--out", str(out), "--generations", "1",
                 "--popsize", "4", "--workers", "1", "--episode", "1.5", "--initial-states", "1",
                 "--perturbed-states", "2", "--slot-offset", "0.2", "--slot-ou-std", "0.2",
                 "--weights", '{"slot_activity": 10}', "--no-progress"])
    assert code == 0
    import json

    doc = json.loads(out.read_text())
    recorded = doc["extra"]["optimization"]["episode_settings"]
    assert recorded["perturbed_states"] == 2 and recorded["slot_offset"] == 0.2 and recorded["slot_ou_std"] == 0.2
    assert doc["extra"]["optimization"]["objective_weights"]["slot_activity"] == 10
    log = (tmp_path / "r.log.csv").read_text().splitlines()
    assert "perturbed_episodes" in log[0] and log[1].split(",")[log[0].split(",").index("perturbed_episodes")] == "8"
