"""Body descriptions: a musculoskeletal model as data (`NAME.body.toml` beside its MJCF source).

A body description answers every question the walker, the env, the recorder, the optimizer and the analysis ask
of a model, by the model's own names: which actuators are the muscles of which leg, which joints are the trunk
pitch and the leg coordinates, which geoms are the feet, how high the COM must stay, where an episode starts, how
muscle readings are normalised. Nothing else in the tree knows which body it is. The language reads only the
muscles, legs and DOFs (its `model NAME` checks); `reflexdsl.envs.model.Body` builds everything else from it.

Imports nothing of the package (core room): the language and the envs both read these files.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from .errors import UserError
from .resources import BODIES_DIR

FORMAT = "reflexdsl-body 1"
SUFFIX = ".body.toml"
MAX_BODY_FILE_BYTES = 1 << 20


# lists in TOML, tuples here: the one lax conversion allowed (a number is never read from a string)
Names = Annotated[tuple[str, ...], Field(strict=False)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class Root(_Strict):
    """The planar root's three coordinates (joint names) and their order in observations and trajectories."""

    forward: str  # the forward translation (m); its velocity is set to the target speed at reset
    vertical: str  # the vertical translation (m): set so that the feet just touch the ground
    pitch: str  # the trunk pitch (rad): the kernel's `trunk_pitch` sensor, the reward's θ
    order: Annotated[tuple[str, str, str], Field(strict=False)]  # e.g. (pitch, forward, vertical)

    @model_validator(mode="after")
    def _order_is_the_three(self):
        if sorted(self.order) != sorted((self.forward, self.vertical, self.pitch)):
            raise ValueError("root.order must list root.forward, root.vertical and root.pitch once each")
        return self


class Bodies(_Strict):
    pelvis: str  # the gait machine's reference: foot x − pelvis COM x
    trunk: str  # pushed (its COM), and the second fall height
    feet: Names  # per leg, in `legs` order: the foot body whose COM the gait machine places


class Contacts(_Strict):
    """The geoms of each foot (per leg, in `legs` order): the ground reaction force is the sum of their contacts."""

    feet: Annotated[tuple[Names, ...], Field(strict=False)]


class Com(_Strict):
    """Sensors (subtreecom, subtreelinvel on the root body) that give the whole-body COM and its velocity."""

    position_sensor: str
    velocity_sensor: str


class Fall(_Strict):
    com_height_min: float = Field(gt=0, lt=5)  # m: whole-body COM below this is a fall
    trunk_height_min: float = Field(gt=0, lt=5)  # m: trunk COM below this is a fall


class MuscleSensors(_Strict):
    """How the kernel's length/velocity/force readings are normalised.

    - "hill": Hill figures per muscle (a JSON file: max_isometric_force, optimal_fiber_length, tendon_slack_length,
      pennation_angle) with the constant-pennation fiber mapping and, when `tendon_strain`, the De Groote et al.
      2016 tendon-strain correction; MuJoCo's force gain is Fmax·cos α0.
    - "mujoco": MuJoCo's own muscle normalisation from the MJCF's actuator figures: L0 = Δlengthrange/Δrange,
      l̃ = range₀ + (l − lengthrange₀)/L0, velocity l/L0 per s, force −F/Fmax with Fmax the actuator's force.
    """

    kind: Literal["hill", "mujoco"]
    figures: str | None = None  # hill: the JSON file (relative to the body file)
    tendon_strain: bool = False

    @model_validator(mode="after")
    def _figures_for_hill(self):
        if self.kind == "hill" and not self.figures:
            raise ValueError("muscle_sensors.kind = 'hill' needs muscle_sensors.figures (a JSON file)")
        return self


class Limits(_Strict):
    """Joint-limit torques per leg DOF (the reward's c_q and the recorder's limit_torque columns).

    - "soft_actuators": actuators `limit_lo_JOINT`/`limit_hi_JOINT` (one-sided springs) plus a `jointlimitfrc`
      sensor `hardlimit_JOINT`;
    - "sensors": only the `jointlimitfrc` sensors `hardlimit_JOINT` (MuJoCo's own joint ranges).
    """

    kind: Literal["soft_actuators", "sensors"]


class InitialStateSource(_Strict):
    """Where an episode starts, with the right leg (the first of `legs`) in stance; noise and offsets go on top.

    `figures_key`: an object of the muscle-sensor figures file with `values` and `velocities` per coordinate and
    `activations` per muscle; or `keyframe`: a keyframe of the MJCF (qpos, qvel, act); or `state_file` (a JSON
    file beside the description, with `state_key` naming an object like the figures' one) on top of a `keyframe`
    for the joints it does not name, e.g. a state recorded from the body's own walk.
    """

    figures_key: str | None = None
    keyframe: str | None = None
    state_file: str | None = None
    state_key: str | None = None

    @model_validator(mode="after")
    def _one_source(self):
        if (self.figures_key is None) == (self.keyframe is None):
            raise ValueError("initial_state needs exactly one of figures_key and keyframe")
        if (self.state_file is None) != (self.state_key is None):
            raise ValueError("initial_state.state_file and state_key go together")
        if self.state_file is not None and self.keyframe is None:
            raise ValueError("initial_state.state_file needs a keyframe for the joints it does not name")
        return self


class Build(_Strict):
    """How a body whose MJCF is not in the repository is made on first use (reflexdsl.envs.build)."""

    recipe: str  # a builder registered in reflexdsl.envs.build (e.g. "assist_sim")
    model: str  # the recipe's model key
    packages: dict[str, str]  # PyPI package -> exact version, installed with --no-deps
    timestep_s: float = Field(gt=0, le=0.01)


class Defaults(_Strict):
    """The shipped controller of this body (files in topologies/), for `gymnasium.make` and the CLI's defaults."""

    topology: str
    params: str | None = None


class Diagram(_Strict):
    """How `reflexdsl render` draws the body's muscles (optional): a short label per muscle stem, and a place per
    stem on the unit square (x from anterior, left, to posterior, right; y from the ankle, 0, to the hip, 1). A
    muscle without a label is drawn by its stem; a body without places for every muscle, on a circle."""

    labels: dict[str, Annotated[str, Field(min_length=1, max_length=12)]] = {}
    positions: dict[str, Annotated[tuple[float, float], Field(strict=False)]] = {}

    @field_validator("positions")
    @classmethod
    def _on_the_square(cls, positions):
        for stem, (x, y) in positions.items():
            if not (0 <= x <= 1 and 0 <= y <= 1):
                raise ValueError(f"{stem}: a place is (x, y) with both in [0, 1], got ({x:g}, {y:g})")
        return positions


class BodyDescription(_Strict):
    format: Literal["reflexdsl-body 1"]
    name: str = Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")
    title: str
    source: str  # where the model and its figures come from (cited in the docs)
    mjcf: str | None = None  # relative to the body file; None when `build` makes it
    build: Build | None = None
    legs: Annotated[tuple[str, str], Field(strict=False)]
    muscles: Names  # per-leg muscle stems, in the kernel's (and actuators') order
    actuator: str = "{muscle}_{leg}"
    dofs: Names  # per-leg DOF stems the kernel reads (dof_pos/dof_vel)
    joint: str = "{dof}_{leg}"
    leg_length_m: float = Field(gt=0, lt=3)  # the gait machine's length unit (hip→knee + knee→ankle)
    leg_length_source: str
    root: Root
    bodies: Bodies
    contacts: Contacts
    com: Com
    fall: Fall
    muscle_sensors: MuscleSensors
    limits: Limits
    initial_state: InitialStateSource
    defaults: Defaults | None = None
    diagram: Diagram = Diagram()

    @field_validator("muscles", "dofs")
    @classmethod
    def _unique(cls, names):
        if not names or len(set(names)) != len(names):
            raise ValueError("must be a non-empty list of distinct names")
        return names

    @model_validator(mode="after")
    def _consistent(self):
        if (self.mjcf is None) == (self.build is None):
            raise ValueError("give exactly one of mjcf (a file) and [build] (a recipe)")
        if self.legs[0] == self.legs[1]:
            raise ValueError("legs must be two different suffixes")
        for what, per_leg in (("bodies.feet", self.bodies.feet), ("contacts.feet", self.contacts.feet)):
            if len(per_leg) != 2:
                raise ValueError(f"{what} must have one entry per leg ({len(self.legs)})")
        if not math.isfinite(self.leg_length_m):
            raise ValueError("leg_length_m must be finite")
        for what, stems in (("diagram.labels", self.diagram.labels), ("diagram.positions", self.diagram.positions)):
            unknown = sorted(set(stems) - set(self.muscles))
            if unknown:
                raise ValueError(f"{what} names {', '.join(unknown)}, not among the muscles")
        return self

    # ---------------------------------------------------------------- names the rest of the tree asks for
    def muscle_names(self) -> tuple[str, ...]:
        """Actuator names of the muscles: right leg then left, each in `muscles` order (the kernel's order)."""
        return tuple(self.actuator.format(muscle=m, leg=leg) for leg in self.legs for m in self.muscles)

    def leg_coordinates(self) -> tuple[str, ...]:
        return tuple(self.joint.format(dof=d, leg=leg) for leg in self.legs for d in self.dofs)

    def coordinates(self) -> tuple[str, ...]:
        """The observation's and the trajectory's coordinate order: the root's, then each leg's DOFs."""
        return (*self.root.order, *self.leg_coordinates())


def read_body_file(path: str | Path) -> BodyDescription:
    """Read and validate a body description; UserError (exit 1) naming the file and the field otherwise."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"no such body description: {path}", f"a body is a registered name ({', '.join(registered_bodies())}) "
                        f"or a {SUFFIX} file", exit_code=1)
    if path.stat().st_size > MAX_BODY_FILE_BYTES:
        raise UserError(f"{path}: a body description over 1 MiB is refused", exit_code=1)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise UserError(f"{path}: not a TOML body description: {exc}", exit_code=1) from None
    if raw.get("format") != FORMAT:
        raise UserError(f"{path}: not a body description (format must be {FORMAT!r})", exit_code=1)
    try:
        return BodyDescription.model_validate(raw)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "(file)"
        raise UserError(f"{path}: {where}: {first['msg']}", exit_code=1) from None


def registered_bodies() -> dict[str, Path]:
    """The bodies shipped with reflexdsl, by name: every `*.body.toml` in the envs' assets."""
    found = {}
    for path in sorted(BODIES_DIR.glob("*" + SUFFIX)):
        try:
            name = tomllib.loads(path.read_text(encoding="utf-8")).get("name")
        except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError):
            name = None
        found[name if isinstance(name, str) else path.name[:-len(SUFFIX)]] = path
    return found


def body_path(name_or_path: str | Path) -> Path:
    """A registered body's description file (by its name, case-insensitive), or the path given."""
    text = str(name_or_path)
    bodies = {name.lower(): path for name, path in registered_bodies().items()}
    if text.lower() in bodies:
        return bodies[text.lower()]
    if text.endswith(SUFFIX) or "/" in text:
        return Path(text)
    raise UserError(f"unknown body {text!r}", f"known bodies: {', '.join(registered_bodies())}; or the path of a "
                    f"{SUFFIX} file", exit_code=2)


def load_body_description(name_or_path: str | Path) -> BodyDescription:
    return read_body_file(body_path(name_or_path))
