"""Scenario randomization for training (domain randomization): each episode draws its own muscle strengths and
torso pushes.

This is a training option, never part of the paper's protocol: the paper trains at full strength with no pushes and
then tests weakness and pushes without retraining. A randomized policy is reported beside it, clearly separated
(docs/RESULTS.md). The env's `randomize` argument is the JSON mapping of `Randomization.from_mapping`, e.g.

    {"weakness": {"soleus": [0.75, 1.0]}, "weakness_probability": 0.5,
     "push_force_N": [50, 150], "push_probability": 0.5, "push_period_s": 5.0}

A weakened episode draws one scale per named muscle (a stem names both legs) uniformly in its range; a pushed
episode gets one backward torso push of `push_duration_s` at a uniform time in `push_start_s`, repeated every
`push_period_s` (none: a single push), with a force uniform in `push_force_N`.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field

import numpy as np

from reflexdsl.limits import number

from .walker import Push

MIN_SCALE, MAX_SCALE = 0.05, 2.0  # muscle strength scales a randomization may draw
MAX_PUSH_N = 1000.0


def _number(where: str, value, lo: float, hi: float) -> float:
    number(f"randomize: {where}", value)
    if not lo <= value <= hi:
        raise ValueError(f"randomize: {where} must be in [{lo:g}, {hi:g}], got {value!r}")
    return float(value)


def _range(where: str, value, lo: float, hi: float) -> tuple[float, float]:
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise ValueError(f"randomize: {where} must be a range [low, high], got {value!r}")
    low, high = (_number(where, v, lo, hi) for v in value)
    if low > high:
        raise ValueError(f"randomize: {where} must be [low, high] with low <= high, got {list(value)!r}")
    return low, high


def _muscles(name: str, muscles: tuple[str, ...]) -> tuple[str, ...]:
    """The muscles a name selects: one muscle, or a stem naming it on both legs."""
    if name in muscles:
        return (name,)
    both = (f"{name}_r", f"{name}_l")
    if all(m in muscles for m in both):
        return both
    stems = sorted({m.rsplit("_", 1)[0] for m in muscles})
    close = difflib.get_close_matches(name, stems + list(muscles), n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else f" (muscles: {', '.join(stems)}, + _r/_l)"
    raise ValueError(f"randomize: unknown muscle {name!r}{hint}")


@dataclass(frozen=True)
class Randomization:
    weakness: dict[str, tuple[float, float]] = field(default_factory=dict)  # muscle name or stem -> scale range
    weakness_probability: float = 1.0
    push_force_N: tuple[float, float] = (0.0, 0.0)
    push_probability: float = 0.0
    push_start_s: tuple[float, float] = (2.0, 5.0)
    push_duration_s: float = 0.1
    push_period_s: float | None = 5.0

    KEYS = ("weakness", "weakness_probability", "push_force_N", "push_probability", "push_start_s",
            "push_duration_s", "push_period_s")

    @classmethod
    def from_mapping(cls, value, muscles: tuple[str, ...] | None = None) -> Randomization:
        """Validate the env's `randomize` argument (its muscle names against `muscles`, the body's, when given);
        ValueError naming the bad key."""
        if not isinstance(value, dict):
            raise ValueError(f"randomize must be an object with keys {', '.join(cls.KEYS)}, got {value!r}")
        unknown = [k for k in value if k not in cls.KEYS]
        if unknown:
            close = difflib.get_close_matches(str(unknown[0]), cls.KEYS, n=1)
            hint = f"did you mean {close[0]!r}?" if close else f"known: {', '.join(cls.KEYS)}"
            raise ValueError(f"randomize has no key {unknown[0]!r} ({hint})")
        weakness = value.get("weakness", {})
        if not isinstance(weakness, dict):
            raise ValueError(f"randomize: weakness must be an object {{muscle: [low, high]}}, got {weakness!r}")
        ranges = {}
        for name, span in weakness.items():
            if muscles is not None:
                _muscles(str(name), muscles)
            ranges[str(name)] = _range(f"weakness[{name!r}]", span, MIN_SCALE, MAX_SCALE)
        period = value.get("push_period_s", 5.0)
        duration = _number("push_duration_s", value.get("push_duration_s", 0.1), 1e-3, 10.0)
        if period is not None:
            period = _number("push_period_s", period, 1e-3, 1e3)
            if period <= duration:
                raise ValueError("randomize: push_period_s must be longer than push_duration_s")
        out = cls(
            weakness=ranges,
            weakness_probability=_number("weakness_probability", value.get("weakness_probability", 1.0), 0, 1),
            push_force_N=_range("push_force_N", value.get("push_force_N", [0.0, 0.0]), 0.0, MAX_PUSH_N),
            push_probability=_number("push_probability", value.get("push_probability", 0.0), 0, 1),
            push_start_s=_range("push_start_s", value.get("push_start_s", [2.0, 5.0]), 0.0, 1e3),
            push_duration_s=duration, push_period_s=period)
        if out.push_probability > 0 and out.push_force_N[1] == 0:
            raise ValueError("randomize: push_probability > 0 needs push_force_N above 0")
        return out

    def draw(self, rng: np.random.Generator, base_strength: np.ndarray,
             muscles: tuple[str, ...]) -> tuple[np.ndarray, list[Push]]:
        """One episode's muscle strengths (one per muscle of `muscles`, the body's order, starting from
        `base_strength`) and pushes. The draws happen in a fixed order whatever the outcome, so an episode's
        scenario depends only on the rng's state."""
        strength = np.array(base_strength, dtype=float)
        weak = rng.random() < self.weakness_probability
        for name, (low, high) in self.weakness.items():
            scale = rng.uniform(low, high)
            if weak:
                for muscle in _muscles(name, muscles):
                    strength[muscles.index(muscle)] = scale
        pushed = rng.random() < self.push_probability
        force = rng.uniform(*self.push_force_N)
        start = rng.uniform(*self.push_start_s)
        pushes = [Push(force, start, self.push_duration_s, self.push_period_s)] if pushed and force > 0 else []
        return strength, pushes
