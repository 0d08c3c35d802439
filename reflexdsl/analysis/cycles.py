"""Gait cycles from vertical ground reaction forces, and their time normalization to 0..100 %.

Follows SCONE Studio's gait analysis: a leg's cycle runs from its heel strike (vertical GRF rising past
`force_threshold_bw`, 0.001 body weights) to its next heel strike; a contact shorter than
`min_stance_s` (0.1 s) is a bump, not a step, and is absorbed into the leg's previous cycle; cycles of
both legs are sorted by heel-strike time, and the first `skip_first` and last `skip_last` of that one
list are dropped. Two refinements: event times are interpolated between samples (SCONE takes the first
sample past the threshold), and a loss of contact shorter than `min_flight_s` (contact chatter of a
simulated foot) is bridged, so it does not split one stance into two.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FORCE_THRESHOLD_BW = 0.001
MIN_STANCE_S = 0.1
MIN_FLIGHT_S = 0.02
N_POINTS = 101  # 0, 1, ..., 100 % of the cycle, as the reference bands
SIDES = ("left", "right")
SIDE_SUFFIX = {"left": "l", "right": "r"}


@dataclass(frozen=True)
class GaitCycle:
    side: str
    start_s: float  # heel strike
    toe_off_s: float  # first loss of contact after the heel strike
    end_s: float  # the same leg's next heel strike

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    @property
    def stance_percent(self) -> float:
        return 100.0 * (self.toe_off_s - self.start_s) / self.duration_s


def threshold_crossings(time: np.ndarray, signal: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Times where `signal` rises past `threshold` (> threshold after) and falls back (<= threshold after)."""
    above = signal > threshold
    change = np.flatnonzero(above[1:] != above[:-1]) + 1  # first sample of each new state
    before, after = signal[change - 1], signal[change]
    fraction = (threshold - before) / (after - before)
    times = time[change - 1] + fraction * (time[change] - time[change - 1])
    rising = above[change]
    return times[rising], times[~rising]


def contacts(time: np.ndarray, grf_bw: np.ndarray, force_threshold_bw: float = FORCE_THRESHOLD_BW,
             min_flight_s: float = MIN_FLIGHT_S) -> list[tuple[float, float | None]]:
    """Contact intervals (touch-down, lift-off) that begin with a touch-down inside the record.

    A contact under way at the first sample is skipped (its start is unknown); the last contact may
    still be under way at the end (lift-off None). Flights shorter than `min_flight_s` are bridged.
    """
    rising, falling = threshold_crossings(time, grf_bw, force_threshold_bw)
    intervals: list[list[float | None]] = []
    for t_on in rising:
        later_off = falling[falling > t_on]
        t_off = float(later_off[0]) if later_off.size else None
        if intervals and intervals[-1][1] is not None and t_on - intervals[-1][1] < min_flight_s:
            intervals[-1][1] = t_off  # chatter: the foot never really left the ground
        else:
            intervals.append([float(t_on), t_off])
    return [(float(a), b) for a, b in intervals]


def leg_cycles(side: str, time: np.ndarray, grf_bw: np.ndarray, force_threshold_bw: float = FORCE_THRESHOLD_BW,
               min_stance_s: float = MIN_STANCE_S, min_flight_s: float = MIN_FLIGHT_S) -> list[GaitCycle]:
    found = contacts(time, grf_bw, force_threshold_bw, min_flight_s)
    cycles: list[GaitCycle] = []
    for (t_on, t_off), (t_next, _) in zip(found, found[1:], strict=False):
        if t_off is None:  # cannot happen between two touch-downs, kept for clarity
            continue
        if t_off - t_on < min_stance_s:
            if cycles:  # a bump: the previous cycle runs on to the next real touch-down
                last = cycles[-1]
                cycles[-1] = GaitCycle(side, last.start_s, last.toe_off_s, t_next)
            continue
        cycles.append(GaitCycle(side, t_on, t_off, t_next))
    return cycles


def extract_cycles(time: np.ndarray, grf_bw: dict[str, np.ndarray], force_threshold_bw: float = FORCE_THRESHOLD_BW,
                   min_stance_s: float = MIN_STANCE_S, min_flight_s: float = MIN_FLIGHT_S) -> list[GaitCycle]:
    """Both legs' cycles, sorted by heel-strike time. `grf_bw` maps "left"/"right" to vertical GRF in BW."""
    cycles = [c for side in SIDES
              for c in leg_cycles(side, time, grf_bw[side], force_threshold_bw, min_stance_s, min_flight_s)]
    return sorted(cycles, key=lambda c: (c.start_s, c.side))


def skip_cycles(cycles: list[GaitCycle], skip_first: int, skip_last: int) -> list[GaitCycle]:
    """Drop the first `skip_first` and last `skip_last` cycles of the time-sorted list (SCONE's convention)."""
    if len(cycles) <= skip_first + skip_last:
        return []
    return cycles[skip_first:len(cycles) - skip_last]


def normalize_cycle(time: np.ndarray, values: np.ndarray, cycle: GaitCycle, n_points: int = N_POINTS) -> np.ndarray:
    """`values` sampled at 0..100 % of `cycle` by linear interpolation in time."""
    t = cycle.start_s + np.linspace(0.0, 1.0, n_points) * cycle.duration_s
    return np.interp(t, time, values)
