"""A musculoskeletal body in MuJoCo: named index arrays and the per-step readings the controller and the env need.

`Body(description)` builds everything from a body description (`NAME.body.toml`, reflexdsl/bodyfile.py): which
actuators are the muscles, which joints are the root and leg coordinates, which geoms are the feet, how muscle
readings are normalised, where an episode starts. Plain `MjModel`/`MjData`, no hidden state: a `Body` holds the
model, precomputed index arrays and the muscle figures; every reading takes the `MjData` it reads. MuJoCo is
z-up; readings are returned in the figures' frame (x forward, y up), so `com_pos()[1]` is the height.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from reflexdsl.bodyfile import BodyDescription, body_path, read_body_file
from reflexdsl.resources import DEFAULT_BODY

from .observation import ObservationLayout

# De Groote et al. 2016 tendon force-strain curve, inverted: strain of a tendon carrying normalized force f.
_TENDON_C1, _TENDON_C2, _TENDON_C3, _TENDON_KT = 0.2, 0.995, 0.25, 35.0


def tendon_strain(force_norm: np.ndarray) -> np.ndarray:
    """Tendon strain at normalized tendon force F/Fmax (De Groote 2016 curve; 4.7 % at F = Fmax)."""
    f = np.maximum(force_norm, 0.0)
    return np.maximum(_TENDON_C2 + np.log((f + _TENDON_C3) / _TENDON_C1) / _TENDON_KT - 1.0, 0.0)


@dataclass(frozen=True)
class MuscleFigures:
    """Hill parameters per muscle, in the body's muscle order."""

    max_isometric_force: np.ndarray
    optimal_fiber_length: np.ndarray
    tendon_slack_length: np.ndarray
    pennation_angle: np.ndarray


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


class BodyError(ValueError):
    """A body description that does not match its MJCF (a name it gives is not in the model, say)."""


def _ids(kind: str, model: mujoco.MjModel, names, where: str) -> np.ndarray:
    found = []
    for name in names:
        try:
            found.append(getattr(model, kind)(name).id)
        except KeyError:
            raise BodyError(f"{where}: the model has no {kind} {name!r}") from None
    return np.array(found, dtype=np.intp)


class Body:
    """Index arrays and readings for one musculoskeletal body. One instance serves many `MjData`."""

    def __init__(self, description: BodyDescription, description_path: Path, model: mujoco.MjModel | None = None):
        self.description = desc = description
        self.name = desc.name
        self.description_path = Path(description_path)
        self.folder = self.description_path.parent
        if model is None:
            from .build import mjcf_of

            self.mjcf_path = mjcf_of(desc, self.folder)
            model = mujoco.MjModel.from_xml_path(str(self.mjcf_path))
        else:
            self.mjcf_path = None
        self.model = m = model
        self.legs = desc.legs
        self.muscle_names = desc.muscle_names()
        self.n_muscles = len(self.muscle_names)
        self.coordinates = desc.coordinates()
        self.leg_dofs = desc.leg_coordinates()
        self.muscle_actuators = _ids("actuator", m, self.muscle_names, f"{desc.name}: muscles")
        if not np.array_equal(self.muscle_actuators, np.arange(self.n_muscles)):
            raise BodyError(f"{desc.name}: the model's first {self.n_muscles} actuators must be the muscles in the "
                            f"description's order ({', '.join(self.muscle_names[:3])}, ...)")
        joints = _ids("joint", m, self.coordinates, f"{desc.name}: coordinates")
        self.qpos_index = m.jnt_qposadr[joints].astype(np.intp)
        self.qvel_index = m.jnt_dofadr[joints].astype(np.intp)
        self.leg_qpos = self.qpos_index[3:]
        self.leg_qvel = self.qvel_index[3:]
        # the leg coordinates are contiguous in qpos/qvel in most models: slices read them without a fancy-index copy
        self.leg_qpos_slice = _as_slice(self.leg_qpos)
        self.leg_qvel_slice = _as_slice(self.leg_qvel)
        root = {name: k for k, name in enumerate(desc.root.order)}
        self.tilt_q, self.tx_q, self.ty_q = (int(self.qpos_index[root[n]]) for n in
                                             (desc.root.pitch, desc.root.forward, desc.root.vertical))
        self.tilt_v, self.tx_v, self.ty_v = (int(self.qvel_index[root[n]]) for n in
                                             (desc.root.pitch, desc.root.forward, desc.root.vertical))
        self.pitch_coordinate = desc.root.pitch
        self.forward_coordinate = desc.root.forward
        if desc.limits.kind == "soft_actuators":  # for each leg DOF one lower and one upper one-sided spring
            self.limit_actuators = np.array(
                [_ids("actuator", m, (f"limit_lo_{dof}", f"limit_hi_{dof}"), f"{desc.name}: limits")
                 for dof in self.leg_dofs])
        else:
            self.limit_actuators = np.zeros((len(self.leg_dofs), 0), dtype=np.intp)
        self.hard_limit_sensors = np.array(
            [m.sensor_adr[i] for i in _ids("sensor", m, [f"hardlimit_{dof}" for dof in self.leg_dofs],
                                             f"{desc.name}: limits")], dtype=np.intp)
        self._com_adr = int(m.sensor_adr[_ids("sensor", m, [desc.com.position_sensor], f"{desc.name}: com")[0]])
        self._comv_adr = int(m.sensor_adr[_ids("sensor", m, [desc.com.velocity_sensor], f"{desc.name}: com")[0]])
        # MuJoCo x and z are the figures' x and y
        self._com_xy = np.array([self._com_adr, self._com_adr + 2])
        self._comv_xy = np.array([self._comv_adr, self._comv_adr + 2])
        named = {"pelvis": desc.bodies.pelvis, "trunk": desc.bodies.trunk}
        self.body = {role: int(_ids("body", m, [name], f"{desc.name}: bodies")[0]) for role, name in named.items()}
        self.feet_bodies = tuple(int(i) for i in _ids("body", m, desc.bodies.feet, f"{desc.name}: bodies.feet"))
        self._pelvis_id = self.body["pelvis"]
        self._foot_r_id, self._foot_l_id = self.feet_bodies
        self.foot_geoms = {side: set(_ids("geom", m, names, f"{desc.name}: contacts").tolist())
                           for side, names in zip(self.legs, desc.contacts.feet, strict=True)}
        self.geom_side = {g: i for i, side in enumerate(self.legs) for g in self.foot_geoms[side]}
        self.contact_geoms = [int(g) for names in desc.contacts.feet
                              for g in _ids("geom", m, names, f"{desc.name}: contacts")]
        self._lowest = _LowestPoint(m, self.contact_geoms, desc.name)
        self.leg_length = desc.leg_length_m  # the gait machine's unit of foot placement
        if m.na != self.n_muscles:
            raise BodyError(f"{desc.name}: the muscles must be the only actuators with an activation state "
                            f"(the model has {m.na}, the description {self.n_muscles} muscles)")
        self.total_mass = float(m.body_subtreemass[0])
        self.gravity = float(-m.opt.gravity[2])
        self.body_weight = self.total_mass * self.gravity
        self.observation = ObservationLayout(self.n_muscles, len(self.coordinates))
        # the observation's forward position (zeroed, as in the reference gym)
        self.forward_position_index = self.observation.blocks["dof_position"].start + \
            self.coordinates.index(desc.root.forward)
        self._init_sensors()
        self._couplings = _JointCouplings(m)
        self._scratch = np.zeros(self.n_muscles)
        self._wrench = np.zeros(6)
        self._refresh_sensor_constants()

    # ------------------------------------------------------------------ muscles
    def _init_sensors(self) -> None:
        desc, m, n = self.description, self.model, self.n_muscles
        self.figures: dict = {}
        if desc.muscle_sensors.kind == "hill":
            self.figures = json.loads((self.folder / desc.muscle_sensors.figures).read_text())
            muscles = self.figures["muscles"]
            self.muscles = MuscleFigures(
                *(np.array([muscles[name][key] for name in self.muscle_names]) for key in
                  ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length", "pennation_angle")))
            cos_a = np.cos(self.muscles.pennation_angle)
            # constant-pennation mapping: l_fiber = (l_mtu − l_slack) / cos α0 (see docs/MODEL.md)
            self._fiber_per_mtu = 1.0 / (self.muscles.optimal_fiber_length * cos_a)
            self._cos_pennation = cos_a
            self._tendon_strain = desc.muscle_sensors.tendon_strain
        else:  # MuJoCo's own normalisation: L0 = Δlengthrange / Δrange (the muscle's optimal length)
            gain = m.actuator_gainprm[:n]
            lengthrange = m.actuator_lengthrange[:n]
            l0 = (lengthrange[:, 1] - lengthrange[:, 0]) / (gain[:, 1] - gain[:, 0])
            self.muscles = MuscleFigures(gain[:, 2].copy(), l0, lengthrange[:, 0] - gain[:, 0] * l0, np.zeros(n))
            self._fiber_per_mtu = 1.0 / l0
            self._cos_pennation = np.ones(n)
            self._mujoco_length_offset = lengthrange[:, 0] / l0 - gain[:, 0]
            self._tendon_strain = False
        if not (np.isfinite(self._fiber_per_mtu).all() and (self.muscles.max_isometric_force > 0).all()):
            raise BodyError(f"{desc.name}: every muscle needs a positive force and a finite optimal length")
        self.nominal_force = self.muscles.max_isometric_force.copy()

    def muscle_force_scale(self) -> np.ndarray:
        """Current Fmax per muscle (N), weakness included: the MuJoCo force divided by cos α0."""
        return self.model.actuator_gainprm[:self.n_muscles, 2] / self._cos_pennation

    def set_strength(self, scale: np.ndarray) -> None:
        """Scale each muscle's Fmax (1 = nominal); both the active and the passive force follow."""
        self.apply_strength(self.model, scale)
        self._refresh_sensor_constants()

    def apply_strength(self, model: mujoco.MjModel, scale: np.ndarray) -> None:
        """Scale each muscle's Fmax in `model` (this model or a copy of it), as `set_strength` does."""
        force = self.nominal_force * self._cos_pennation * np.asarray(scale, dtype=float)
        model.actuator_gainprm[:self.n_muscles, 2] = force
        model.actuator_biasprm[:self.n_muscles, 2] = force

    def force_factor(self, model: mujoco.MjModel) -> np.ndarray:
        """What turns MuJoCo's muscle force into tendon force / Fmax, for `model`'s muscle strengths:
        −cos α0 / (MuJoCo force gain), the gain being Fmax·cos α0·scale."""
        return -self._cos_pennation / model.actuator_gainprm[:self.n_muscles, 2]

    def _refresh_sensor_constants(self) -> None:
        """Constants of the sensor formulas; recomputed when muscle strength changes."""
        self._force_factor = self.force_factor(self.model)
        if self._tendon_strain:
            c = self._fiber_per_mtu
            ls = self.muscles.tendon_slack_length
            # l̃ = c·(l_MTU − l_s·(1 + ε)), ε = C2 − 1 + ln((F + C3)/C1)/kT  (F ≥ 0 for muscles)
            self._len_offset = c * ls * _TENDON_C2
            self._len_log_gain = c * ls / _TENDON_KT
        elif self.description.muscle_sensors.kind == "hill":
            self._len_offset = self._fiber_per_mtu * self.muscles.tendon_slack_length
        else:
            self._len_offset = self._mujoco_length_offset

    def muscle_sensors(self, data: mujoco.MjData, out_length: np.ndarray, out_velocity: np.ndarray,
                       out_force: np.ndarray) -> None:
        """Normalized fiber length, lengthening velocity (l_opt/s) and force F/Fmax."""
        n = self.n_muscles
        self.muscle_sensors_from(data.actuator_force[:n], data.actuator_length[:n], data.actuator_velocity[:n],
                                 self._force_factor, out_length, out_velocity, out_force, self._scratch)

    def muscle_sensors_from(self, actuator_force: np.ndarray, actuator_length: np.ndarray,
                            actuator_velocity: np.ndarray, force_factor: np.ndarray, out_length: np.ndarray,
                            out_velocity: np.ndarray, out_force: np.ndarray, scratch: np.ndarray) -> None:
        """`muscle_sensors` from the muscles' MuJoCo readings, of one env (n,) or of a batch (n_envs, n):
        the same elementwise arithmetic either way, so a batch row equals one env's result bit for bit.
        `force_factor` is `force_factor(model)` (one row per env in a batch), `scratch` an array like the outputs."""
        np.multiply(actuator_force, force_factor, out=out_force)
        np.multiply(actuator_length, self._fiber_per_mtu, out=out_length)
        out_length -= self._len_offset
        if self._tendon_strain:
            np.multiply(out_force, 1.0 / _TENDON_C1, out=scratch)
            scratch += _TENDON_C3 / _TENDON_C1
            np.log(scratch, out=scratch)
            scratch *= self._len_log_gain
            out_length -= scratch
        np.multiply(actuator_velocity, self._fiber_per_mtu, out=out_velocity)

    def rigid_fiber_length(self, data: mujoco.MjData) -> np.ndarray:
        """Normalized fiber length as MuJoCo's rigid-tendon muscle sees it (no strain correction)."""
        return (data.actuator_length[:self.n_muscles] - self.muscles.tendon_slack_length) * self._fiber_per_mtu

    # ------------------------------------------------------------------ initial state
    def initial_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """The walking start with the first leg in stance: (q, qd) per coordinate, activations per muscle, and
        the keyframe's whole qpos (None for a figures start): copies the caller may change."""
        source = self.description.initial_state
        if source.figures_key is not None:
            state = self.figures[source.figures_key]
            q = np.array([state["values"][c] for c in self.coordinates])
            qd = np.array([state["velocities"][c] for c in self.coordinates])
            act = np.array([state["activations"][n] for n in self.muscle_names])
            return q, qd, act, None
        key = self.model.key(source.keyframe).id
        qpos, qvel = self.model.key_qpos[key].copy(), self.model.key_qvel[key]
        act = self.model.key_act[key][:self.n_muscles].copy() if self.model.na else np.zeros(self.n_muscles)
        if source.state_file is None:
            return qpos[self.qpos_index].copy(), qvel[self.qvel_index].copy(), act, qpos
        state = self._state_file()[source.state_key]
        q = np.array([state["values"][c] for c in self.coordinates])
        qd = np.array([state["velocities"][c] for c in self.coordinates])
        act = np.array([state["activations"][n] for n in self.muscle_names])
        return q, qd, act, qpos

    def _state_file(self) -> dict:
        if not hasattr(self, "_states"):
            self._states = json.loads((self.folder / self.description.initial_state.state_file).read_text())
        return self._states

    def place(self, model: mujoco.MjModel, data: mujoco.MjData, q: np.ndarray, qd: np.ndarray,
              keyframe_qpos: np.ndarray | None) -> None:
        """Write the coordinates (and the joints coupled to them) into `data`."""
        if keyframe_qpos is not None:
            data.qpos[:] = keyframe_qpos
        data.qpos[self.qpos_index] = q
        data.qvel[self.qvel_index] = qd
        self._couplings.apply(data)

    # ------------------------------------------------------------------ body
    def limit_torques(self, data: mujoco.MjData) -> np.ndarray:
        """Joint-limit torque per leg DOF (N·m): the soft-limit springs (if any) plus the hard-range constraint force."""
        hard = data.sensordata[self.hard_limit_sensors]
        if not self.limit_actuators.shape[1]:
            return hard.copy()
        soft = data.actuator_force[self.limit_actuators].sum(axis=1)
        return soft + hard

    def foot_forces(self, data: mujoco.MjData, out: np.ndarray | None = None) -> np.ndarray:
        """Ground reaction force on each foot in the figures' frame: (2, 2) = [[Fx_r, Fy_r], [Fx_l, Fy_l]] (N)."""
        if out is None:
            out = np.zeros((2, 2))
        # summed in Python floats and written once: numpy scalar indexing costs more than the arithmetic
        force = [[0.0, 0.0], [0.0, 0.0]]
        wrench = self._wrench
        side_of = self.geom_side
        contacts = data.contact
        frames = contacts.frame
        for i, (geom1, geom2) in enumerate(contacts.geom.tolist()):
            side = side_of.get(geom2)
            sign = 1.0
            if side is None:
                side = side_of.get(geom1)
                sign = -1.0
                if side is None:
                    continue
            mujoco.mj_contactForce(self.model, data, i, wrench)
            fn, f1, f2 = wrench[:3].tolist()
            # force on geom2 = frame^T f; the frame's rows are the normal and the two tangents
            f = frames[i].tolist()
            force[side][0] += sign * (f[0] * fn + f[3] * f1 + f[6] * f2)
            force[side][1] += sign * (f[2] * fn + f[5] * f1 + f[8] * f2)
        out[:] = force
        return out

    def com(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Whole-body centre of mass position and velocity, figure frame (x, y), from the model's
        subtreecom/subtreelinvel sensors on the root body."""
        s = data.sensordata
        return s[self._com_xy], s[self._comv_xy]

    def trunk_com_height(self, data: mujoco.MjData) -> float:
        return float(data.xipos[self.body["trunk"], 2])

    def sagittal_foot_offsets(self, data: mujoco.MjData) -> tuple[float, float]:
        """Foot COM x minus pelvis COM x, right and left (m): the gait state machine's 'sag' signal."""
        xi = data.xipos
        px = xi[self._pelvis_id, 0]
        return (float(xi[self._foot_r_id, 0] - px), float(xi[self._foot_l_id, 0] - px))

    def lowest_contact_height(self, data: mujoco.MjData) -> float:
        """Height of the lowest point of the feet's contact geoms (m), after mj_kinematics."""
        return self._lowest(data)


class _LowestPoint:
    """The lowest point of a set of geoms: spheres by centre − radius, meshes by their vertices in the world."""

    def __init__(self, model: mujoco.MjModel, geoms: list[int], name: str):
        self.spheres = [g for g in geoms if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE]
        self.radius = model.geom_size[self.spheres, 0]
        self.meshes = []
        for g in geoms:
            if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
                mesh = model.geom_dataid[g]
                start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
                self.meshes.append((g, model.mesh_vert[start:start + count].astype(float)))
            elif model.geom_type[g] != mujoco.mjtGeom.mjGEOM_SPHERE:
                raise BodyError(f"{name}: foot contact geom {model.geom(g).name!r} must be a sphere or a mesh")

    def __call__(self, data: mujoco.MjData) -> float:
        lowest = np.inf
        if self.spheres:
            lowest = float(np.min(data.geom_xpos[self.spheres, 2] - self.radius))
        for g, vertices in self.meshes:
            z = data.geom_xpos[g, 2] + vertices @ data.geom_xmat[g].reshape(3, 3)[2]
            lowest = min(lowest, float(z.min()))
        return lowest


class _JointCouplings:
    """MuJoCo joint equalities (q1 = q1₀ + Σ cₖ (q2 − q2₀)ᵏ): the coupled joints placed on their curves at a
    reset, so a start begins on the constraint manifold instead of being yanked onto it."""

    def __init__(self, model: mujoco.MjModel):
        self.rows = []
        for e in range(model.neq):
            if model.eq_type[e] != mujoco.mjtEq.mjEQ_JOINT or not model.eq_active0[e]:
                continue
            j1, j2 = int(model.eq_obj1id[e]), int(model.eq_obj2id[e])
            if j2 < 0:
                continue
            coef = model.eq_data[e, :5].copy()
            self.rows.append((int(model.jnt_qposadr[j1]), int(model.jnt_dofadr[j1]), int(model.jnt_qposadr[j2]),
                              int(model.jnt_dofadr[j2]), float(model.qpos0[model.jnt_qposadr[j1]]),
                              float(model.qpos0[model.jnt_qposadr[j2]]), coef))

    def apply(self, data: mujoco.MjData) -> None:
        for q1, v1, q2, v2, q1_0, q2_0, c in self.rows:
            x = data.qpos[q2] - q2_0
            data.qpos[q1] = q1_0 + c[0] + x * (c[1] + x * (c[2] + x * (c[3] + x * c[4])))
            data.qvel[v1] = data.qvel[v2] * (c[1] + x * (2 * c[2] + x * (3 * c[3] + x * 4 * c[4])))


_CACHE: dict[str, tuple[BodyDescription, Path]] = {}


def load_body(body: str | Path | Body | None = None) -> Body:
    """A `Body` from a registered name, a description path or an existing Body (returned as is); None: the default."""
    if isinstance(body, Body):
        return body
    path = body_path(DEFAULT_BODY if body is None else body)
    key = str(path.resolve())
    if key not in _CACHE:
        _CACHE[key] = (read_body_file(path), path)
    description, path = _CACHE[key]
    return Body(description, path)


def body_for_muscles(muscles) -> str:
    """The registered body whose muscles are `muscles` in this order (a compiled kernel's): SCONE-style binding of
    a controller to a model by its muscle names. ValueError when none matches (pass the body explicitly)."""
    from reflexdsl.bodyfile import registered_bodies

    muscles = tuple(muscles)
    for name, path in registered_bodies().items():
        if read_body_file(path).muscle_names() == muscles:
            return name
    raise ValueError(f"no registered body has the muscles {', '.join(muscles[:4])}, ... in this order; name the body "
                     f"(`body=` / `--body`: a registered name or a .body.toml path)")


def body_of(kernel, body: Body | str | Path | None = None) -> Body:
    """The body a walker of `kernel` runs: `body` if given, else the one its topology names (`model`), else the
    registered body of the kernel's muscles, else (no kernel: direct mode) the default body."""
    if body is not None or kernel is None:
        return load_body(body)
    named = getattr(kernel, "model", None)  # the topology's `model NAME` / `model "PATH"`
    return load_body(named if named is not None else body_for_muscles(kernel.muscles))


def registered_muscles() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(muscle names, muscle stems) of every registered body, the default body's first: what a `--weakness` or a
    protocol file may name before the body is known (the env then checks the names against its own body)."""
    from reflexdsl.bodyfile import registered_bodies

    paths = registered_bodies()
    order = [DEFAULT_BODY, *(name for name in paths if name != DEFAULT_BODY)]
    muscles: dict[str, None] = {}
    stems: dict[str, None] = {}
    for name in order:
        desc = read_body_file(paths[name])
        muscles.update(dict.fromkeys(desc.muscle_names()))
        stems.update(dict.fromkeys(desc.muscles))
    return tuple(muscles), tuple(stems)
