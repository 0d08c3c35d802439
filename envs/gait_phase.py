"""The five-phase gait state machine per leg (SCONE's GaitStateController; docs/MODEL.md, "The gait state machine").

Phases are matched by exact enum value, never by name substrings. Both legs' signals are computed first,
then each leg's transition is decided from those signals (not from the other leg's new phase).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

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
            other_loaded_and_ahead = stance_ok[j] and sag[i] < sag[j]  # this foot is behind the loaded other foot
            phase = self.phase[i]
            if phase == GaitPhase.UNKNOWN:
                if stance_ok[i]:
                    if other_loaded_and_ahead:
                        phase = GaitPhase.LIFTOFF
                    elif sag[i] < late_stance_x:
                        phase = GaitPhase.LATE_STANCE
                    else:
                        phase = GaitPhase.EARLY_STANCE
                else:
                    phase = GaitPhase.LANDING if sag[i] > landing_x else GaitPhase.SWING
            elif phase == GaitPhase.EARLY_STANCE:
                if other_loaded_and_ahead:
                    phase = GaitPhase.LIFTOFF
                elif sag[i] < late_stance_x:
                    phase = GaitPhase.LATE_STANCE
            elif phase == GaitPhase.LATE_STANCE:
                if other_loaded_and_ahead or sag[i] < liftoff_x:
                    phase = GaitPhase.LIFTOFF
            elif phase == GaitPhase.LIFTOFF:
                if load[i] <= swing_threshold:
                    phase = GaitPhase.SWING
            elif phase == GaitPhase.SWING:
                if stance_ok[i] and sag[i] > sag[j]:
                    phase = GaitPhase.EARLY_STANCE
                elif not stance_ok[i] and sag[i] > landing_x:
                    phase = GaitPhase.LANDING
            elif phase == GaitPhase.LANDING:
                if stance_ok[i]:
                    phase = GaitPhase.EARLY_STANCE
            new[i] = phase
        self.phase = new
        return new
