"""The gait state machine against the transitions of docs/MODEL.md, "The gait state machine"."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from reflexdsl.envs.gait_phase import (
    N_CODES,
    SIGNALS,
    TRANSITIONS,
    GaitPhase,
    GaitPhases,
    GaitStateMachine,
    GaitThresholds,
    next_phase,
)

P = GaitPhase


def machine(threshold=0.1):
    return GaitStateMachine(GaitThresholds(stance_load_threshold=threshold), leg_length=0.826)


def test_unknown_start_right_stance_left_swing():
    m = machine()
    # right loaded, foot ahead of the pelvis; left unloaded, ahead: landing
    assert m.update((1.0, 0.0), (0.05, 0.2)) == [P.EARLY_STANCE, P.LANDING]
    m = machine()
    assert m.update((1.0, 0.0), (-0.05, -0.2)) == [P.LATE_STANCE, P.SWING]


def test_unknown_start_both_loaded_rear_foot_lifts_off():
    m = machine()
    assert m.update((0.6, 0.6), (-0.2, 0.2)) == [P.LIFTOFF, P.EARLY_STANCE]


def test_a_full_cycle_of_one_leg():
    m = machine()
    m.phase = [P.EARLY_STANCE, P.SWING]
    assert m.update((1.0, 0.0), (0.1, -0.3))[0] == P.EARLY_STANCE  # foot still ahead of the pelvis
    assert m.update((1.0, 0.0), (-0.01, -0.1))[0] == P.LATE_STANCE  # foot passed behind the pelvis COM
    assert m.update((1.0, 0.0), (-0.2, 0.1)) == [P.LATE_STANCE, P.LANDING]  # other leg swings ahead
    assert m.update((0.6, 0.5), (-0.3, 0.25)) == [P.LIFTOFF, P.EARLY_STANCE]  # other leg loaded ahead
    assert m.update((0.05, 1.0), (-0.3, 0.2))[0] == P.SWING  # load dropped below threshold
    assert m.update((0.0, 1.0), (-0.1, 0.1))[0] == P.SWING  # still behind: not landing yet
    assert m.update((0.0, 1.0), (0.2, -0.05))[0] == P.LANDING  # ahead of the pelvis, unloaded
    assert m.update((0.5, 1.0), (0.25, -0.1))[0] == P.EARLY_STANCE  # loaded again


def test_swing_goes_straight_to_early_stance_when_loaded_ahead():
    m = machine()
    m.phase = [P.SWING, P.LATE_STANCE]
    assert m.update((0.5, 0.8), (0.2, -0.2))[0] == P.EARLY_STANCE


def test_liftoff_waits_for_swing_threshold():
    m = GaitStateMachine(GaitThresholds(stance_load_threshold=0.2, swing_load_threshold=0.05), 0.826)
    m.phase = [P.LIFTOFF, P.EARLY_STANCE]
    assert m.update((0.1, 1.0), (-0.3, 0.2))[0] == P.LIFTOFF
    assert m.update((0.04, 1.0), (-0.3, 0.2))[0] == P.SWING


def test_legs_decide_from_signals_not_from_each_others_new_phase():
    m = machine()
    m.phase = [P.LATE_STANCE, P.LATE_STANCE]
    # both loaded: only the rear foot (left) lifts off, the front one stays
    assert m.update((0.5, 0.5), (0.01, -0.2)) == [P.LATE_STANCE, P.LIFTOFF]


@given(st.lists(st.tuples(st.floats(0, 2), st.floats(0, 2), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5)),
                min_size=1, max_size=60))
def test_phases_stay_valid_and_follow_allowed_transitions(signals):
    allowed = {
        P.EARLY_STANCE: {P.EARLY_STANCE, P.LATE_STANCE, P.LIFTOFF},
        P.LATE_STANCE: {P.LATE_STANCE, P.LIFTOFF},
        P.LIFTOFF: {P.LIFTOFF, P.SWING},
        P.SWING: {P.SWING, P.LANDING, P.EARLY_STANCE},
        P.LANDING: {P.LANDING, P.EARLY_STANCE},
    }
    m = machine()
    previous = None
    for lr, ll, sr, sl in signals:
        phases = m.update((lr, ll), (sr, sl))
        assert all(p != P.UNKNOWN for p in phases)
        if previous is not None:
            for before, after in zip(previous, phases, strict=True):
                assert after in allowed[before]
        previous = phases


def test_the_thresholds_are_the_languages_gait_settings_with_its_defaults():
    import dataclasses

    from reflexdsl.lang.model.topology import GAIT_DEFAULTS, GAIT_SETTINGS

    fields = {f.name: f.default for f in dataclasses.fields(GaitThresholds)}
    assert tuple(fields) == GAIT_SETTINGS
    assert {k: v for k, v in fields.items() if v is not None} == GAIT_DEFAULTS  # swing follows stance (None)


finite = st.floats(-1.0, 2.0, allow_nan=False)


@given(thresholds=st.lists(st.tuples(st.floats(0.05, 0.4), st.one_of(st.none(), st.floats(0.0, 0.3)),
                                     st.floats(-0.2, 0.2), st.floats(-0.4, 0.0), st.floats(-0.2, 0.3)),
                           min_size=1, max_size=4),
       steps=st.lists(st.lists(st.tuples(finite, finite, finite, finite), min_size=4, max_size=4),
                      min_size=1, max_size=12),
       mask_bits=st.integers(0, 15))
def test_the_batched_machine_takes_each_env_through_the_same_phases(thresholds, steps, mask_bits):
    """GaitPhases over n envs == one GaitStateMachine per env, step by step (only the masked envs advance)."""
    n = len(thresholds)
    machines, batch = [], GaitPhases(n, 0.826)
    for e, (stance, swing, late, liftoff, landing) in enumerate(thresholds):
        t = GaitThresholds(stance_load_threshold=stance, swing_load_threshold=swing, late_stance_threshold=late,
                           liftoff_threshold=liftoff, landing_threshold=landing)
        machines.append(GaitStateMachine(t, 0.826))
        batch.set_thresholds(e, t)
    mask = np.array([bool(mask_bits >> e & 1) for e in range(n)])
    for rows in steps:
        inputs = np.array(rows[:n])  # (n, 4): load r, load l, sag r, sag l
        batch.update(inputs[:, :2].copy(), inputs[:, 2:].copy(), mask)
        for e, m in enumerate(machines):
            if mask[e]:
                m.update(tuple(inputs[e, :2]), tuple(inputs[e, 2:]))
            assert batch.phase[e].tolist() == [int(p) for p in m.phase]


def test_the_transition_table_is_next_phase():
    for phase in P:
        for code in range(N_CODES):
            signals = [bool(code >> k & 1) for k in range(len(SIGNALS))]
            assert TRANSITIONS[phase][code] == next_phase(phase, *signals)
