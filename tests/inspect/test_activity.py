"""lang.activity (every kernel term over a record) against the kernel itself, and the pathway tables."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import reflexdsl
from reflexdsl.analysis.pathways import slot_activity, term_activity, warnings
from reflexdsl.envs.walker import InitialState, Walker
from reflexdsl.lang.backend.activity import active_share, sensor_rows, slot_authority, slot_terms, trace_terms

RS2 = "topologies/h0918_rs2.reflex"
GH2010 = "topologies/h0918_gh2010.reflex"
RS2_12 = "policies/residual_h0918_rs2_speed1.2_plain/nominal.params.json"  # the plain 1.2 file: its a1 is silent


def _random_record(kernel, steps, rng):
    """Sensor arrays, phases and residual actions of plausible range (windows are crossed both ways)."""
    plan = kernel.plan
    sensors = {}
    for key, (_off, width) in plan.channels.items():
        if key == "one":
            continue
        low, high = {"length": (0.4, 1.6), "velocity": (-1, 1), "force": (0, 1.2), "dof_pos": (-1.2, 0.6),
                     "dof_vel": (-4, 4)}.get(key, (-0.4, 0.2))
        sensors[key] = rng.uniform(low, high, (steps, width))
    phases = rng.integers(0, 5, (steps, len(plan.legs)))
    residual = rng.uniform(-1, 1, (steps, len(plan.residual_names)))
    return sensors, phases, residual


def _kernel_outputs(kernel, sensors, phases, residual):
    kernel.reset()
    out = []
    for t in range(len(phases)):
        sample = {k: (v[t][None, :] if v.shape[1] > 1 else v[t]) for k, v in sensors.items()}
        res = residual[t] if residual.shape[1] else None
        out.append(kernel.step(sample, phases[t][None, :], res)[0].copy())
    return np.array(out)


@pytest.mark.parametrize("path", [RS2, GH2010])
@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_trace_sums_to_the_kernel_stimulation(path, seed):
    kernel = reflexdsl.compile(reflexdsl.load(path))
    rng = np.random.default_rng(seed)
    kernel.params = np.clip(kernel.params * rng.uniform(0.5, 1.5, kernel.params.size), kernel.param_lower,
                            kernel.param_upper)
    sensors, phases, residual = _random_record(kernel, 60, rng)
    expected = _kernel_outputs(kernel, sensors, phases, residual)
    trace = trace_terms(kernel.plan, kernel.params, sensor_rows(kernel.plan, sensors), phases,
                        residual if residual.shape[1] else None)
    assert np.allclose(trace.stimulation(kernel.plan), expected, atol=1e-12, rtol=0)
    # a term outside its group contributes nothing and is never active
    assert not np.any(trace.contribution[~trace.in_group]) and not np.any(trace.active[~trace.in_group])


@pytest.mark.parametrize("path", [RS2, "topologies/h0918_rs2_signed.reflex"])
@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_a_reaching_term_is_active_and_its_muscle_inside_the_output_range(path, seed):
    kernel = reflexdsl.compile(reflexdsl.load(path))
    rng = np.random.default_rng(seed)
    sensors, phases, residual = _random_record(kernel, 60, rng)
    expected = _kernel_outputs(kernel, sensors, phases, residual)
    trace = trace_terms(kernel.plan, kernel.params, sensor_rows(kernel.plan, sensors), phases, residual)
    assert not np.any(trace.reaches & ~trace.active)
    low, high = kernel.plan.output
    for k, term in enumerate(kernel.plan.terms):
        u = expected[:, term.target]
        assert np.all((u[trace.reaches[:, k]] > low) & (u[trace.reaches[:, k]] < high))
        clamped = trace.active[:, k] & ((u <= low) | (u >= high))
        assert not np.any(trace.reaches[clamped, k])


@pytest.mark.parametrize("path", [RS2, "topologies/h0918_rs2_signed.reflex"])
@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), amplitude=st.sampled_from([0.2, 0.5]))
def test_slot_authority_is_the_kernel_stimulation_moved_by_the_slot(path, seed, amplitude):
    """Oracle: the kernel stepped through the record again with the slot's action shifted by ±amplitude."""
    kernel = reflexdsl.compile(reflexdsl.load(path))
    rng = np.random.default_rng(seed)
    sensors, phases, residual = _random_record(kernel, 60, rng)
    rows = sensor_rows(kernel.plan, sensors)
    got = slot_authority(kernel.plan, kernel.params, rows, phases, residual, amplitude)
    base = _kernel_outputs(kernel, sensors, phases, residual)
    trace = trace_terms(kernel.plan, kernel.params, rows, phases, residual)
    for s, cols in enumerate(slot_terms(kernel.plan)):
        targets = [kernel.plan.terms[k].target for k in cols]
        moved = []
        for sign in (1, -1):
            shifted = residual.copy()
            shifted[:, s] += sign * amplitude
            du = np.abs(_kernel_outputs(kernel, sensors, phases, shifted) - base)
            moved.append(du[:, targets][trace.in_group[:, cols]].mean())
        assert got[s] == pytest.approx(np.mean(moved), abs=1e-12)
    # the caller's own trace of the record, passed in, gives the same numbers
    assert slot_authority(kernel.plan, kernel.params, rows, phases, residual, amplitude, base=trace) == got


def test_a_signed_slot_under_the_output_floor_is_clamped():
    """The signed swing-hamstrings length term with its threshold above every length: active (non-zero) all the
    time, but it pulls the muscle under the 0.01 floor, so a1 moves nothing."""
    kernel = reflexdsl.compile(reflexdsl.load("topologies/h0918_rs2_signed.reflex"))
    params = kernel.params.copy()
    params[kernel.param_index("sw.hamstrings.L0")] = 2.0
    sensors, phases, residual = _random_record(kernel, 200, np.random.default_rng(3))
    trace = trace_terms(kernel.plan, params, sensor_rows(kernel.plan, sensors), phases, residual)
    a1 = slot_activity(kernel.plan, trace)[0]
    assert a1.slot == "a1" and a1.active_share == 1.0 and a1.reaching_share == 0.0
    assert a1.clamped and not a1.silent and not a1.weak
    assert any(w.startswith("clamped residual slot a1") for w in warnings(term_activity(kernel.plan, trace),
                                                                          [a1]))


@pytest.fixture(scope="module")
def walk_record():
    """Five seconds of the shipped 1.2 m/s controller with random residual actions."""
    topo = reflexdsl.load(RS2)
    kernel = reflexdsl.compile(topo)
    pf = reflexdsl.read_params(RS2_12, topo)
    pf.apply(kernel)
    walker = Walker(kernel)
    walker.reset(InitialState(dict(pf.extra["init_offsets"]), pf.extra["pelvis_height_offset"]), 1.2)
    rng = np.random.default_rng(3)
    sensors = {k: [] for k in walker.sensors}
    phases, actions, excitations = [], [], []
    for _ in range(1000):
        for k, v in walker.sensors.items():
            sensors[k].append(v.ravel().copy())
        a = rng.uniform(-1, 1, 4)
        alive = walker.control_step(a)
        phases.append(walker.phase[0].copy())
        actions.append(a)
        excitations.append(walker.excitation.copy())
        if not alive:
            break
    return kernel, {k: np.array(v) for k, v in sensors.items()}, np.array(phases), np.array(actions), np.array(
        excitations)


def test_trace_of_a_walk_reproduces_the_excitations(walk_record):
    kernel, sensors, phases, actions, excitations = walk_record
    trace = trace_terms(kernel.plan, kernel.params, sensor_rows(kernel.plan, sensors), phases, actions)
    assert np.abs(trace.stimulation(kernel.plan) - excitations).max() < 1e-12


def test_the_shipped_swing_hamstrings_slot_is_silent(walk_record):
    kernel, sensors, phases, actions, _ = walk_record
    trace = trace_terms(kernel.plan, kernel.params, sensor_rows(kernel.plan, sensors), phases, actions)
    shares = {p: active_share(trace, cols) for p, cols in zip(kernel.residual_params, slot_terms(kernel.plan),
                                                              strict=True)}
    assert shares["sw.hamstrings.KL"] == 0.0  # L0 at 1.97 with clipping: the pathway never fires
    assert shares["all.soleus.KF"] > 0.9 and shares["st.vasti.KF"] > 0.9
    slots = slot_activity(kernel.plan, trace)
    assert [s.slot for s in slots if s.silent] == ["a1"]
    rows = term_activity(kernel.plan, trace)
    assert sum(r.silent for r in rows) >= 1
    ham = next(r for r in rows if r.group == "sw" and r.target == "hamstrings" and r.kind == "length")
    assert ham.silent and ham.slot == "a1" and ham.peak == 0.0
    # every target's shares add up to one
    for target in {r.target for r in rows}:
        total = sum(r.target_share for r in rows if r.target == target)
        assert total == pytest.approx(1.0) or total == 0.0
    assert any("silent residual slot a1" in w for w in warnings(rows, slots))


def test_sensor_rows_refuses_a_recording_without_a_sensor_the_topology_reads():
    kernel = reflexdsl.compile(reflexdsl.load(RS2))
    with pytest.raises(KeyError, match="force"):
        sensor_rows(kernel.plan, {"length": np.zeros((3, 18)), "velocity": np.zeros((3, 18))})
    with pytest.raises(ValueError, match="columns"):
        sensor_rows(kernel.plan, {"length": np.zeros((3, 17)), "velocity": np.zeros((3, 18)),
                                  "force": np.zeros((3, 18)), "trunk_pitch": np.zeros(3),
                                  "trunk_pitch_rate": np.zeros(3)})
