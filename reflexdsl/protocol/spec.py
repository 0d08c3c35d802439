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
from functools import cached_property
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from reflexdsl.errors import UserError
from reflexdsl.fileio import MiB, read_input
from reflexdsl.limits import (
    MAX_DURATION_S,
    MAX_POSITION_NOISE,
    MAX_PUSH_N,
    MAX_PUSH_TIME_S,
    MAX_SEED,
    MAX_SPEED_M_S,
    MAX_STRENGTH,
    MAX_VELOCITY_NOISE,
    MIN_DURATION_S,
)

Method = Literal["residual", "e2e", "dep", "cmaes"]
Experiment = Literal["nominal", "weakness", "push", "schedule"]
# the paper's names for the four methods (its §4.1), in the order its tables list them
METHOD_NAMES = {"e2e": "E2E-RL", "dep": "DEP-RL", "residual": "Residual-Reflex RL",
                "cmaes": "CMA-ES-optimized reflex"}
METHOD_ORDER = ("e2e", "dep", "residual", "cmaes")
POLICY_METHODS = {"residual": "residual", "e2e": "direct", "dep": "dep"}  # method -> the policy's mode

# what a protocol may ask for, beyond the walker's own bounds (reflexdsl/limits.py): the sizes that the plan,
# the report and its rendering allocate. The paper's protocol is 374 episodes, 9 filmstrip frames, 2 videos
MAX_PROTOCOL_BYTES = 1 * MiB
MAX_EPISODES = 100_000  # episodes of one protocol (each ~1 s of a core and a cached record of ~0.1-1 MB)
MAX_STARTS = 10_000  # noisy starts of one condition
MAX_FRAME_SIZE = (1280, 720)  # the model's offscreen buffer (envs/assets/h0918.xml, <global offwidth offheight>)
MIN_FRAME_SIDE = 32
MAX_FILMSTRIP_FRAMES = 40
MAX_VIDEOS = 20
MAX_FPS = 60
MAX_LABEL, MAX_PATH, MAX_TEXT = 200, 4096, 100_000  # characters

Speed = Annotated[float, Field(gt=0, le=MAX_SPEED_M_S, allow_inf_nan=False)]  # a target speed (m/s)
Duration = Annotated[float, Field(ge=MIN_DURATION_S, le=MAX_DURATION_S, allow_inf_nan=False)]  # an episode (s)
Time = Annotated[float, Field(ge=0, le=MAX_DURATION_S, allow_inf_nan=False)]  # a time in an episode (s)
Label = Annotated[str, Field(min_length=1, max_length=MAX_LABEL)]
PathText = Annotated[str, Field(min_length=1, max_length=MAX_PATH)]


class _Strict(BaseModel):
    # strict: TOML gives real types, so `duration_s = true` or `speed = "1.2"` is a mistake, not a number
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class Starts(_Strict):
    """The starts every condition runs from: the noise-free start (seed 0, right leg in stance) and `noisy`
    starts with seeds first_seed, first_seed + 1, ... and the given initial-state noise."""

    nominal: bool = True
    noisy: int = Field(0, ge=0, le=MAX_STARTS)
    first_seed: int = Field(1000, ge=0, le=MAX_SEED)
    position_noise: float = Field(0.01, ge=0, le=MAX_POSITION_NOISE, allow_inf_nan=False)
    velocity_noise: float = Field(0.05, ge=0, le=MAX_VELOCITY_NOISE, allow_inf_nan=False)
    legs: Literal["right", "left", "random"] = "random"


class Controller(_Strict):
    """A controller at one target speed: a CMA-ES parameter file (method "cmaes") or a trained policy folder."""

    label: Label
    method: Method
    speed: Speed
    params: PathText | None = None
    topology: PathText | None = None
    policy: PathText | None = None
    note: str | None = Field(None, max_length=MAX_TEXT)  # said in the report when the controller is missing
    # its training run's eval.csv (`reflexdsl train`): the report draws the learning curve, so a policy that does
    # not walk yet (or is not shipped yet) shows how far its training is instead of only "missing"
    curve: PathText | None = None

    @model_validator(mode="after")
    def _sources(self):
        if self.method == "cmaes":
            if self.policy is not None:
                raise ValueError("a cmaes controller is a parameter file; it takes `params`, not `policy`")
            if self.curve is not None:
                raise ValueError("a cmaes controller has no training run: `curve` is for policies")
            if self.params is None:
                raise ValueError("a cmaes controller needs `params` (a parameter file from `reflexdsl optimize`)")
        elif self.policy is None:
            raise ValueError(f"a {self.method} controller needs `policy` (a policy folder or checkpoint)")
        return self

    @property
    def name(self) -> str:
        return f"{self.label} @ {self.speed:g} m/s"


class PushSpec(_Strict):
    force: float = Field(ge=0, le=MAX_PUSH_N, allow_inf_nan=False)  # N, backward on the torso
    start: float = Field(3.0, ge=0, le=MAX_PUSH_TIME_S, allow_inf_nan=False)  # s
    duration: float = Field(0.1, gt=0, le=MAX_PUSH_TIME_S, allow_inf_nan=False)  # s
    period: float | None = Field(None, gt=0, le=MAX_PUSH_TIME_S, allow_inf_nan=False)  # s; repeat every `period`

    @model_validator(mode="after")
    def _period(self):
        if self.period is not None and self.period <= self.duration:
            raise ValueError(f"the push period ({self.period} s) must be longer than its duration ({self.duration} s)")
        return self


class Condition(_Strict):
    """One condition: muscle weakness and/or pushes, for the controllers it names (all by default)."""

    name: Label
    experiment: Experiment = "nominal"
    weakness: dict[str, float] = Field(default_factory=dict)  # muscle (or stem for both legs) -> Fmax scale
    pushes: list[PushSpec] = Field(default_factory=list, max_length=100)
    level: float | None = Field(None, gt=0, le=MAX_STRENGTH, allow_inf_nan=False)  # the sweep's x (e.g. 0.83)
    speeds: list[Speed] | None = Field(None, max_length=100)  # only controllers at these speeds
    methods: list[Method] | None = None  # only controllers of these methods
    noisy: int | None = Field(None, ge=0, le=MAX_STARTS)  # override [starts].noisy for this condition
    duration_s: Duration | None = None
    # experiment "schedule": the target speed over the episode (envs/speed.py), e.g. "0.8@0,1.2@10~2,0.8@20~2";
    # it applies to the controllers at its starting speed
    speed_profile: str | None = Field(None, min_length=1, max_length=MAX_LABEL)

    @field_validator("speed_profile")
    @classmethod
    def _speed_profile(cls, value: str | None) -> str | None:
        if value is None:
            return None
        from reflexdsl.envs.speed import SpeedSchedule

        return SpeedSchedule.parse(value).text()  # ValueError: the entry that is wrong

    @model_validator(mode="after")
    def _schedule_experiment(self):
        if (self.experiment == "schedule") != (self.speed_profile is not None):
            raise ValueError("a speed_profile goes with experiment = \"schedule\", and a schedule needs one")
        return self

    @cached_property
    def schedule(self):
        """The condition's SpeedSchedule (None: the controller's constant speed); parsed once, as `applies` asks
        for it per controller."""
        if self.speed_profile is None:
            return None
        from reflexdsl.envs.speed import SpeedSchedule

        return SpeedSchedule.parse(self.speed_profile)

    @field_validator("weakness")
    @classmethod
    def _weakness(cls, value: dict[str, float]) -> dict[str, float]:
        from reflexdsl.envs.model import registered_muscles

        MUSCLES, MUSCLE_STEMS = registered_muscles()

        for muscle, scale in value.items():
            if muscle not in MUSCLES and muscle not in MUSCLE_STEMS:
                raise ValueError(f"unknown muscle {muscle!r}; muscles: {', '.join(MUSCLE_STEMS)} (+ _r/_l)")
            if not (0.0 < scale <= MAX_STRENGTH) or not math.isfinite(scale):
                raise ValueError(f"{muscle}: the strength scale must be in (0, {MAX_STRENGTH:g}] (1 = nominal), "
                                 f"got {scale}")
        return value

    def sweep_level(self) -> float | None:
        if self.level is not None:
            return self.level
        scales = set(self.weakness.values())
        return scales.pop() if len(scales) == 1 else (1.0 if not self.weakness else None)

    def muscle_scales(self) -> dict[str, float]:
        """The env's `weakness` argument: per muscle (both legs for a stem), 1.0 entries dropped."""
        from reflexdsl.envs.model import registered_muscles

        MUSCLES = registered_muscles()[0]

        out = {}
        for name, scale in sorted(self.weakness.items()):
            for muscle in ([name] if name in MUSCLES else [f"{name}_r", f"{name}_l"]):
                out[muscle] = float(scale)
        return {m: s for m, s in sorted(out.items()) if s != 1.0}


class Video(_Strict):
    """A side-by-side video of every controller at `speed` under one condition (the first `seconds`)."""

    condition: Label
    speed: Speed = 1.2
    seconds: float = Field(6.0, gt=0, le=MAX_DURATION_S, allow_inf_nan=False)
    fps: int = Field(20, ge=1, le=MAX_FPS)


class Report(_Strict):
    snapshot_speed: Speed = 1.2  # Fig. 9: controllers at this speed
    filmstrip_condition: Label | None = None  # Fig. 13: a push condition, frames at filmstrip_times
    filmstrip_times: list[Time] = Field(default_factory=lambda: [2.8, 3.05, 3.4, 3.8, 4.2, 4.6, 5.0, 5.5, 6.0],
                                        min_length=1, max_length=MAX_FILMSTRIP_FRAMES)
    videos: list[Video] = Field(default_factory=list, max_length=MAX_VIDEOS)
    # width, height of a rendered frame (px); a TOML array, hence a list
    frame_size: list[int] = Field(default_factory=lambda: [320, 400], min_length=2, max_length=2)

    @field_validator("frame_size")
    @classmethod
    def _frame_size(cls, value: list[int]) -> list[int]:
        for side, size, most in zip(("width", "height"), value, MAX_FRAME_SIZE, strict=True):
            if not MIN_FRAME_SIDE <= size <= most:
                raise ValueError(f"the frame {side} must be in [{MIN_FRAME_SIDE}, {most}] px (the renderer's "
                                 f"buffer is {MAX_FRAME_SIZE[0]} x {MAX_FRAME_SIZE[1]}), got {size}")
        return value


class Protocol(_Strict):
    name: Label
    title: str = Field("", max_length=MAX_TEXT)
    description: str = Field("", max_length=MAX_TEXT)
    duration_s: Duration = 25.0
    starts: Starts = Starts()
    controllers: list[Controller] = Field(min_length=1, max_length=1000)
    conditions: list[Condition] = Field(min_length=1, max_length=10_000)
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
        applying = []  # per condition, how many controllers it applies to (counted once, used twice)
        for cond in self.conditions:
            applying.append(sum(self.applies(cond, c) for c in self.controllers))
            if not applying[-1]:
                speeds = ", ".join(f"{v:g}" for v in cond.speeds) if cond.speeds is not None else "any"
                methods = ", ".join(cond.methods) if cond.methods is not None else "any"
                have = ", ".join(sorted({f"{c.method} at {c.speed:g} m/s" for c in self.controllers}))
                raise ValueError(f"condition {cond.name!r} applies to no controller (its speeds: {speeds}; "
                                 f"methods: {methods}; the controllers: {have})")
        for ref in [self.report.filmstrip_condition, *(v.condition for v in self.report.videos)]:
            if ref is not None and ref not in names:
                raise ValueError(f"report: no condition named {ref!r} (conditions: {', '.join(names)})")
        for cond in self.conditions:
            schedule = cond.schedule
            if schedule is not None:
                try:
                    schedule.check_within(cond.duration_s or self.duration_s)
                except ValueError as exc:
                    raise ValueError(f"condition {cond.name!r}: {exc}") from None
        total = 0  # counted, not built: the plan is made only when it fits
        for cond, controllers in zip(self.conditions, applying, strict=True):
            noisy = self.starts.noisy if cond.noisy is None else cond.noisy
            if noisy and self.starts.first_seed + noisy - 1 > MAX_SEED:
                raise ValueError(f"condition {cond.name!r}: the seeds of its {noisy} noisy starts from "
                                 f"{self.starts.first_seed} pass {MAX_SEED} (the largest seed)")
            total += controllers * (noisy + self.starts.nominal)
        if total > MAX_EPISODES:
            raise ValueError(f"{total} episodes: more than the {MAX_EPISODES} one protocol may run (fewer noisy "
                             "starts, conditions or controllers)")
        if total == 0:
            raise ValueError("no episode to run: [starts] has nominal = false and no noisy starts")
        return self

    def condition(self, name: str) -> Condition:
        return next(c for c in self.conditions if c.name == name)

    def applies(self, condition: Condition, controller: Controller) -> bool:
        return ((condition.speeds is None or any(abs(controller.speed - v) < 1e-9 for v in condition.speeds))
                and (condition.methods is None or controller.method in condition.methods)
                and (condition.speed_profile is None  # a schedule starts at its controllers' speed
                     or abs(controller.speed - condition.schedule.initial) < 1e-9))


# ------------------------------------------------------------------ reading, with file:line errors
def load_protocol(path: str | Path) -> Protocol:
    path = Path(path)
    if not path.exists():
        raise UserError(f"{path}: no such protocol file", hint="see protocols/quick.toml", exit_code=1)
    if path.suffix != ".toml":
        raise UserError(f"{path}: a protocol file is TOML (.toml)", exit_code=1)
    data = read_input(path, "protocol file", MAX_PROTOCOL_BYTES)  # a FIFO or a device is refused unread
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise UserError(f"{path}: not UTF-8 text (byte {exc.start})", hint="a protocol file is TOML in UTF-8",
                        exit_code=1) from None
    return parse_protocol(text, str(path))


def parse_protocol(text: str, source: str = "<protocol>") -> Protocol:
    """The protocol in TOML `text`; UserError (exit 1) listing each mistake as `source:line: field: message`."""
    if not isinstance(text, str):
        raise TypeError(f"parse_protocol takes the TOML text as a str, not {type(text).__name__} (a file: "
                        "load_protocol(path))")
    try:
        data = tomllib.loads(text)
    except RecursionError:
        raise UserError(f"{source}: nested too deeply to be a protocol file", exit_code=1) from None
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
