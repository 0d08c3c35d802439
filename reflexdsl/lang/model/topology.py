"""The validated model of a `.reflex` file: pydantic classes, one per construct.

Source positions travel in `span` fields that are excluded from dumps and from `same_structure`, so a
formatted file and its original compare equal.  `Topology` is what `reflexdsl.load` returns; the
passes (lang/passes/) return new `Topology` objects with defaults filled and sides expanded.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from reflexdsl.lang.diagnostics import Span

GAIT_PHASES = ("EarlyStance", "LateStance", "Liftoff", "Swing", "Landing")
SENSES = ("length", "velocity", "force")
SENSE_FIELDS = {"length": ("KL", "L0"), "velocity": ("KV", "V0"), "force": ("KF", "F0")}
# SCONE's MuscleReflex defaults for an omitted rest value (docs/MODEL.md, "Reflex terms and their defaults"): L0 = 1, V0 = F0 = 0.
DEFAULT_REST = {"length": 1.0, "velocity": 0.0, "force": 0.0}
# The paper (§3.3) clips the length and velocity terms and leaves force signed.
PAPER_CLIP = ("length", "velocity")
GAIT_SETTINGS = ("stance_load_threshold", "swing_load_threshold", "late_stance_threshold",
                 "liftoff_threshold", "landing_threshold")
GAIT_DEFAULTS = {"stance_load_threshold": 0.1, "late_stance_threshold": 0.0, "liftoff_threshold": -1.0,
                 "landing_threshold": 0.0}
TRUNK = "trunk"


class Node(BaseModel):
    model_config = ConfigDict(arbitrary_types_allowed=True, extra="forbid")

    span: Span | None = Field(default=None, exclude=True, repr=False)


class Value(Node):
    """A number as written: `value` is filled (also for `$name` references, once resolved)."""

    value: float | None = None
    const: str | None = None  # `$name` when written as a reference


class Param(Node):
    """A parameter literal `value [~ std] [in [lo, hi]]`.  Bounds make it tunable."""

    value: Value
    std: Value | None = None
    lower: Value | None = None
    upper: Value | None = None

    @property
    def tunable(self) -> bool:
        return self.lower is not None and self.upper is not None


class Duration(Node):
    value: Value
    unit: Literal["ms", "s"] | None = None

    @property
    def seconds(self) -> float:
        assert self.value.value is not None
        return self.value.value * (1e-3 if self.unit == "ms" else 1.0)


class SenseTerm(Node):
    sense: Literal["length", "velocity", "force"]
    gain: Param | None = None
    rest: Param | None = None
    clip: bool | None = None  # None: the file's `clip` default


class PDTerm(Node):
    """Trunk PD in the paper's convention: u = kp·(θ − ref) + kd·θ̇ (θ = delayed pelvis pitch)."""

    kp: Param | None = None
    kd: Param | None = None
    ref: Param | None = None


class Window(Node):
    """SCONE's ConditionalMuscleReflex: outside [min, max] and moving further out, only `const` is output."""

    dof: str
    pos_min: Param | None = None
    pos_max: Param | None = None
    dof_span: Span | None = Field(default=None, exclude=True, repr=False)


class Pathway(Node):
    target: str
    source: str | None = None  # None: the target itself
    senses: list[SenseTerm] = Field(default_factory=list)
    pd: PDTerm | None = None
    const: Param | None = None
    window: Window | None = None
    delay: Duration | None = None
    leg: str | None = None  # filled by the side expansion
    target_span: Span | None = Field(default=None, exclude=True, repr=False)
    source_span: Span | None = Field(default=None, exclude=True, repr=False)

    @property
    def source_name(self) -> str:
        return self.source if self.source is not None else self.target

    def key(self) -> tuple[str, str]:
        return (self.target, self.source_name)


class Block(Node):
    group: str
    pathways: list[Pathway] = Field(default_factory=list)
    group_span: Span | None = Field(default=None, exclude=True, repr=False)


class Group(Node):
    name: str
    phases: list[str]
    phase_spans: list[Span] = Field(default_factory=list, exclude=True, repr=False)


class GaitSetting(Node):
    name: str
    value: Param


class Constant(Node):
    name: str  # with the `$`
    value: float
    unit: Literal["ms", "s"] | None = None


class Slot(Node):
    name: str
    ref: str
    param: str | None = None  # canonical parameter name, bound by the slot-binding pass
    ref_span: Span | None = Field(default=None, exclude=True, repr=False)


class Residual(Node):
    scale: Value | None = None
    slots: list[Slot] = Field(default_factory=list)


class Declared(Node):
    """A list of names with their positions (muscles, legs, dofs, phases)."""

    names: list[str] = Field(default_factory=list)
    spans: list[Span] = Field(default_factory=list, exclude=True, repr=False)


class Topology(Node):
    name: str | None = None
    model: str | None = None
    model_is_file: bool = False  # `model "PATH"`: a body description file, relative to the topology's file
    muscles: Declared | None = None
    legs: Declared | None = None
    symmetric: bool = False
    dofs: Declared | None = None
    phases: Declared | None = None
    groups: list[Group] = Field(default_factory=list)
    gait: list[GaitSetting] = Field(default_factory=list)
    constants: list[Constant] = Field(default_factory=list)
    clip: list[str] | None = None  # None: the paper's default (length, velocity)
    output: tuple[Value, Value] | None = None
    std_factor: Value | None = None
    std_floor: Value | None = None
    blocks: list[Block] = Field(default_factory=list)
    residual: Residual | None = None
    file: str = Field(default="<string>", exclude=True)
    resolved: bool = Field(default=False, exclude=True)
    diagnostics: list[Any] = Field(default_factory=list, exclude=True, repr=False)  # warnings of a valid file  # set by passes.pipeline.resolve after every pass
    source: str | None = Field(default=None, exclude=True, repr=False)
    # where each declaration was written (for "declared twice" and missing-declaration diagnostics)
    decl_spans: dict[str, Span] = Field(default_factory=dict, exclude=True, repr=False)
    # statement order as written: (kind, index into its list, span) — for `fmt`
    statements: list[tuple[str, int, Span | None]] = Field(default_factory=list, exclude=True, repr=False)

    # ---- convenient views (valid after checks) -------------------------------------------------
    @property
    def muscle_names(self) -> list[str]:
        return self.muscles.names if self.muscles else []

    @property
    def leg_names(self) -> list[str]:
        return self.legs.names if self.legs else []

    @property
    def dof_names(self) -> list[str]:
        return self.dofs.names if self.dofs else []

    def group(self, name: str) -> Group | None:
        for g in self.groups:
            if g.name == name:
                return g
        return None

    def pathways(self):
        """(block, pathway) pairs in file order."""
        for block in self.blocks:
            for pathway in block.pathways:
                yield block, pathway

    def dump(self) -> dict[str, Any]:
        """The model as plain data, without positions: equal for a file and its formatted version."""
        return self.model_dump(mode="json")

    def same_structure(self, other: Topology) -> bool:
        return self.dump() == other.dump()
