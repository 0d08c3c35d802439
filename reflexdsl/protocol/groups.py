"""What the report and its figures share: the finished episodes grouped per controller and condition (Group,
collect), the entry each figure gives the report (FigureEntry), and picking groups by condition."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .cache import Cache, CacheState
from .episodes import Plan, ResolvedController
from .spec import Condition

__all__ = ["FigureEntry", "Group", "collect"]


# ------------------------------------------------------------------ aggregation
@dataclass
class Group:
    """One controller under one condition: its finished episodes, in start order."""

    rc: ResolvedController
    condition: Condition
    keys: list[str]
    results: list[dict] = field(default_factory=list)

    @property
    def speed(self) -> float:
        return self.rc.controller.speed

    @property
    def method(self) -> str:
        return self.rc.controller.method

    @property
    def label(self) -> str:
        return self.rc.label

    @property
    def complete(self) -> bool:
        return len(self.results) == len(self.keys)

    def outcome(self, key: str) -> list[float]:
        return [float(r[key]) for r in self.results]

    def metric(self, key: str) -> list[float]:
        return [float(r["metrics"][key]) for r in self.results if r.get("metrics") and r["metrics"].get(key) is not None]

    def survived(self) -> str:
        return f"{sum(not r['fell'] for r in self.results)}/{len(self.keys)}"

    def speed_errors(self) -> list[float]:
        return [abs(r["speed_m_s"] - self.speed) for r in self.results]

    def rms(self, slot: str) -> list[float]:
        return [r["residual_rms"][slot] for r in self.results if slot in r.get("residual_rms", {})]

    def slots(self) -> list[str]:
        return list(dict.fromkeys(s for r in self.results for s in r.get("residual_rms", {})))

    def why_no_gait(self) -> str | None:
        """Why no gait metric exists (every start fell or was too short), or None."""
        if not self.results:
            return "not run yet"
        if any(r.get("metrics") for r in self.results):
            return None
        r = self.results[0]
        fell = f"fell at {r['survived_s']:.2f} s; " if r["fell"] else ""
        return fell + (r.get("analysis_error") or "no gait cycles")

    def mean_metrics(self) -> dict[str, Any]:
        """The means of the gait metrics over the analysed starts (for the bar figures)."""
        keys = {k for r in self.results if r.get("metrics") for k, v in r["metrics"].items()
                if isinstance(v, int | float) and not isinstance(v, bool)}
        out: dict[str, Any] = {"label": self.label, "target_speed_m_s": self.speed}
        for k in sorted(keys):
            values = self.metric(k)
            out[k] = float(np.mean(values)) if values else None
        return out


def collect(plan: Plan, out_dir, state: CacheState | None = None) -> dict[tuple[int, str], Group]:
    """The plan's episodes by controller and condition, with the verified results the cache holds (`state`, a
    scan of it; a damaged record counts as not finished)."""
    if state is None:
        state = Cache(out_dir).scan(plan.episodes)
    groups: dict[tuple[int, str], Group] = {}
    for e in plan.episodes:
        g = groups.setdefault((e.controller, e.condition),
                              Group(plan.controllers[e.controller], plan.protocol.condition(e.condition), []))
        g.keys.append(e.key)
        result = state.results.get(e.key)
        if result is not None:
            g.results.append(result)
    return groups


def _nominal_condition(plan: Plan) -> Condition | None:
    return next((c for c in plan.protocol.conditions if c.experiment == "nominal"), None)


def _experiment_groups(plan, groups, experiment: str) -> list[Group]:
    return [g for g in groups.values() if g.condition.experiment == experiment]


CURVES_TITLE = "Learning curves"  # the figure of the controllers' training runs (figures.learning_curves)


@dataclass
class FigureEntry:
    title: str
    file: str | None  # relative to the run folder; None when it could not be drawn
    caption: str
    video: bool = False
