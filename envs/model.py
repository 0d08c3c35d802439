"""The H0918 MuJoCo model: named index arrays and the per-step readings the controller and the env need.

Plain `MjModel`/`MjData`, no hidden state: `H0918` holds the model, precomputed index arrays and the muscle
figures; every reading takes the `MjData` it reads. MuJoCo is z-up; readings are returned in the figures'
frame (x forward, y up), so `com_pos()[1]` is the height.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

ASSETS = Path(__file__).parent / "assets"
MODEL_XML = ASSETS / "h0918.xml"
FIGURES_JSON = ASSETS / "h0918_figures.json"

MUSCLE_STEMS = ("hamstrings", "bifemsh", "glut_max", "iliopsoas", "rect_fem", "vasti", "gastroc", "soleus", "tib_ant")
MUSCLES = tuple(f"{m}_{s}" for s in ("r", "l") for m in MUSCLE_STEMS)
COORDINATES = (  # the observation's and the .sto's order (the figures' coordinate names)
    "pelvis_tilt", "pelvis_tx", "pelvis_ty",
    "hip_flexion_r", "knee_angle_r", "ankle_angle_r",
    "hip_flexion_l", "knee_angle_l", "ankle_angle_l",
)
LEG_DOFS = COORDINATES[3:]
GRAVITY = 9.80665

# De Groote et al. 2016 tendon force-strain curve, inverted: strain of a tendon carrying normalized force f.
_TENDON_C1, _TENDON_C2, _TENDON_C3, _TENDON_KT = 0.2, 0.995, 0.25, 35.0


def tendon_strain(force_norm: np.ndarray) -> np.ndarray:
    """Tendon strain at normalized tendon force F/Fmax (De Groote 2016 curve; 4.7 % at F = Fmax)."""
    f = np.maximum(force_norm, 0.0)
    return np.maximum(_TENDON_C2 + np.log((f + _TENDON_C3) / _TENDON_C1) / _TENDON_KT - 1.0, 0.0)


@dataclass(frozen=True)
class MuscleFigures:
    """Hill parameters per muscle, in MUSCLES order (arrays of 18)."""

    max_isometric_force: np.ndarray
    optimal_fiber_length: np.ndarray
    tendon_slack_length: np.ndarray
    pennation_angle: np.ndarray


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


def load_figures() -> dict:
    return json.loads(FIGURES_JSON.read_text())


class H0918:
    """Index arrays and readings for the planar 18-muscle model. One instance serves many `MjData`."""

    def __init__(self, xml_path: str | Path = MODEL_XML):
        self.model = mujoco.MjModel.from_xml_path(str(xml_path))
        m = self.model
        figures = load_figures()
        muscles = figures["muscles"]
        self.figures = figures
        self.muscles = MuscleFigures(
            *(np.array([muscles[name][key] for name in MUSCLES]) for key in
              ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length", "pennation_angle"))
        )
        self.muscle_actuators = np.array([m.actuator(name).id for name in MUSCLES])
        if not np.array_equal(self.muscle_actuators, np.arange(18)):
            raise ValueError("the model's first 18 actuators must be the muscles in MUSCLES order")
        self.muscle_tendons = np.array([m.tendon(name).id for name in MUSCLES])
        self.qpos_index = np.array([m.jnt_qposadr[m.joint(c).id] for c in COORDINATES])
        self.qvel_index = np.array([m.jnt_dofadr[m.joint(c).id] for c in COORDINATES])
        self.leg_qpos = self.qpos_index[3:]
        self.leg_qvel = self.qvel_index[3:]
        # the leg coordinates are contiguous in qpos/qvel: slices read them without a fancy-index copy
        self.leg_qpos_slice = _as_slice(self.leg_qpos)
        self.leg_qvel_slice = _as_slice(self.leg_qvel)
        self.tilt_q, self.tx_q, self.ty_q = (int(i) for i in self.qpos_index[:3])
        self.tilt_v, self.tx_v, self.ty_v = (int(i) for i in self.qvel_index[:3])
        # soft limit actuators: for each leg DOF one lower and one upper one-sided spring
        self.limit_actuators = np.array(
            [[m.actuator(f"limit_{b}_{dof}").id for b in ("lo", "hi")] for dof in LEG_DOFS])
        self.hard_limit_sensors = np.array([m.sensor(f"hardlimit_{dof}").adr[0] for dof in LEG_DOFS])
        self._com_adr = int(m.sensor("com_pos").adr[0])
        self._comv_adr = int(m.sensor("com_vel").adr[0])
        # MuJoCo x and z are the figures' x and y
        self._com_xy = np.array([self._com_adr, self._com_adr + 2])
        self._comv_xy = np.array([self._comv_adr, self._comv_adr + 2])
        self.body = {name: m.body(name).id for name in
                     ("pelvis", "torso", "femur_r", "tibia_r", "calcn_r", "femur_l", "tibia_l", "calcn_l")}
        self._pelvis_id, self._calcn_r_id, self._calcn_l_id = (self.body[b] for b in ("pelvis", "calcn_r", "calcn_l"))
        self.foot_geoms = {side: {m.geom(f"{side}_heel").id, m.geom(f"{side}_toe").id} for side in ("r", "l")}
        self.geom_side = {g: i for i, side in enumerate(("r", "l")) for g in self.foot_geoms[side]}
        self.contact_spheres = [m.geom(n).id for n in ("r_heel", "r_toe", "l_heel", "l_toe")]
        self.total_mass = float(m.body_subtreemass[0])
        self.body_weight = self.total_mass * GRAVITY
        self.nominal_force = self.muscles.max_isometric_force.copy()
        cos_a = np.cos(self.muscles.pennation_angle)
        # constant-pennation mapping: l_fiber = (l_mtu − l_slack) / cos α0 (see docs/MODEL.md)
        self._fiber_per_mtu = 1.0 / (self.muscles.optimal_fiber_length * cos_a)
        self._cos_pennation = cos_a
        self.leg_length = 0.396 + 0.43  # hip→knee + knee→ankle (§1 segment lengths)
        self._scratch = np.zeros(18)
        self._wrench = np.zeros(6)
        self._refresh_sensor_constants()

    # ------------------------------------------------------------------ muscles
    def muscle_force_scale(self) -> np.ndarray:
        """Current Fmax per muscle (N), weakness included: the MuJoCo force divided by cos α0."""
        return self.model.actuator_gainprm[:18, 2] / self._cos_pennation

    def set_strength(self, scale: np.ndarray) -> None:
        """Scale each muscle's Fmax (1 = nominal); both the active and the passive force follow."""
        self.apply_strength(self.model, scale)
        self._refresh_sensor_constants()

    def apply_strength(self, model: mujoco.MjModel, scale: np.ndarray) -> None:
        """Scale each muscle's Fmax in `model` (this model or a copy of it), as `set_strength` does."""
        force = self.nominal_force * self._cos_pennation * np.asarray(scale, dtype=float)
        model.actuator_gainprm[:18, 2] = force
        model.actuator_biasprm[:18, 2] = force

    def force_factor(self, model: mujoco.MjModel) -> np.ndarray:
        """What turns MuJoCo's muscle force into tendon force / Fmax, for `model`'s muscle strengths:
        −cos α0 / (MuJoCo force gain), the gain being Fmax·cos α0·scale."""
        return -self._cos_pennation / model.actuator_gainprm[:18, 2]

    def _refresh_sensor_constants(self) -> None:
        """Constants of the sensor formulas; recomputed when muscle strength changes."""
        c = self._fiber_per_mtu
        ls = self.muscles.tendon_slack_length
        self._force_factor = self.force_factor(self.model)
        # l̃ = c·(l_MTU − l_s·(1 + ε)), ε = C2 − 1 + ln((F + C3)/C1)/kT  (F ≥ 0 for muscles)
        self._len_offset = c * ls * _TENDON_C2
        self._len_log_gain = c * ls / _TENDON_KT

    def muscle_sensors(self, data: mujoco.MjData, out_length: np.ndarray, out_velocity: np.ndarray,
                       out_force: np.ndarray) -> None:
        """Normalized fiber length (tendon-strain corrected), lengthening velocity (l_opt/s) and force F/Fmax."""
        self.muscle_sensors_from(data.actuator_force[:18], data.actuator_length[:18], data.actuator_velocity[:18],
                                 self._force_factor, out_length, out_velocity, out_force, self._scratch)

    def muscle_sensors_from(self, actuator_force: np.ndarray, actuator_length: np.ndarray,
                            actuator_velocity: np.ndarray, force_factor: np.ndarray, out_length: np.ndarray,
                            out_velocity: np.ndarray, out_force: np.ndarray, scratch: np.ndarray) -> None:
        """`muscle_sensors` from the muscles' MuJoCo readings, of one env (18,) or of a batch (n_envs, 18):
        the same elementwise arithmetic either way, so a batch row equals one env's result bit for bit.
        `force_factor` is `force_factor(model)` (one row per env in a batch), `scratch` an array like the outputs."""
        np.multiply(actuator_force, force_factor, out=out_force)
        np.multiply(out_force, 1.0 / _TENDON_C1, out=scratch)
        scratch += _TENDON_C3 / _TENDON_C1
        np.log(scratch, out=scratch)
        scratch *= self._len_log_gain
        np.multiply(actuator_length, self._fiber_per_mtu, out=out_length)
        out_length -= self._len_offset
        out_length -= scratch
        np.multiply(actuator_velocity, self._fiber_per_mtu, out=out_velocity)

    def rigid_fiber_length(self, data: mujoco.MjData) -> np.ndarray:
        """Normalized fiber length as MuJoCo's rigid-tendon muscle sees it (no strain correction)."""
        return (data.actuator_length[:18] - self.muscles.tendon_slack_length) * self._fiber_per_mtu

    # ------------------------------------------------------------------ body
    def limit_torques(self, data: mujoco.MjData) -> np.ndarray:
        """Joint-limit torque per leg DOF (N·m): the soft-limit springs plus any hard-range constraint force."""
        soft = data.actuator_force[self.limit_actuators].sum(axis=1)
        return soft + data.sensordata[self.hard_limit_sensors]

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
        subtreecom/subtreelinvel sensors on the pelvis (the root of every moving body)."""
        s = data.sensordata
        return s[self._com_xy], s[self._comv_xy]

    def torso_com_height(self, data: mujoco.MjData) -> float:
        return float(data.xipos[self.body["torso"], 2])

    def sagittal_foot_offsets(self, data: mujoco.MjData) -> tuple[float, float]:
        """Foot (calcn COM) x minus pelvis COM x, right and left (m): the gait state machine's 'sag' signal."""
        xi = data.xipos
        px = xi[self._pelvis_id, 0]
        return (float(xi[self._calcn_r_id, 0] - px), float(xi[self._calcn_l_id, 0] - px))

    def feet_relative_positions(self, data: mujoco.MjData) -> np.ndarray:
        """calcn_l COM − pelvis COM, then calcn_r COM − pelvis COM, figure frame (x, y, z): 6 values."""
        p = data.xipos[self.body["pelvis"]]
        out = np.empty(6)
        for k, name in enumerate(("calcn_l", "calcn_r")):
            d = data.xipos[self.body[name]] - p
            out[3 * k:3 * k + 3] = (d[0], d[2], -d[1])
        return out

    def lowest_contact_height(self, data: mujoco.MjData) -> float:
        """Height of the lowest point of the four contact spheres (m), after mj_kinematics."""
        radius = self.model.geom_size[self.contact_spheres, 0]
        return float(np.min(data.geom_xpos[self.contact_spheres, 2] - radius))
