"""The five-phase gait state machine per leg (SCONE's GaitStateController; docs/MODEL.md, "The gait state machine").

Phases are matched by exact enum value, never by name substrings. Both legs' signals are computed first,
then each leg's transition is decided from those signals (not from the other leg's new phase).

A leg's transition depends on its phase and seven yes/no signals (`SIGNALS`); `next_phase` states the rules
once, and `TRANSITIONS` tabulates them, so one walker (`GaitStateMachine`) and a batch of walkers
(`GaitPhases`, numpy over n_envs × 2 legs) take the same transitions by construction.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from reflexdsl.lang.model.topology import GAIT_DEFAULTS, GAIT_SETTINGS


class GaitPhase(IntEnum):
    EARLY_STANCE = 0
    LATE_STANCE = 1
    LIFTOFF = 2
    SWING = 3
    LANDING = 4
    UNKNOWN = -1


@dataclass
class GaitThresholds:
    """Thresholds of the state machine: a topology's `gait` settings (their names and defaults are the language's,
    reflexdsl.lang GAIT_SETTINGS and GAIT_DEFAULTS); loads in body weights, positions in leg lengths."""

    stance_load_threshold: float = GAIT_DEFAULTS["stance_load_threshold"]
    swing_load_threshold: float | None = None  # None: same as the stance threshold
    late_stance_threshold: float = GAIT_DEFAULTS["late_stance_threshold"]
    liftoff_threshold: float = GAIT_DEFAULTS["liftoff_threshold"]
    landing_threshold: float = GAIT_DEFAULTS["landing_threshold"]

    @classmethod
    def from_mapping(cls, values: dict) -> GaitThresholds:
        """From a kernel's `gait` (every setting) or any mapping; keys that are not gait settings are ignored."""
        return cls(**{k: values[k] for k in GAIT_SETTINGS if k in values})


# a leg's signals, bit k of its code: (i = this leg, j = the other)
SIGNALS = (
    "loaded",  # load_i > stance threshold
    "behind_loaded_other",  # the other leg is loaded and this foot is behind it: sag_i < sag_j
    "behind_late_stance",  # sag_i < late_stance_threshold · leg length
    "behind_liftoff",  # sag_i < liftoff_threshold · leg length
    "unloaded_for_swing",  # load_i <= swing threshold
    "ahead_of_other",  # sag_i > sag_j
    "ahead_of_landing",  # sag_i > landing_threshold · leg length
)
N_CODES = 1 << len(SIGNALS)


def next_phase(phase: GaitPhase, loaded: bool, behind_loaded_other: bool, behind_late_stance: bool,
               behind_liftoff: bool, unloaded_for_swing: bool, ahead_of_other: bool,
               ahead_of_landing: bool) -> GaitPhase:
    """One leg's next phase (docs/MODEL.md, "The gait state machine")."""
    if phase == GaitPhase.UNKNOWN:
        if loaded:
            if behind_loaded_other:
                return GaitPhase.LIFTOFF
            return GaitPhase.LATE_STANCE if behind_late_stance else GaitPhase.EARLY_STANCE
        return GaitPhase.LANDING if ahead_of_landing else GaitPhase.SWING
    if phase == GaitPhase.EARLY_STANCE:
        if behind_loaded_other:
            return GaitPhase.LIFTOFF
        if behind_late_stance:
            return GaitPhase.LATE_STANCE
    elif phase == GaitPhase.LATE_STANCE:
        if behind_loaded_other or behind_liftoff:
            return GaitPhase.LIFTOFF
    elif phase == GaitPhase.LIFTOFF:
        if unloaded_for_swing:
            return GaitPhase.SWING
    elif phase == GaitPhase.SWING:
        if loaded and ahead_of_other:
            return GaitPhase.EARLY_STANCE
        if not loaded and ahead_of_landing:
            return GaitPhase.LANDING
    elif phase == GaitPhase.LANDING:
        if loaded:
            return GaitPhase.EARLY_STANCE
    return phase


# TRANSITIONS[phase][code]: the next phase of a leg in `phase` whose signals have bits `code`; the rows are the
# phases 0..4, then UNKNOWN, so that phase -1 indexes the last row (in Python and in numpy)
TRANSITIONS = [[next_phase(phase, *(bool(code >> k & 1) for k in range(len(SIGNALS)))) for code in range(N_CODES)]
               for phase in (*(GaitPhase(v) for v in range(5)), GaitPhase.UNKNOWN)]
assert sorted(GaitPhase) == [GaitPhase(v) for v in range(-1, 5)]
_TRANSITION_TABLE = np.array(TRANSITIONS, dtype=np.int64)  # (6, 128), for GaitPhases


class GaitStateMachine:
    """Phase per leg (index 0 = right, 1 = left), updated once per control step."""

    def __init__(self, thresholds: GaitThresholds, leg_length: float):
        self.thresholds = thresholds
        self.leg_length = leg_length
        self.phase = [GaitPhase.UNKNOWN, GaitPhase.UNKNOWN]

    def reset(self) -> None:
        self.phase = [GaitPhase.UNKNOWN, GaitPhase.UNKNOWN]

    def update(self, load: tuple[float, float], sag: tuple[float, float]) -> list[GaitPhase]:
        """Advance both legs. `load` = per-leg ground load / body weight; `sag` = foot x − pelvis COM x (m)."""
        t = self.thresholds
        stance_threshold = t.stance_load_threshold
        swing_threshold = stance_threshold if t.swing_load_threshold is None else t.swing_load_threshold
        length = self.leg_length
        late_stance_x = t.late_stance_threshold * length
        liftoff_x = t.liftoff_threshold * length
        landing_x = t.landing_threshold * length
        stance_ok = (load[0] > stance_threshold, load[1] > stance_threshold)
        new = list(self.phase)
        for i in (0, 1):
            j = 1 - i
            s = sag[i]
            code = (stance_ok[i] | (stance_ok[j] and s < sag[j]) << 1 | (s < late_stance_x) << 2
                    | (s < liftoff_x) << 3 | (load[i] <= swing_threshold) << 4 | (s > sag[j]) << 5
                    | (s > landing_x) << 6)
            new[i] = TRANSITIONS[self.phase[i]][code]
        self.phase = new
        return new


class GaitPhases:
    """`GaitStateMachine` for n_envs walkers at once, in numpy: phases (n_envs, 2) (right, left), thresholds
    per env, and the same `TRANSITIONS`, so each env's phases equal a `GaitStateMachine`'s fed its inputs."""

    def __init__(self, n_envs: int, leg_length: float):
        self.leg_length = leg_length
        self.phase = np.full((n_envs, 2), int(GaitPhase.UNKNOWN), dtype=np.int64)
        self.load_thresholds = np.zeros((n_envs, 1, 2))  # [stance, swing] per env, broadcasting over the legs
        self.stance_threshold = self.load_thresholds[:, :, 0]
        self.swing_threshold = self.load_thresholds[:, :, 1]
        self.late_stance_x = np.zeros((n_envs, 1))
        self.liftoff_x = np.zeros((n_envs, 1))
        self.landing_x = np.zeros((n_envs, 1))
        self._signals = np.zeros((n_envs, 2, len(SIGNALS)), dtype=bool)

    def set_thresholds(self, env: int, thresholds: GaitThresholds) -> None:
        """One env's thresholds, with the products `GaitStateMachine.update` forms."""
        t = thresholds
        length = self.leg_length
        self.stance_threshold[env] = t.stance_load_threshold
        self.swing_threshold[env] = t.stance_load_threshold if t.swing_load_threshold is None \
            else t.swing_load_threshold
        self.late_stance_x[env] = t.late_stance_threshold * length
        self.liftoff_x[env] = t.liftoff_threshold * length
        self.landing_x[env] = t.landing_threshold * length

    def reset(self, envs) -> None:
        self.phase[envs] = int(GaitPhase.UNKNOWN)

    def update(self, load: np.ndarray, sag: np.ndarray, envs: np.ndarray | None = None) -> np.ndarray:
        """Advance both legs of every env, or only of those where the bool mask `envs` (n_envs,) is set.
        `load` and `sag` are (n_envs, 2), as in `GaitStateMachine.update`."""
        b = self._signals
        other_sag = sag[:, ::-1]
        np.greater(load, self.stance_threshold, out=b[..., 0])
        np.less(sag, other_sag, out=b[..., 1])
        b[..., 1] &= b[:, ::-1, 0]
        np.less(sag, self.late_stance_x, out=b[..., 2])
        np.less(sag, self.liftoff_x, out=b[..., 3])
        np.less_equal(load, self.swing_threshold, out=b[..., 4])
        np.greater(sag, other_sag, out=b[..., 5])
        np.greater(sag, self.landing_x, out=b[..., 6])
        code = np.packbits(b, axis=2, bitorder="little")[..., 0]  # (n_envs, 2): signal k is bit k
        new = _TRANSITION_TABLE[self.phase, code]
        if envs is None:
            self.phase[:] = new
        else:
            np.copyto(self.phase, new, where=envs[:, None])
        return self.phase
