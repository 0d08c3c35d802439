"""The batched objective (BatchWalker, several candidates and episodes side by side) scores every candidate exactly
as the one-walker objective did: `reference_objective.py` is that objective as it was before the batched walker
(kept as the oracle)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

import reflexdsl
from reflexdsl.optimize.objective import EpisodeSettings, Evaluator, ObjectiveWeights, SearchSpace

_spec = importlib.util.spec_from_file_location("reference_objective", Path(__file__).with_name("reference_objective.py"))
reference = importlib.util.module_from_spec(_spec)
sys.modules["reference_objective"] = reference
_spec.loader.exec_module(reference)

REPO = Path(__file__).resolve().parents[2]
TOPOLOGY = REPO / "topologies" / "h0918_rs2.reflex"
READY = REPO / "topologies" / "h0918_rs2.speed1.2.params.json"


@pytest.fixture(scope="module")
def setup():
    text = TOPOLOGY.read_text()
    topo = reflexdsl.loads(text, filename=str(TOPOLOGY))
    kernel = reflexdsl.compile(topo, dt=0.005, n_envs=1)
    param_file = reflexdsl.read_params(READY, topo)
    param_file.apply(kernel)
    space = SearchSpace.from_kernel(kernel, dict(param_file.extra["init_offsets"]),
                                    float(param_file.extra["pelvis_height_offset"]))
    literals = SearchSpace.from_kernel(reflexdsl.compile(topo, dt=0.005, n_envs=1)).x0  # falls within ~3 s
    return text, space, literals


def _settings(**kw):
    weights = ObjectiveWeights(slot_activity=kw.pop("slot_activity", 0.0), slot_reach=kw.pop("slot_reach", 0.0),
                               slot_authority=kw.pop("slot_authority", 0.0))
    base = dict(target_speed=1.2, duration_s=3.0, n_initial_states=2, weights=weights)
    base.update(kw)
    return EpisodeSettings(**base)


def _candidates(space, literals, n, seed=0):
    rng = np.random.default_rng(seed)
    xs = [space.x0.copy(), literals]  # one walks, one falls: ended envs and going ones share a batch
    xs += [np.clip(space.x0 + 2.0 * space.std * rng.normal(size=space.x0.size), space.lower, space.upper)
           for _ in range(n - 2)]
    return xs


@pytest.mark.parametrize("settings_kw", [
    {},
    {"perturbed_states": 2, "slot_ou_std": 0.3, "slot_offset": 0.2, "perturbed_duration_s": 2.5,
     "slot_activity": 10.0, "slot_reach": 5.0, "slot_authority": 3.0},
    {"perturbed_states": 1, "slot_offset": 0.5, "perturbation_design": "every-slot"},
])
def test_batched_scores_equal_the_one_walker_objective(setup, settings_kw):
    text, space, literals = setup
    settings = _settings(**settings_kw)
    xs = _candidates(space, literals, 4)
    old = reference.Evaluator(text, "rs2", settings, space.names)
    expected = [old(x, generation=3) for x in xs]
    # a batch smaller than one generation's episodes: the episodes run in several batches, ends mid-batch
    batched = Evaluator(text, "rs2", settings, space.names, batch_envs=5).evaluate_many(xs, generation=3)
    assert batched == expected
    assert any(r["survived"] < r["episodes"] for r in expected)  # falls and full episodes share the batches


def test_one_candidate_alone_scores_as_in_a_population(setup):
    text, space, literals = setup
    settings = _settings(perturbed_states=1, slot_ou_std=0.2)
    xs = _candidates(space, literals, 3, seed=1)
    evaluator = Evaluator(text, "rs2", settings, space.names, batch_envs=16)
    together = evaluator.evaluate_many(xs)
    assert [evaluator(x) for x in xs] == together


def test_too_many_episodes_for_the_batch_is_refused(setup):
    from reflexdsl.optimize.objective import EpisodeJob, run_episodes

    text, space, literals = setup
    evaluator = Evaluator(text, "rs2", _settings(), space.names, batch_envs=2)
    params, offsets, height = space.split(space.x0)
    from reflexdsl.envs.walker import InitialState

    jobs = [EpisodeJob(params, InitialState(offsets, height), 1.0)] * 3
    with pytest.raises(ValueError, match="3 episodes for a batch of 2 walkers"):
        run_episodes(evaluator.walkers, jobs, evaluator.settings)
