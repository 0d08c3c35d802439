"""The reflex walker: MuJoCo physics, sensors, delay-buffered reflex kernel and gait phases in one control loop.

One `Walker` drives one `MjData` of one body (envs/model.py `Body`, from its description). A control step (5 ms
by default) reads the sensors, advances the gait state machine, asks the compiled kernel (or the caller, in direct
mode) for the body's muscle excitations, and integrates
`substeps` physics steps. The Gymnasium env and the optimizer both run this loop; neither re-implements it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

import reflexdsl

from .gait_phase import GaitStateMachine, GaitThresholds
from .model import Body, body_of
from .recorder import Recorder

MAX_ABS_QVEL = 1e3  # rad/s or m/s: anything faster is an exploded simulation
_TIME_TOLERANCE_S = 1e-9  # far below a physics step, far above float rounding of t
_BAD_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL)


@dataclass
class Push:
    """A backward force pulse on the torso COM (the paper's §4.5): `force_N` for `duration_s` from `start_s`,
    repeated every `period_s` when given."""

    force_N: float
    start_s: float = 3.0
    duration_s: float = 0.1
    period_s: float | None = None

    def __post_init__(self) -> None:
        if not (self.force_N >= 0 and math.isfinite(self.force_N)):
            raise ValueError(f"push force must be a non-negative number of newtons, got {self.force_N}")
        if self.start_s < 0 or self.duration_s <= 0:
            raise ValueError("push start must be >= 0 s and duration > 0 s")
        if self.period_s is not None and self.period_s <= self.duration_s:
            raise ValueError("push period must be longer than its duration")

    def active(self, t: float) -> bool:
        # the tolerance keeps a pulse on whole control steps: 1.3 s must not read as 1.2999999 (one step late)
        since = t - self.start_s + _TIME_TOLERANCE_S
        if since < 0:
            return False
        if self.period_s is not None:
            since = math.fmod(since, self.period_s)
        return since < self.duration_s


@dataclass
class InitialState:
    """The body's walking initial state (its description's `initial_state`) and how a reset perturbs it."""

    offsets: dict[str, float] = field(default_factory=dict)  # rad, added to position coordinates
    pelvis_height_offset: float = 0.0  # m, added to "feet just touching"
    position_noise: float = 0.0  # rad, std of Gaussian noise on leg/pelvis-tilt positions
    velocity_noise: float = 0.0  # rad/s (and m/s), std of Gaussian noise on velocities
    swap_legs: bool = False  # start with the left leg in stance instead of the right
    velocity_offsets: dict[str, float] = field(default_factory=dict)  # added to velocities (rad/s, m/s)

    def check(self, body: Body) -> None:
        """ValueError naming an offset coordinate the body does not have (positions: its pitch and leg DOFs)."""
        unknown = sorted(set(self.offsets) - set(body.leg_dofs) - {body.pitch_coordinate})
        unknown += sorted(set(self.velocity_offsets) - set(body.coordinates))
        if unknown:
            raise ValueError(f"unknown initial-state offset coordinate(s): {', '.join(unknown)}")


def push_force(pushes: list[Push] | tuple[Push, ...], t: float) -> float:
    """The total force of the pushes active at time `t` (N)."""
    return sum(p.force_N for p in pushes if p.active(t))


def strength_of(weakness: dict[str, float] | None, body: Body) -> np.ndarray:
    """Fmax scale per muscle (the body's muscle order) from {muscle: scale}; ValueError for an unknown muscle."""
    strength = np.ones(body.n_muscles)
    for name, scale in (weakness or {}).items():
        if name not in body.muscle_names:
            raise ValueError(f"unknown muscle {name!r}")
        strength[body.muscle_names.index(name)] = scale
    return strength


def check_kernel(kernel, control_dt: float, body: Body) -> None:
    """ValueError unless `kernel` (or None) drives the body's muscles at the control step."""
    if kernel is not None and tuple(kernel.muscles) != body.muscle_names:
        raise ValueError(f"the kernel's muscles ({', '.join(kernel.muscles[:3])}, ...) are not body {body.name}'s "
                         f"in its order ({', '.join(body.muscle_names[:3])}, ...)")
    if kernel is not None and abs(kernel.dt - control_dt) > 1e-12:
        raise ValueError(f"kernel compiled for dt = {kernel.dt} s, walker control step is {control_dt} s")


def substeps_of(model: mujoco.MjModel, control_dt: float) -> int:
    """Physics steps per control step; ValueError unless whole."""
    substeps = control_dt / model.opt.timestep
    if abs(substeps - round(substeps)) > 1e-9:
        raise ValueError("the control step must be a whole number of physics steps")
    return int(round(substeps))


def reset_state(h: Body, model: mujoco.MjModel, data: mujoco.MjData, init: InitialState, target_speed: float,
                rng: np.random.Generator | None) -> np.ndarray:
    """Put `data` in `init`'s walking initial state (noise drawn from `rng`, if any), forward; returns the
    initial muscle activations (also the controls)."""
    m, d = model, data
    init.check(h)
    mujoco.mj_resetData(m, d)
    coordinates, muscles = h.coordinates, h.muscle_names
    q, qd, act, keyframe = h.initial_state()
    for name, offset in init.offsets.items():
        q[coordinates.index(name)] += offset
    if rng is not None and (init.position_noise > 0 or init.velocity_noise > 0):
        # the trunk pitch and the leg angles; never the root translations
        noisy = [coordinates.index(h.pitch_coordinate)] + list(range(3, len(coordinates)))
        q[noisy] += rng.normal(0.0, init.position_noise, len(noisy))
        qd += rng.normal(0.0, init.velocity_noise, len(coordinates))
    if init.swap_legs:  # last, as in the reference gym: the swapped start mirrors the offset start
        q, qd, act = _swap(coordinates, q, h.legs), _swap(coordinates, qd, h.legs), _swap(muscles, act, h.legs)
    forward, vertical = coordinates.index(h.forward_coordinate), coordinates.index(h.description.root.vertical)
    qd[forward] = target_speed
    for name, offset in init.velocity_offsets.items():
        qd[coordinates.index(name)] += offset
    q[forward] = 0.0
    q[vertical] = 0.0
    h.place(m, d, q, qd, keyframe)
    mujoco.mj_kinematics(m, d)
    # "feet just touching": lift the pelvis until the lowest point of the foot contacts rests on the ground
    d.qpos[h.ty_q] = -h.lowest_contact_height(d) + init.pelvis_height_offset
    n = h.n_muscles
    d.act[:n] = act
    d.ctrl[:n] = act
    mujoco.mj_forward(m, d)
    return act


def warning_counts(data: mujoco.MjData) -> list[int]:
    """How often MuJoCo has warned of each of the bad-state warnings (`_BAD_WARNINGS`)."""
    return [data.warning[w].number for w in _BAD_WARNINGS]


def unstable_error(data: mujoco.MjData, time: float, counts_at_reset) -> str:
    """Why a walker whose data MuJoCo reset (its time jumped back) stopped, naming the new warnings."""
    counts = warning_counts(data)
    names = [w.name for k, w in enumerate(_BAD_WARNINGS) if counts[k] > counts_at_reset[k]]
    return f"simulation became unstable at t = {time:.3f} s ({', '.join(names) or 'reset'})"


def exploded_error(time: float) -> str:
    return f"simulation exploded at t = {time:.3f} s (non-finite or runaway state)"


def fall_reason(h: Body, data: mujoco.MjData) -> str:
    """Why a fallen walker fell: which height went below its limit."""
    com, _ = h.com(data)
    fall = h.description.fall
    if com[1] < fall.com_height_min:
        return f"fell: COM height {com[1]:.2f} m < {fall.com_height_min} m"
    return f"fell: {h.description.bodies.trunk} COM height {h.trunk_com_height(data):.2f} m < {fall.trunk_height_min} m"


def _swap(names: tuple[str, ...], values: np.ndarray, legs: tuple[str, str]) -> np.ndarray:
    right, left = (f"_{leg}" for leg in legs)
    index = {n: k for k, n in enumerate(names)}
    out = values.copy()
    for k, n in enumerate(names):
        if n.endswith(right):
            mirror = index[n[:-len(right)] + left]
            out[k], out[mirror] = values[mirror], values[k]
    return out


class Walker:
    """Physics + reflex control loop for one walker.

    `kernel` is a compiled reflexdsl kernel (n_envs = 1), or None when the caller supplies the excitations
    (direct mode); `model` is the body (a `Body`, a registered name or a description path; default: the
    default body); `gait` overrides the gait thresholds, which otherwise follow the kernel's settings.
    """

    def __init__(self, kernel, *, control_dt: float = 0.005, weakness: dict[str, float] | None = None,
                 pushes: list[Push] | tuple[Push, ...] = (), model: Body | str | None = None,
                 gait: GaitThresholds | None = None):
        self.h = body_of(kernel, model)
        self.model = self.h.model
        self.data = mujoco.MjData(self.model)
        self.kernel = kernel
        check_kernel(kernel, control_dt, self.h)
        self.control_dt = control_dt
        self.substeps = substeps_of(self.model, control_dt)
        self.set_strength(strength_of(weakness, self.h))
        self.pushes = list(pushes)
        self.torso = self.h.body["trunk"]
        self._com_z = self.h._com_adr + 2
        fall = self.h.description.fall
        self._fall_com, self._fall_trunk = fall.com_height_min, fall.trunk_height_min
        n = self.h.n_muscles
        if gait is None:
            gait = GaitThresholds.from_mapping(dict(kernel.gait)) if kernel is not None else GaitThresholds()
        self.gait = GaitStateMachine(gait, self.h.leg_length)
        # preallocated sensor arrays, shaped (1, ·) for the batched kernel
        self.sensors = {
            "length": np.zeros((1, n)), "velocity": np.zeros((1, n)), "force": np.zeros((1, n)),
            "trunk_pitch": np.zeros(1), "trunk_pitch_rate": np.zeros(1),
            "dof_pos": np.zeros((1, len(self.h.leg_dofs))), "dof_vel": np.zeros((1, len(self.h.leg_dofs))),
        }
        s = self.sensors
        self._length, self._velocity, self._force = s["length"][0], s["velocity"][0], s["force"][0]
        self._pitch, self._pitch_rate = s["trunk_pitch"], s["trunk_pitch_rate"]
        self._dof_pos, self._dof_vel = s["dof_pos"][0], s["dof_vel"][0]
        self.phase = np.zeros((1, 2), dtype=np.int64)
        self.excitation = np.zeros(n)
        self.prev_excitation = np.zeros(n)
        self._ctrl = self.data.ctrl[:n]  # the muscles' controls, a view for the control step
        self.foot_force = np.zeros((2, 2))
        self.push_active = False
        self.time = 0.0
        self.control_steps = 0
        self.target_speed = math.nan  # m/s, the target in force (reset; a speed schedule's caller updates it)
        self.error: str | None = None
        self.recorder: Recorder | None = None
        self._warning_counts = np.zeros(len(_BAD_WARNINGS), dtype=np.int64)

    def set_controller_params(self, params: np.ndarray) -> None:
        """New kernel parameters mid-episode (a speed family following its target): the kernel's and the gait
        thresholds that follow them; the sensor history and gait phases go on."""
        self.kernel.params = params
        self.gait.thresholds = GaitThresholds.from_mapping(dict(self.kernel.gait))

    def set_strength(self, strength: np.ndarray) -> None:
        """Scale each muscle's Fmax (one value per muscle, 1 = nominal) from now on, the sensors' constants with it."""
        self.strength = np.array(strength, dtype=float)
        self.h.set_strength(self.strength)

    # ------------------------------------------------------------------ reset
    def reset(self, init: InitialState | None = None, target_speed: float = 1.2,
              rng: np.random.Generator | None = None) -> None:
        init = init or InitialState()
        act = reset_state(self.h, self.model, self.data, init, target_speed, rng)
        self.target_speed = float(target_speed)
        self.time = 0.0
        self.control_steps = 0
        self.error = None
        self.excitation[:] = act
        self.prev_excitation[:] = act
        self._warning_counts[:] = warning_counts(self.data)
        if self.kernel is not None:
            self.kernel.reset()
            self.gait.thresholds = GaitThresholds.from_mapping(dict(self.kernel.gait))
        self.gait.reset()
        self._read_sensors()
        if self.recorder is not None:
            self.recorder.clear()

    # ------------------------------------------------------------------ loop
    def _read_sensors(self) -> None:
        h, d = self.h, self.data
        qpos, qvel = d.qpos, d.qvel
        h.muscle_sensors(d, self._length, self._velocity, self._force)
        self._pitch[0] = qpos[h.tilt_q]
        self._pitch_rate[0] = qvel[h.tilt_v]
        self._dof_pos[:] = qpos[h.leg_qpos_slice]
        self._dof_vel[:] = qvel[h.leg_qvel_slice]
        h.foot_forces(d, self.foot_force)

    def _update_phase(self) -> None:
        bw = self.h.body_weight
        (fx_r, fy_r), (fx_l, fy_l) = self.foot_force.tolist()
        load = (math.hypot(fx_r, fy_r) / bw, math.hypot(fx_l, fy_l) / bw)
        right, left = self.gait.update(load, self.h.sagittal_foot_offsets(self.data))
        self.phase[0, 0] = right
        self.phase[0, 1] = left

    def control_step(self, residual: np.ndarray | None = None, excitation: np.ndarray | None = None) -> bool:
        """Advance one control step. Returns False (and sets `error` or leaves it None on a fall) when the
        episode must end: a fall is reported by `fallen()`, a numerical failure by `error`."""
        d = self.data
        self._update_phase()
        self.prev_excitation[:] = self.excitation
        if excitation is not None:
            np.clip(excitation, 0.0, 1.0, out=self.excitation)
        else:
            try:
                u = self.kernel.step(self.sensors, self.phase, residual)
            except reflexdsl.NonFiniteInput as exc:  # the kernel's NaN policy: end the episode, say why
                self.error = f"{exc} at t = {self.time:.3f} s"
                return False
            self.excitation[:] = u[0]
        self._ctrl[:] = self.excitation
        self._apply_pushes()
        if self.recorder is not None:
            self.recorder.record(self, residual)
        mujoco.mj_step(self.model, d, nstep=self.substeps)
        self.control_steps += 1
        self.time = self.control_steps * self.control_dt  # a running sum would drift off the step grid
        if not self._healthy():
            return False
        self._read_sensors()
        return not self.fallen()

    def _apply_pushes(self) -> None:
        if not self.pushes:
            return
        force = push_force(self.pushes, self.time)
        self.data.xfrc_applied[self.torso, 0] = -force  # backward (−x) on the torso COM
        self.push_active = force > 0

    def _healthy(self) -> bool:
        d = self.data
        # MuJoCo answers a bad acceleration by resetting the data (time jumps back) and counting a warning
        if d.time < self.time - 1e-6:
            self.error = unstable_error(d, self.time, self._warning_counts)
            return False
        qvel = d.qvel
        if not (np.dot(qvel, qvel) < MAX_ABS_QVEL ** 2 and math.isfinite(d.qpos.sum())):
            self.error = exploded_error(self.time)
            return False
        return True

    # ------------------------------------------------------------------ readings
    def fallen(self) -> bool:
        d = self.data
        return bool(d.sensordata[self._com_z] < self._fall_com or d.xipos[self.torso, 2] < self._fall_trunk)

    def stop_reason(self) -> str:
        if self.error:
            return self.error
        if self.fallen():
            return fall_reason(self.h, self.data)
        return "completed"

    def com(self) -> tuple[np.ndarray, np.ndarray]:
        return self.h.com(self.data)

    def contact_load(self) -> float:
        """Total ground contact force over body weight (the reward's L_c)."""
        ff = self.foot_force
        return (math.hypot(ff[0, 0], ff[0, 1]) + math.hypot(ff[1, 0], ff[1, 1])) / self.h.body_weight

    def limit_torques(self) -> np.ndarray:
        return self.h.limit_torques(self.data)

    def activations(self) -> np.ndarray:
        return self.data.act[:self.h.n_muscles]
