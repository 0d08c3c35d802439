"""The kernel plan: the flat tables a kernel runs on, computed once by lower.py from a resolved topology.

Every pathway literal becomes part of a *term*: one sensor channel read `delay_steps` back, minus a
threshold, optionally clipped at 0, times a gain, added to one target muscle while its group is active
for the target's leg.  Gains and thresholds are indices into an extended value vector
`[params..., fixed values...]`, so assigning a new parameter vector needs no recompile.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from reflexdsl.lang.diagnostics import Diagnostic
from reflexdsl.lang.model.names import ParameterTable
from reflexdsl.lang.model.topology import GAIT_PHASES, SENSES

N_PHASES = len(GAIT_PHASES)
SENSOR_KEYS = ("length", "velocity", "force", "trunk_pitch", "trunk_pitch_rate", "dof_pos", "dof_vel")


@dataclass
class Term:
    target: int  # muscle index in `muscles`
    channel: int  # index in the per-env sensor row
    delay_steps: int
    leg: int
    group: int
    gain: int  # index into the extended value vector
    threshold: int
    clip: bool
    window: int  # window index gating this term, or -1
    kind: str  # "length" | "velocity" | "force" | "kp" | "kd" | "const"
    pathway: int
    gain_name: str
    threshold_name: str | None


@dataclass
class WindowPlan:
    pos_channel: int
    vel_channel: int
    delay_steps: int
    pos_min: int  # extended-vector indices
    pos_max: int
    pathway: int


@dataclass
class PathwayInfo:
    group: str
    phases: list[str]
    leg: str
    target: str
    source: str
    delay_s: float
    delay_steps: int


@dataclass
class KernelPlan:
    name: str
    dt: float
    muscles: tuple[str, ...]
    dofs: tuple[str, ...]
    legs: tuple[str, ...]
    groups: tuple[str, ...]
    group_phases: np.ndarray  # (n_groups, 5) bool
    channels: dict[str, tuple[int, int]]  # sensor key → (offset, width) in the per-env row; "one" included
    n_channels: int
    history: int  # ring length L = max delay steps + 1
    terms: list[Term]
    n_clipped: int  # terms[:n_clipped] are the clipped ones
    windows: list[WindowPlan]
    table: ParameterTable
    fixed_values: np.ndarray  # extended vector = concat(params, fixed_values)
    output: tuple[float, float]
    residual_names: tuple[str, ...]
    residual_params: tuple[str, ...]
    residual_scale: float
    gait: dict[str, tuple[str, int | float]]  # setting → ("param", index) | ("value", v) | ("follows", other)
    pathways: list[PathwayInfo]
    structure_hash: str = ""
    diagnostics: list[Diagnostic] = field(default_factory=list)

    @property
    def n_params(self) -> int:
        return len(self.table.specs)

    def extended(self, params: np.ndarray) -> np.ndarray:
        return np.concatenate([params, self.fixed_values])


def delay_steps(seconds: float, dt: float) -> int:
    """A delay in control steps (rounded: lower warns, W601, when it is not a multiple of dt)."""
    return int(round(seconds / dt))


assert set(SENSES) <= set(SENSOR_KEYS)
