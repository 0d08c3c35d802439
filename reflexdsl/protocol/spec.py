"""The protocol file: which controllers, which conditions, which starts; read from TOML, checked by pydantic,
every mistake reported as `file:line: message`.

    protocol = load_protocol("protocols/quick.toml")

docs/PROTOCOL.md documents every field. Paths in the file are relative to the current directory, as every
`reflexdsl` command's paths are.
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from reflexdsl.errors import UserError

Method = Literal["residual", "e2e", "dep", "cmaes"]
Experiment = Literal["nominal", "weakness", "push"]
# the paper's names for the four methods (its §4.1), in the order its tables list them
METHOD_NAMES = {"e2e": "E2E-RL", "dep": "DEP-RL", "residual": "Residual-Reflex RL",
                "cmaes": "CMA-ES-optimized reflex"}
METHOD_ORDER = ("e2e", "dep", "residual", "cmaes")
POLICY_METHODS = {"residual": "residual", "e2e": "direct", "dep": "dep"}  # method -> the policy's mode


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Starts(_Strict):
    """The starts every condition runs from: the noise-free start (seed 0, right leg in stance) and `noisy`
    starts with seeds first_seed, first_seed + 1, ... and the given initial-state noise."""

    nominal: bool = True
    noisy: int = Field(0, ge=0)
    first_seed: int = Field(1000, ge=0)
    position_noise: float = Field(0.01, ge=0, allow_inf_nan=False)
    velocity_noise: float = Field(0.05, ge=0, allow_inf_nan=False)
    legs: Literal["right", "left", "random"] = "random"


class Controller(_Strict):
    """A controller at one target speed: a CMA-ES parameter file (method "cmaes") or a trained policy folder."""

    label: str = Field(min_length=1)
    method: Method
    speed: float = Field(gt=0, allow_inf_nan=False)
    params: str | None = None
    topology: str | None = None
    policy: str | None = None
    note: str | None = None  # said in the report when the controller is missing

    @model_validator(mode="after")
    def _sources(self):
        if self.method == "cmaes":
            if self.policy is not None:
                raise ValueError("a cmaes controller is a parameter file; it takes `params`, not `policy`")
            if self.params is None:
                raise ValueError("a cmaes controller needs `params` (a parameter file from `reflexdsl optimize`)")
        elif self.policy is None:
            raise ValueError(f"a {self.method} controller needs `policy` (a policy folder or checkpoint)")
        return self

    @property
    def name(self) -> str:
        return f"{self.label} @ {self.speed:g} m/s"


class PushSpec(_Strict):
    force: float = Field(ge=0, allow_inf_nan=False)  # N, backward on the torso
    start: float = Field(3.0, ge=0, allow_inf_nan=False)  # s
    duration: float = Field(0.1, gt=0, allow_inf_nan=False)  # s
    period: float | None = Field(None, gt=0, allow_inf_nan=False)  # s; repeat every `period`

    @model_validator(mode="after")
    def _period(self):
        if self.period is not None and self.period <= self.duration:
            raise ValueError(f"the push period ({self.period} s) must be longer than its duration ({self.duration} s)")
        return self


class Condition(_Strict):
    """One condition: muscle weakness and/or pushes, for the controllers it names (all by default)."""

    name: str = Field(min_length=1)
    experiment: Experiment = "nominal"
    weakness: dict[str, float] = Field(default_factory=dict)  # muscle (or stem for both legs) -> Fmax scale
    pushes: list[PushSpec] = Field(default_factory=list)
    level: float | None = Field(None, allow_inf_nan=False)  # the sweep's x value (e.g. 0.83); default: weakness
    speeds: list[float] | None = None  # only controllers at these speeds
    methods: list[Method] | None = None  # only controllers of these methods
    noisy: int | None = Field(None, ge=0)  # override [starts].noisy for this condition
    duration_s: float | None = Field(None, gt=0, allow_inf_nan=False)

    @field_validator("weakness")
    @classmethod
    def _weakness(cls, value: dict[str, float]) -> dict[str, float]:
        from reflexdsl.envs.model import MUSCLE_STEMS, MUSCLES

        for muscle, scale in value.items():
            if muscle not in MUSCLES and muscle not in MUSCLE_STEMS:
                raise ValueError(f"unknown muscle {muscle!r}; muscles: {', '.join(MUSCLE_STEMS)} (+ _r/_l)")
            if not (0.0 < scale <= 2.0) or not math.isfinite(scale):
                raise ValueError(f"{muscle}: the strength scale must be in (0, 2] (1 = nominal), got {scale}")
        return value

    def sweep_level(self) -> float | None:
        if self.level is not None:
            return self.level
        scales = set(self.weakness.values())
        return scales.pop() if len(scales) == 1 else (1.0 if not self.weakness else None)

    def muscle_scales(self) -> dict[str, float]:
        """The env's `weakness` argument: per muscle (both legs for a stem), 1.0 entries dropped."""
        from reflexdsl.envs.model import MUSCLES

        out = {}
        for name, scale in sorted(self.weakness.items()):
            for muscle in ([name] if name in MUSCLES else [f"{name}_r", f"{name}_l"]):
                out[muscle] = float(scale)
        return {m: s for m, s in sorted(out.items()) if s != 1.0}


class Video(_Strict):
    """A side-by-side video of every controller at `speed` under one condition (the first `seconds`)."""

    condition: str
    speed: float = Field(1.2, gt=0)
    seconds: float = Field(6.0, gt=0)
    fps: int = Field(20, ge=1, le=60)


class Report(_Strict):
    snapshot_speed: float = Field(1.2, gt=0)  # Fig. 9: controllers at this speed
    filmstrip_condition: str | None = None  # Fig. 13: a push condition, frames at filmstrip_times
    filmstrip_times: list[float] = Field(default_factory=lambda: [2.8, 3.05, 3.4, 3.8, 4.2, 4.6, 5.0, 5.5, 6.0])
    videos: list[Video] = Field(default_factory=list)
    frame_size: tuple[int, int] = (320, 400)  # width, height of a rendered frame (px)


class Protocol(_Strict):
    name: str = Field(min_length=1)
    title: str = ""
    description: str = ""
    duration_s: float = Field(25.0, gt=0, allow_inf_nan=False)
    starts: Starts = Starts()
    controllers: list[Controller] = Field(min_length=1)
    conditions: list[Condition] = Field(min_length=1)
    report: Report = Report()

    @model_validator(mode="after")
    def _unique(self):
        seen: set[tuple[str, float]] = set()
        for c in self.controllers:
            if (c.label, c.speed) in seen:
                raise ValueError(f"two controllers are labelled {c.label!r} at {c.speed:g} m/s")
            seen.add((c.label, c.speed))
        names = [c.name for c in self.conditions]
        for name in names:
            if names.count(name) > 1:
                raise ValueError(f"two conditions are named {name!r}")
        for cond in self.conditions:
            if not any(self.applies(cond, c) for c in self.controllers):
                speeds = ", ".join(f"{v:g}" for v in cond.speeds) if cond.speeds is not None else "any"
                methods = ", ".join(cond.methods) if cond.methods is not None else "any"
                have = ", ".join(sorted({f"{c.method} at {c.speed:g} m/s" for c in self.controllers}))
                raise ValueError(f"condition {cond.name!r} applies to no controller (its speeds: {speeds}; "
                                 f"methods: {methods}; the controllers: {have})")
        for ref in [self.report.filmstrip_condition, *(v.condition for v in self.report.videos)]:
            if ref is not None and ref not in names:
                raise ValueError(f"report: no condition named {ref!r} (conditions: {', '.join(names)})")
        return self

    def condition(self, name: str) -> Condition:
        return next(c for c in self.conditions if c.name == name)

    def applies(self, condition: Condition, controller: Controller) -> bool:
        return ((condition.speeds is None or any(abs(controller.speed - v) < 1e-9 for v in condition.speeds))
                and (condition.methods is None or controller.method in condition.methods))


# ------------------------------------------------------------------ reading, with file:line errors
def load_protocol(path: str | Path) -> Protocol:
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such protocol file", hint="see protocols/quick.toml", exit_code=1)
    if path.suffix != ".toml":
        raise UserError(f"{path}: a protocol file is TOML (.toml)", exit_code=1)
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise UserError(f"{path}: not UTF-8 text (byte {exc.start})", hint="a protocol file is TOML in UTF-8",
                        exit_code=1) from None
    except OSError as exc:
        raise UserError(f"{path}: cannot be read ({exc.strerror})", exit_code=1) from None
    return parse_protocol(text, str(path))


def parse_protocol(text: str, source: str = "<protocol>") -> Protocol:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        message = str(exc)
        match = re.search(r"\(at line (\d+), column \d+\)", message)
        line = int(match.group(1)) if match else 1
        message = re.sub(r"\s*\(at line \d+, column \d+\)", "", message) if match else message
        raise UserError(f"{source}:{line}: {message}", exit_code=1) from None
    try:
        return Protocol.model_validate(data)
    except ValidationError as exc:
        lines = []
        for error in exc.errors():
            loc = tuple(error["loc"])
            where = ".".join(str(p) for p in loc)
            message = error["msg"].removeprefix("Value error, ")
            if error["type"] == "missing":
                message = f"missing field {loc[-1]!r}"
            elif error["type"] == "extra_forbidden":
                message = f"unknown field {loc[-1]!r}"
            lines.append(f"{source}:{locate(text, loc)}: {where + ': ' if where else ''}{message}")
        raise UserError("\n".join(lines), hint="docs/PROTOCOL.md lists every field", exit_code=1) from None


_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?")
_KEY = re.compile(r"^\s*([A-Za-z0-9_\-\"']+)\s*=")


def locate(text: str, loc: tuple) -> int:
    """The 1-based line of the TOML text that `loc` (a pydantic error location) points to: the key's line,
    else the line of the table it sits in, else 1."""
    lines = text.splitlines()
    lo, hi, best, prefix = 0, len(lines), 1, ""
    i = 0
    while i < len(loc):
        part = loc[i]
        if not isinstance(part, str):
            i += 1
            continue
        name = f"{prefix}.{part}" if prefix else part
        index = loc[i + 1] if i + 1 < len(loc) and isinstance(loc[i + 1], int) else None
        header = _find_header(lines, lo, hi, name, index)
        if header is not None:
            best, lo = header + 1, header + 1
            hi = next((k for k in range(lo, len(lines)) if _HEADER.match(lines[k])), len(lines))
            prefix = name
            i += 2 if index is not None else 1
            continue
        key = next((k for k in range(lo, hi) if (m := _KEY.match(lines[k])) and m.group(1).strip("\"'") == part),
                   None)
        if key is not None:
            return key + 1
        return best
    return best


def _find_header(lines: list[str], lo: int, hi: int, name: str, index: int | None) -> int | None:
    count = -1
    for k in range(lo, len(lines)):
        m = _HEADER.match(lines[k])
        if not m or m.group(2) != name:
            continue
        if m.group(1) == "[[":
            count += 1
            if index is None or count == index:
                return k
        elif index is None:
            return k
    return None
