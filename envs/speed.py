"""Target speed as a schedule of steps and ramps, and the controller that follows it (a speed family).

A schedule is written as one line, `SPEED[@TIME[~RAMP]],...` (docs/ENV.md, "Speed schedules"):

    1.2                        a constant 1.2 m/s (the plain `--speed 1.2`)
    0.8@0,1.2@10,0.8@20        steps: 0.8 m/s from 0 s, 1.2 m/s from 10 s, 0.8 m/s from 20 s
    0.8@0,1.2@10~2,0.8@20~2    ramps: from 10 s the target moves linearly to 1.2 m/s, reaching it at 12 s, ...

The first entry holds from 0 s (its `@0` may be left out); each later entry starts at its time a ramp of RAMP
seconds (0 or none: a step) from the target in force to its speed. Entries come in time order and a change
starts after the previous ramp has ended. `SpeedSchedule.at(t)` of a constant schedule is the speed itself
(the same float), so an env given a constant schedule computes exactly what the plain target speed gives.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import cached_property

from reflexdsl.limits import MAX_SPEED_M_S, finite

_TOLERANCE_S = 1e-9  # a change at 10 s applies from the control step at 10 s, not one step late
_ENTRY = re.compile(r"^\s*([^@~\s]+)\s*(?:@\s*([^@~\s]+)\s*(?:~\s*([^@~\s]+)\s*)?)?$")


@dataclass(frozen=True)
class SpeedChange:
    """From `start_s` the target moves linearly to `speed` over `ramp_s` seconds (0: at once)."""

    start_s: float
    speed: float
    ramp_s: float = 0.0

    @property
    def end_s(self) -> float:
        return self.start_s + self.ramp_s


@dataclass(frozen=True)
class SpeedSchedule:
    """The target speed over an episode: the first change is the starting speed (at 0 s, no ramp)."""

    changes: tuple[SpeedChange, ...]

    def __post_init__(self) -> None:
        problem = schedule_problem(self.changes)
        if problem:
            raise ValueError(problem)

    @classmethod
    def constant(cls, speed: float) -> SpeedSchedule:
        return cls((SpeedChange(0.0, speed),))

    @classmethod
    def parse(cls, text: str) -> SpeedSchedule:
        """A schedule from its one-line form; ValueError saying which entry is wrong."""
        if not isinstance(text, str) or not text.strip():
            raise ValueError("a speed profile is SPEED[@TIME[~RAMP]],..., e.g. 0.8@0,1.2@10~2,0.8@20~2")
        changes = []
        for k, entry in enumerate(text.split(",")):
            match = _ENTRY.match(entry)
            if match is None:
                raise ValueError(f"speed profile entry {k + 1} {entry.strip()!r} is not SPEED[@TIME[~RAMP]] "
                                 "(e.g. 1.2@10~2: from 10 s, ramp to 1.2 m/s over 2 s)")
            speed, start, ramp = (_number(match.group(i), k, what) for i, what in
                                  ((1, "speed"), (2, "time"), (3, "ramp")))
            if start is None and k > 0:
                raise ValueError(f"speed profile entry {k + 1} {entry.strip()!r} needs its time: SPEED@TIME")
            changes.append(SpeedChange(0.0 if start is None else start, speed, 0.0 if ramp is None else ramp))
        return cls(tuple(changes))

    @classmethod
    def of(cls, value) -> SpeedSchedule:
        """A schedule from a schedule, a number (constant) or a profile string."""
        if isinstance(value, SpeedSchedule):
            return value
        if isinstance(value, str):
            return cls.parse(value)
        return cls.constant(value)

    @cached_property  # read every env step
    def is_constant(self) -> bool:
        return all(c.speed == self.changes[0].speed for c in self.changes)

    @property
    def initial(self) -> float:
        return self.changes[0].speed

    @property
    def speeds(self) -> tuple[float, float]:
        """(lowest, highest) target speed."""
        values = [c.speed for c in self.changes]
        return min(values), max(values)

    @property
    def end_s(self) -> float:
        """When the last change has ended."""
        return self.changes[-1].end_s

    def at(self, t: float) -> float:
        """The target speed at time `t` (s)."""
        changes = self.changes
        speed = changes[0].speed
        for change in changes[1:]:
            since = t - change.start_s + _TOLERANCE_S
            if since < 0:
                break
            if change.ramp_s > 0 and since < change.ramp_s:
                return speed + (change.speed - speed) * (since - _TOLERANCE_S) / change.ramp_s
            speed = change.speed
        return speed

    def text(self) -> str:
        """The one-line form (parse(text()) == self)."""
        parts = []
        for k, c in enumerate(self.changes):
            part = f"{c.speed:g}" if k == 0 and len(self.changes) == 1 else f"{c.speed:g}@{c.start_s:g}"
            parts.append(part + (f"~{c.ramp_s:g}" if c.ramp_s > 0 else ""))
        return ",".join(parts)

    def check_within(self, duration_s: float, lo: float | None = None, hi: float | None = None,
                     what: str = "the controller's speed range") -> None:
        """ValueError if a change starts at or beyond `duration_s`, or a speed lies outside [lo, hi]."""
        for k, c in enumerate(self.changes[1:], start=2):
            if c.end_s >= duration_s - _TOLERANCE_S:
                raise ValueError(f"speed profile entry {k} {'ends its ramp' if c.ramp_s else 'starts'} at "
                                 f"{c.end_s:g} s, not before the end of the {duration_s:g}-s walk")
        low, high = self.speeds
        if (lo is not None and low < lo - 1e-12) or (hi is not None and high > hi + 1e-12):
            raise ValueError(f"the speed profile spans {low:g}–{high:g} m/s, outside {what} "
                             f"[{lo:g}, {hi:g}] m/s")


def _number(text: str | None, k: int, what: str) -> float | None:
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"speed profile entry {k + 1}: the {what} {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"speed profile entry {k + 1}: the {what} {text!r} is not a finite number")
    return value


def schedule_problem(changes) -> str | None:
    """What is wrong with a sequence of changes (None: nothing)."""
    if not isinstance(changes, tuple) or not changes or not all(isinstance(c, SpeedChange) for c in changes):
        return "a speed schedule is a non-empty tuple of SpeedChange"
    for k, c in enumerate(changes, start=1):
        for value in (c.start_s, c.speed, c.ramp_s):
            if not (isinstance(value, int | float) and finite(value)):
                return f"speed profile entry {k}: {value!r} is not a finite number"
        if not 0 < c.speed <= MAX_SPEED_M_S:
            return f"speed profile entry {k}: the speed {c.speed:g} m/s is outside (0, {MAX_SPEED_M_S:g}]"
        if c.ramp_s < 0:
            return f"speed profile entry {k}: the ramp {c.ramp_s:g} s is negative"
    first = changes[0]
    if first.start_s != 0 or first.ramp_s != 0:
        return "the first speed profile entry is the starting speed: at 0 s, without a ramp (e.g. 0.8@0)"
    for k in range(1, len(changes)):
        before, c = changes[k - 1], changes[k]
        if c.start_s < before.end_s - _TOLERANCE_S or c.start_s <= before.start_s:
            return (f"speed profile entry {k + 1} starts at {c.start_s:g} s, before entry {k} has "
                    f"{'ended its ramp' if before.ramp_s else 'started'} ({before.end_s:g} s): entries go in time "
                    "order, one change at a time")
    return None


# A training env's target drawn per episode (`speed_range`, `speed_changes`; docs/ENV.md, "Random targets")
CHANGE_DEFAULTS = {"probability": 0.5, "count": 2, "ramp_probability": 0.5, "ramp_s": (0.5, 3.0)}
MAX_CHANGES = 20
MIN_SEGMENT_S = 0.5  # the mean time between drawn changes
_SPEED_DIGITS, _TIME_DIGITS = 4, 3  # drawn speeds and times are rounded (the schedule's text() then is exact)


def _pair(name: str, value, lo: float, hi: float, unit: str, lo_open: bool = False) -> tuple[float, float]:
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise ValueError(f"{name} must be [low, high] in {unit}, got {value!r}")
    for v in value:
        if not (isinstance(v, int | float) and finite(v)):
            raise ValueError(f"{name} must be [low, high], two finite numbers of {unit}, got {value!r}")
    low, high = float(value[0]), float(value[1])
    if not ((lo < low) if lo_open else (lo <= low)) or not low <= high <= hi:
        bound = f"{lo:g} {'<' if lo_open else '<='} low <= high" + (f" <= {hi:g}" if math.isfinite(hi) else "")
        raise ValueError(f"{name} must be [low, high] with {bound} {unit}, got {value!r}")
    return low, high


def check_speed_range(name: str, value) -> None:
    """ValueError unless `value` is None or [low, high] m/s inside (0, MAX_SPEED_M_S]."""
    if value is not None:
        _pair(name, value, 0.0, MAX_SPEED_M_S, "m/s", lo_open=True)


def check_speed_changes(name: str, value) -> None:
    """ValueError unless `value` is None or a mapping of CHANGE_DEFAULTS' keys with values in their ranges."""
    if value is None:
        return
    if not isinstance(value, dict):
        raise ValueError(f"{name} must be an object with keys {', '.join(CHANGE_DEFAULTS)}, got {value!r}")
    for key, item in value.items():
        if key not in CHANGE_DEFAULTS:
            raise ValueError(f"{name}: unknown key {key!r} (known: {', '.join(CHANGE_DEFAULTS)})")
        where = f"{name}[{key!r}]"
        if key == "count":
            if isinstance(item, bool) or not isinstance(item, int) or not 1 <= item <= MAX_CHANGES:
                raise ValueError(f"{where} must be a whole number in [1, {MAX_CHANGES}], got {item!r}")
        elif key == "ramp_s":
            _pair(where, item, 0.0, math.inf, "s")
        elif isinstance(item, bool) or not isinstance(item, int | float) or not 0 <= item <= 1:
            raise ValueError(f"{where} must be a probability in [0, 1], got {item!r}")


@dataclass(frozen=True)
class SpeedDraw:
    """Each episode's target, drawn at its reset: a starting speed uniform in [low, high] (m/s); with
    `changes`, with probability `probability` a schedule of `count` changes instead, change k (1..count) starting
    at k·L ± L/5 (L = duration / (count + 1), uniform), to a speed uniform in [low, high], a ramp with
    probability `ramp_probability` (its length uniform in `ramp_s`), else a step. Speeds are rounded to 1e-4 m/s
    and times to 1 ms."""

    low: float
    high: float
    duration_s: float
    changes: dict | None = None  # CHANGE_DEFAULTS filled in; None: a constant target per episode

    @classmethod
    def of(cls, speed_range, speed_changes, duration_s: float) -> SpeedDraw | None:
        """The draw of an env's `speed_range` and `speed_changes` (None without a range); ValueError for a bad
        value, changes without a range, or ramps that do not fit between the changes of a `duration_s` episode."""
        check_speed_range("speed_range", speed_range)
        check_speed_changes("speed_changes", speed_changes)
        if speed_range is None:
            if speed_changes is not None:
                raise ValueError("speed_changes draws changes of the target within speed_range: give speed_range too")
            return None
        changes = None
        if speed_changes is not None:
            changes = {**CHANGE_DEFAULTS, **speed_changes}
            changes["ramp_s"] = tuple(float(v) for v in changes["ramp_s"])
            segment = duration_s / (changes["count"] + 1)
            if segment < MIN_SEGMENT_S:
                raise ValueError(f"speed_changes: {changes['count']} changes do not fit a {duration_s:g}-s episode "
                                 f"(at least {MIN_SEGMENT_S:g} s between changes)")
            if changes["ramp_probability"] > 0 and changes["ramp_s"][1] > segment / 2:
                raise ValueError(f"speed_changes: ramps up to {changes['ramp_s'][1]:g} s do not fit "
                                 f"{changes['count']} changes in a {duration_s:g}-s episode (at most "
                                 f"{segment / 2:g} s: half the {segment:g} s between changes)")
        return cls(float(speed_range[0]), float(speed_range[1]), float(duration_s), changes)

    def check_family(self, family) -> None:
        """ValueError for a range outside the knots of a speed family of several knots."""
        if family is not None and family.varies:
            lo, hi = family.speed_range
            if self.low < lo - 1e-12 or self.high > hi + 1e-12:
                raise ValueError(f"speed_range [{self.low:g}, {self.high:g}] m/s lies outside the knots of the speed "
                                 f"family {family.path} [{lo:g}, {hi:g}] m/s")

    def _speed(self, rng) -> float:
        value = round(self.low + (self.high - self.low) * float(rng.random()), _SPEED_DIGITS)
        return min(max(value, self.low), self.high)

    def draw(self, rng) -> SpeedSchedule:
        """One episode's target from `rng` (a numpy Generator): the start speed, then (with changes) one coin and
        four numbers per change, always in that order."""
        start = self._speed(rng)
        c = self.changes
        if c is None or not float(rng.random()) < c["probability"]:
            return SpeedSchedule.constant(start)
        segment = self.duration_s / (c["count"] + 1)
        changes = [SpeedChange(0.0, start)]
        for k in range(1, c["count"] + 1):
            at = round(k * segment + (float(rng.random()) - 0.5) * 2 * segment / 5, _TIME_DIGITS)
            ramp = c["ramp_s"][0] + (c["ramp_s"][1] - c["ramp_s"][0]) * float(rng.random())
            is_ramp = float(rng.random()) < c["ramp_probability"]
            changes.append(SpeedChange(at, self._speed(rng), round(ramp, _TIME_DIGITS) if is_ramp else 0.0))
        return SpeedSchedule(tuple(changes))


class SpeedFollower:
    """Puts a walker's controller on the parameters of its speed family at the current target speed.

    `family` is a `reflexdsl.lang.tools.paramfile.ParamFamily` (None, or one of one speed: nothing to follow). With
    the family's `transition_rate` (m/s per s) the controller's speed moves toward the target at most that fast
    (slowing down at most `deceleration_rate`, when the family gives one), so a step of the target becomes a ramp
    of the parameters; without one it is the target. `params_at(t)`, called
    once per control step in time order, returns the kernel's parameter vector when the controller's speed differs
    from the one last returned, else None: a constant target never touches the kernel after the reset.
    """

    def __init__(self, schedule: SpeedSchedule, family=None):
        self.schedule = schedule
        self.family = family
        self.active = family is not None and family.varies and not schedule.is_constant
        self.rate = getattr(family, "transition_rate", None)
        self.down_rate = getattr(family, "deceleration_rate", None) or self.rate  # slowing down, if it differs
        self._speed: float | None = None
        self._time = 0.0

    def reset(self) -> None:
        self._speed = self.schedule.initial
        self._time = 0.0

    @property
    def speed(self) -> float | None:
        """The speed the controller's parameters are at."""
        return self._speed

    def params_at(self, t: float):
        if not self.active:
            return None
        target = self.schedule.at(t)
        speed = target
        if self.rate is not None and self._speed is not None:
            elapsed = max(t - self._time, 0.0)
            speed = min(max(target, self._speed - self.down_rate * elapsed), self._speed + self.rate * elapsed)
        self._time = t
        if speed == self._speed:
            return None
        self._speed = speed
        return self.family.vector(speed)


TRACKING_AFTER_S = 3.0  # the bar's "3 s after each change"
TRACKING_WINDOW_S = 2.0  # the realized speed there: the COM's mean speed over this window, centred (≥ one stride)


def tracking(schedule: SpeedSchedule, time, com_x, after_s: float = TRACKING_AFTER_S,
             window_s: float = TRACKING_WINDOW_S) -> list[dict]:
    """How a walk followed each change of `schedule`: for every change after the first, the target and the
    realized speed `after_s` seconds after the change has ended (a ramp: its end), the realized speed being the
    COM's mean forward speed over the `window_s` window centred there, from the recorded `time` and `com_x`
    (one row per control step). A walk that ended before the window's end has realized None."""
    import numpy as np

    time, com_x = np.asarray(time, dtype=float), np.asarray(com_x, dtype=float)
    out = []
    for change in schedule.changes[1:]:
        at = change.end_s + after_s
        lo, hi = at - window_s / 2, at + window_s / 2
        realized = None
        step = float(time[1] - time[0]) if len(time) > 1 else 0.0
        if len(time) > 1 and time[-1] >= hi - step - 1e-9:  # the last row is one step before the walk's end
            i = int(np.searchsorted(time, lo - 1e-9))
            j = min(int(np.searchsorted(time, hi - 1e-9)), len(time) - 1)
            realized = float((com_x[j] - com_x[i]) / (time[j] - time[i]))
        target = schedule.at(at)
        out.append({"change_s": change.start_s, "ramp_s": change.ramp_s, "at_s": at, "target": target,
                    "realized": realized, "error": None if realized is None else realized - target})
    return out
