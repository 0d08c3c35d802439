"""N reflex walkers advanced by one Python call per control step, each env bit-identical to a `Walker`.

    kernel = reflexdsl.compile(topo, dt=0.005, n_envs=16, per_env_params=True)
    kernel.set_params(candidates)                         # (16, n_params): a CMA-ES population, say
    walkers = BatchWalker(kernel, weakness=[None] * 15 + [{"soleus_r": 0.5}])
    walkers.reset(inits=[InitialState(position_noise=0.01)] * 16, rngs=[np.random.default_rng(s) for s in range(16)])
    while walkers.active.any():
        alive = walkers.step()                            # (16,) bool: False once an env fell or failed

Each env has its own `MjData` (one `MjModel` copy per distinct set of muscle strengths), its own initial state,
parameters, pushes, time and error; an env that ends stops being stepped while the others go on, until `reset`
starts it again. What runs once per env is what MuJoCo does per `MjData` (`mj_step(nstep=substeps)`, one `take`
of every reading out of the data's buffer, the contact forces) and the kernel's one BLAS call per env. The gait
state machine (`GaitPhases`), the rest of the reflex kernel (one call with n_envs = N), the sensor arithmetic and
the health and fall checks run once for all envs in numpy. The physics is a loop of `mj_step`, not
`mujoco.rollout`: rollout is no faster on one thread, returns neither the readings the controller needs nor the
solver's warm start after its last step, so a call per control step would not continue a trajectory exactly.

Why each env's trajectory equals a `Walker`'s bit for bit: the physics is the same `mj_step` on the same state;
the kernel's per-env layout repeats the one-env kernel's arithmetic (reflexdsl/lang/backend/replicas.py); the
sensors and the foot forces are the same elementwise operations, which numpy rounds element by element; the
gait transitions are the same table. Two of Walker's readings are rounded by other code than numpy's
elementwise loops: the foot load (`math.hypot`, which differs from `np.hypot` in the last bit now and then) and
the squared speed of the health check (BLAS `dot`). Both only feed comparisons, so they are computed in numpy and
recomputed as Walker computes them for the envs whose value lies within round-off of its threshold.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence

import mujoco
import numpy as np

from reflexdsl.lang.backend.kernel import select_envs

from .gait_phase import GaitPhases, GaitThresholds
from .model import Body, body_of
from .walker import (
    MAX_ABS_QVEL,
    InitialState,
    Push,
    check_kernel,
    exploded_error,
    fall_reason,
    push_force,
    reset_state,
    strength_of,
    substeps_of,
    unstable_error,
    warning_counts,
)

_NEAR = 1e-12  # relative band around a threshold inside which a reading is recomputed as Walker computes it
_SPEED2_SURELY_BELOW = MAX_ABS_QVEL ** 2 * (1.0 - _NEAR)
# what is copied out of an MjData after its step (besides its time), all in its main buffer
READ_FIELDS = ("qpos", "qvel", "act", "actuator_length", "actuator_velocity", "actuator_force", "xipos", "sensordata")


class BatchWalker:
    """Physics + reflex control loop for `n_envs` walkers.

    `kernel` is a compiled reflexdsl kernel with `per_env_params=True` (or any one-env kernel when n_envs = 1),
    or None when the caller supplies the excitations (direct mode; then `n_envs` says how many walkers).
    `weakness` is one {muscle: Fmax scale} for every env or a sequence of one per env (None = full strength);
    `pushes` one sequence of `Push` for every env or a sequence of one per env; `gait` as in `Walker`.
    """

    def __init__(self, kernel, n_envs: int | None = None, *, control_dt: float = 0.005,
                 weakness: Mapping[str, float] | Sequence[Mapping[str, float] | None] | None = None,
                 pushes: Sequence[Push] | Sequence[Sequence[Push]] | None = None, model: Body | str | None = None,
                 gait: GaitThresholds | None = None):
        if kernel is None and n_envs is None:
            raise ValueError("a batched walker without a kernel needs n_envs")
        if kernel is not None:
            if n_envs is not None and n_envs != kernel.n_envs:
                raise ValueError(f"n_envs = {n_envs}, but the kernel was compiled for n_envs = {kernel.n_envs}")
            if kernel.n_envs > 1 and not kernel.per_env_params:
                raise ValueError("a batched walker needs a kernel compiled with per_env_params=True (each env its "
                                 "own parameters, each env's excitations bit-identical to a one-env kernel's)")
            n_envs = kernel.n_envs
        if int(n_envs) != n_envs or n_envs < 1:
            raise ValueError(f"n_envs must be a positive integer, not {n_envs!r}")
        E = self.n_envs = int(n_envs)
        self.h = h = body_of(kernel, model)
        check_kernel(kernel, control_dt, h)
        n = self.n_muscles = h.n_muscles
        self.kernel = kernel
        self.control_dt = control_dt
        self.substeps = substeps_of(h.model, control_dt)
        self.strength = np.array([strength_of(w, h) for w in _per_env(weakness, E, "weakness", Mapping)])
        self._by_strength: dict[bytes, mujoco.MjModel] = {}
        self.models = [self._model_for(row) for row in self.strength]
        self.datas = [mujoco.MjData(m) for m in self.models]
        self.pushes = [list(p) for p in _per_env(pushes, E, "pushes", Push, sequence_item=True)]
        self._force_factor = np.array([h.force_factor(m) for m in self.models])
        if gait is None and kernel is None:
            gait = GaitThresholds()
        self.gait = GaitPhases(E, h.leg_length)  # thresholds: `gait`, else the kernel's (again at each reset)
        self._load_bands = np.zeros((E, 1, 2))  # round-off bands around the load thresholds
        for e in range(E):
            self.set_gait(e, gait if gait is not None else self._kernel_gait(e))
        self.torso = h.body["trunk"]

        # readings copied out of each MjData after its step: one row per env, `time` then one block per field
        m0 = self.models[0]
        self._columns, start = {"time": slice(0, 1)}, 1
        for name in READ_FIELDS:
            width = _read_source(self.datas[0], name, n).size
            self._columns[name] = slice(start, start + width)
            start += width
        self._staged = np.zeros((E, start))  # this step's readings of the stepped envs
        self.readings = np.zeros((E, start))  # what the sensors are computed from: healthy envs' last readings
        self._staged_rows = [row[1:] for row in self._staged]
        self._contacts = _ContactBuffer(h, m0.ngeom, E)

        c, r = self._columns, self.readings
        qpos, qvel = r[:, c["qpos"]], r[:, c["qvel"]]
        xipos_col = c["xipos"].start
        # the x of the right foot, the left foot and the pelvis: the feet's sagittal offsets are the first two
        # minus the third
        self._sag_columns = np.array([xipos_col + 3 * b for b in (*h.feet_bodies, h.body["pelvis"])])
        self._fall_columns = np.array([c["sensordata"].start + h._com_adr + 2, xipos_col + 3 * self.torso + 2])
        fall = h.description.fall
        self._fall_limits = np.array([fall.com_height_min, fall.trunk_height_min])
        # the kernel reads the non-muscle sensors as views of the readings
        self.sensors = {
            "length": np.zeros((E, n)), "velocity": np.zeros((E, n)), "force": np.zeros((E, n)),
            "trunk_pitch": qpos[:, h.tilt_q], "trunk_pitch_rate": qvel[:, h.tilt_v],
            "dof_pos": qpos[:, h.leg_qpos_slice], "dof_vel": qvel[:, h.leg_qvel_slice],
        }
        self._scratch = np.zeros((E, n))
        self.phase = np.zeros((E, 2), dtype=np.int64)  # the kernel's input: the gait phases of the last step
        self.target_speed = np.full(E, np.nan)  # m/s per env, as Walker.target_speed (recorded)
        self.excitation = np.zeros((E, n))
        self.prev_excitation = np.zeros((E, n))
        self.foot_force = np.zeros((E, 2, 2))
        self.sag = np.zeros((E, 2))
        self.push_active = np.zeros(E, dtype=bool)
        self.time = np.zeros(E)
        self.control_steps = np.zeros(E, dtype=np.int64)
        self.error: list[str | None] = [None] * E
        self.active = np.zeros(E, dtype=bool)  # reset and not ended: stepped by `step` (updated in place)
        self._active_rows = self.active[:, None]
        self._warning_counts = np.zeros((E, 3), dtype=np.int64)
        # one Recorder (envs/recorder.py) per env, or None: each takes a row per control step, as Walker's does
        self.recorders: list | None = None
        # what the physics loop needs of env e, looked up once: model, data, its controls, its excitation row,
        # the take of its readings and where they go
        self._env_items = []
        for e, d in enumerate(self.datas):
            window, columns = _buffer_window(d, n)
            self._env_items.append((self.models[e], d, d.ctrl[:n], self.excitation[e], window.take, columns,
                                    self._staged_rows[e]))

    def _model_for(self, strength: np.ndarray) -> mujoco.MjModel:
        """The MjModel of a strength vector: one copy of the base model per distinct vector, its Fmax scaled."""
        key = np.asarray(strength, dtype=float).tobytes()
        model = self._by_strength.get(key)
        if model is None:
            model = self._by_strength[key] = copy.copy(self.h.model)
            self.h.apply_strength(model, strength)
        return model

    def set_strength(self, env: int, strength: np.ndarray) -> None:
        """Give env `env` the muscle strengths `strength` (Fmax scales in the body's muscle order) from its next reset on,
        as `Walker.h.set_strength` does for one walker (the env's data steps with a model of those strengths)."""
        strength = np.asarray(strength, dtype=float)
        if strength.shape != (self.n_muscles,) or not (np.isfinite(strength).all() and (strength > 0).all()):
            raise ValueError(f"strength must be {self.n_muscles} positive scales, got {strength!r}")
        e = int(self.env_index(env)[0])
        model = self._model_for(strength)
        self.strength[e] = strength
        self.models[e] = model
        self._force_factor[e] = self.h.force_factor(model)
        self._env_items[e] = (model, *self._env_items[e][1:])

    def set_gait(self, env: int, thresholds: GaitThresholds) -> None:
        """The gait thresholds of env `env` (a kernel's reset sets them again from its parameters)."""
        self.gait.set_thresholds(env, thresholds)
        self._load_bands[env] = _NEAR * np.abs(self.gait.load_thresholds[env])

    def stop(self, envs) -> None:
        """End the selected envs' episodes (e.g. on a time limit): they are not stepped until reset."""
        self.active[self.env_index(envs)] = False

    def _kernel_gait(self, e: int) -> GaitThresholds:
        gait = self.kernel.gait
        if not self.kernel.per_env_params:
            return GaitThresholds.from_mapping(dict(gait))
        return GaitThresholds.from_mapping({name: float(values[e]) for name, values in gait.items()})

    # ------------------------------------------------------------------ reset
    def env_index(self, envs=None) -> np.ndarray:
        """The env indices that `envs` selects: None (all), an index, an index array or a bool mask (n_envs,)."""
        return np.arange(self.n_envs) if envs is None else select_envs(envs, self.n_envs)

    def reset(self, envs=None, inits: InitialState | Sequence[InitialState | None] | None = None,
              target_speed: float | Sequence[float] = 1.2,
              rngs: np.random.Generator | Sequence[np.random.Generator | None] | None = None) -> None:
        """Start the selected envs (all by default) as `Walker.reset` starts one: `inits`, `target_speed` and
        `rngs` are one value for every selected env or a sequence of one per selected env, in index order.
        One Generator for several envs draws their noise in index order."""
        index = self.env_index(envs).tolist()
        n = len(index)
        inits = _per_env(inits, n, "inits", InitialState)
        speeds = np.broadcast_to(np.asarray(target_speed, dtype=float), (n,)) if np.ndim(target_speed) == 0 \
            else _sequence(target_speed, n, "target_speed")
        rngs = [rngs] * n if rngs is None or isinstance(rngs, np.random.Generator) else _sequence(rngs, n, "rngs")
        mask = np.zeros(self.n_envs, dtype=bool)
        mask[index] = True
        for k, e in enumerate(index):
            d = self.datas[e]
            act = reset_state(self.h, self.models[e], d, inits[k] or InitialState(), float(speeds[k]), rngs[k])
            self.target_speed[e] = float(speeds[k])
            self.excitation[e] = act
            self.prev_excitation[e] = act
            self._warning_counts[e] = warning_counts(d)
            self.error[e] = None
            if self.kernel is not None:
                self.set_gait(e, self._kernel_gait(e))
            if self.recorders is not None and self.recorders[e] is not None:
                self.recorders[e].clear()
        self.time[mask] = 0.0
        self.control_steps[mask] = 0
        if self.kernel is not None:
            self.kernel.reset(mask)
        self.gait.reset(mask)
        self._read(index)
        self._commit(mask)
        self.active |= mask

    # ------------------------------------------------------------------ loop
    def step(self, residual: np.ndarray | None = None, excitation: np.ndarray | None = None) -> np.ndarray:
        """Advance every active env one control step, as `Walker.control_step` advances one; returns which envs
        are still active, (n_envs,) bool. An env ends on a fall (`fallen`), a numerical failure or a rejected
        kernel step (its `error`); an ended env is not stepped again until it is reset. `residual` is
        (n_envs, slots), `excitation` (n_envs, muscles) in direct mode; the rows of inactive envs are ignored."""
        E = self.n_envs
        active, active_rows = self.active, self._active_rows
        if excitation is not None:
            excitation = _rows(excitation, (E, self.n_muscles), "excitation")
        elif self.kernel is None:
            raise ValueError("a batched walker without a kernel needs the excitations (excitation=...)")
        self._update_phase()
        np.copyto(self.prev_excitation, self.excitation, where=active_rows)
        stepped = active.copy()
        if excitation is not None:
            np.copyto(self.excitation, np.clip(excitation, 0.0, 1.0), where=active_rows)
        else:
            u, rejected = self.kernel.step_envs(self.sensors, self.phase, residual)
            for e, why in rejected.items():  # the kernel's NaN policy, env by env: end that episode, say why
                if stepped[e]:
                    self.error[e] = f"{why} at t = {self.time[e]:.3f} s"
                    stepped[e] = False
            np.copyto(self.excitation, u, where=stepped[:, None])
        self._physics(stepped.nonzero()[0].tolist(), residual)
        self.control_steps += stepped
        np.multiply(self.control_steps, self.control_dt, out=self.time, where=stepped)
        healthy = self._healthy(stepped)
        self._commit(healthy)
        np.greater(healthy, self.fallen(), out=active)  # healthy and not fallen
        return active.copy()

    def _physics(self, index: list[int], residual: np.ndarray | None = None) -> None:
        """Controls, pushes, `substeps` physics steps and the readings of each env in `index`."""
        envs, pushes, times, n, step = self._env_items, self.pushes, self._staged[:, 0], self.substeps, mujoco.mj_step
        add = self._contacts.add
        recorders = self.recorders
        self._contacts.clear()
        for e in index:
            m, d, ctrl, excitation, take, columns, row = envs[e]
            ctrl[:] = excitation
            if pushes[e]:
                force = push_force(pushes[e], float(self.time[e]))
                d.xfrc_applied[self.torso, 0] = -force  # backward (−x) on the torso COM
                self.push_active[e] = force > 0
            if recorders is not None and recorders[e] is not None:
                recorders[e].record_state(self.h, d, self.time[e], self.foot_force[e], self.phase[e], self.torso,
                                          excitation, None if residual is None else residual[e],
                                          float(self.target_speed[e]))
            step(m, d, n)
            take(columns, None, row, "clip")  # every reading at once; mode clip: out= is not buffered
            times[e] = d.time
            if d.ncon:
                add(m, d, e)

    def _read(self, index: list[int]) -> None:
        """The readings of the envs in `index`, into `_staged`, and their contact forces."""
        contacts = self._contacts
        contacts.clear()
        for e in index:
            _, d, _, _, take, columns, row = self._env_items[e]
            take(columns, None, row, "clip")
            self._staged[e, 0] = d.time
            if d.ncon:
                contacts.add(self.models[e], d, e)

    def _healthy(self, stepped: np.ndarray) -> np.ndarray:
        """Walker._healthy for the stepped envs, on their staged readings; sets `error` where it fails."""
        c, staged = self._columns, self._staged
        in_time = staged[:, 0] >= self.time - 1e-6  # MuJoCo answers a bad acceleration by resetting the data
        qvel = staged[:, c["qvel"]]
        speed2 = np.einsum("ij,ij->i", qvel, qvel)  # rounded unlike Walker's dot: near the limit, decided below
        fine = (speed2 < _SPEED2_SURELY_BELOW) & in_time & np.isfinite(np.add.reduce(staged[:, c["qpos"]], axis=1))
        doubtful = stepped > fine
        if not np.count_nonzero(doubtful):
            return stepped.copy()
        failed = np.zeros(self.n_envs, dtype=bool)
        for e in doubtful.nonzero()[0].tolist():
            if not in_time[e]:
                self.error[e] = unstable_error(self.datas[e], float(self.time[e]), self._warning_counts[e])
            elif not (np.dot(qvel[e], qvel[e]) < MAX_ABS_QVEL ** 2 and math.isfinite(staged[e, c["qpos"]].sum())):
                self.error[e] = exploded_error(float(self.time[e]))  # rounded as Walker rounds it
            else:
                continue
            failed[e] = True
        return stepped > failed

    def _commit(self, envs: np.ndarray) -> None:
        """Take the staged readings of the envs in the bool mask `envs`: sensors, foot forces, sagittal offsets."""
        np.copyto(self.readings, self._staged, where=envs[:, None])
        self._contacts.foot_forces(self.foot_force, envs)
        c, r, s = self._columns, self.readings, self.sensors
        self.h.muscle_sensors_from(r[:, c["actuator_force"]], r[:, c["actuator_length"]],
                                   r[:, c["actuator_velocity"]], self._force_factor, s["length"], s["velocity"],
                                   s["force"], self._scratch)
        x = r[:, self._sag_columns]
        np.subtract(x[:, :2], x[:, 2:], out=self.sag)

    def _update_phase(self) -> None:
        """Walker._update_phase for every active env: loads from the foot forces, then the gait table."""
        bw = self.h.body_weight
        ff = self.foot_force
        load = np.hypot(ff[..., 0], ff[..., 1])
        load /= bw
        g = self.gait
        near = np.abs(load[:, :, None] - g.load_thresholds) <= self._load_bands  # (n_envs, legs, stance/swing)
        if np.count_nonzero(near):
            for e, leg in np.argwhere(near.any(axis=2) & self._active_rows).tolist():
                fx, fy = ff[e, leg].tolist()
                load[e, leg] = math.hypot(fx, fy) / bw  # as Walker rounds it
        g.update(load, self.sag, self.active)
        np.copyto(self.phase, g.phase, where=self._active_rows)

    # ------------------------------------------------------------------ readings
    def reading(self, name: str) -> np.ndarray:
        """One MjData field (one of READ_FIELDS) as last read for every env, (n_envs, width): a view that each
        step updates in place (for an env that ended, its last healthy reading)."""
        if name not in READ_FIELDS:
            raise ValueError(f"unknown reading {name!r}; the batched walker reads {', '.join(READ_FIELDS)}")
        return self.readings[:, self._columns[name]]

    def fallen(self) -> np.ndarray:
        """Walker.fallen for every env, from its last readings, (n_envs,) bool."""
        heights = self.readings[:, self._fall_columns]  # (n_envs, 2): COM height, torso COM height
        return np.logical_or.reduce(heights < self._fall_limits, axis=1)

    def stop_reason(self, env: int) -> str:
        if self.error[env]:
            return self.error[env]
        if self.fallen()[env]:
            return fall_reason(self.h, self.datas[env])
        return "completed"

    def com(self, env: int) -> tuple[np.ndarray, np.ndarray]:
        return self.h.com(self.datas[env])

    def contact_load(self, env: int) -> float:
        """Total ground contact force over body weight of one env (as Walker.contact_load)."""
        ff = self.foot_force[env]
        return (math.hypot(ff[0, 0], ff[0, 1]) + math.hypot(ff[1, 0], ff[1, 1])) / self.h.body_weight


class _ContactBuffer:
    """The contacts of the envs read in one step, gathered env by env, and their foot forces, in numpy.

    Walker.foot_forces sums, contact by contact in MuJoCo's order, sign · (frameᵀ · wrench) in Python floats;
    here the same products and sums are elementwise numpy on all contacts, and `bincount` adds them per
    (env, side, axis) in the same order, starting from 0.0 as Walker does."""

    def __init__(self, h: Body, ngeom: int, n_envs: int, capacity: int = 64):
        self.n_envs = n_envs
        # per geom pair (geom1, geom2): the foot it loads (0 right, 1 left, 2 neither) and the sign of the force
        # on that foot (+ on geom2, − on geom1), as Walker.foot_forces decides them
        side = np.full((ngeom, ngeom), 2, dtype=np.intp)
        sign = np.ones((ngeom, ngeom))
        for g1 in range(ngeom):
            for g2 in range(ngeom):
                if g2 in h.geom_side:
                    side[g1, g2] = h.geom_side[g2]
                elif g1 in h.geom_side:
                    side[g1, g2], sign[g1, g2] = h.geom_side[g1], -1.0
        self._pair_side, self._pair_sign = side.reshape(-1), sign.reshape(-1)
        self._pair_index = np.array([ngeom, 1], dtype=np.intp)
        self.count = 0
        self._geoms: list[np.ndarray] = []
        self._frames: list[np.ndarray] = []
        self._env: list[int] = []
        self._n: list[int] = []
        self.wrench = np.zeros((0, 6))
        self._grow(capacity)

    def _grow(self, capacity: int) -> None:
        wrench = np.zeros((capacity, 6))
        wrench[:self.count] = self.wrench[:self.count]
        self.wrench = wrench
        self._wrench_rows = list(wrench)  # mj_contactForce writes a (6,) array: one view per row, made once

    def clear(self) -> None:
        self.count = 0
        self._geoms.clear()
        self._frames.clear()
        self._env.clear()
        self._n.clear()

    def add(self, model: mujoco.MjModel, data: mujoco.MjData, env: int) -> None:
        """The contacts of one env that has some (`data.ncon` > 0)."""
        n = data.ncon
        k = self.count
        if k + n > len(self.wrench):
            self._grow(2 * (k + n))
        contact = data.contact
        # views into the data's arena: valid until its next step, and `foot_forces` runs before that
        self._geoms.append(contact.geom)
        self._frames.append(contact.frame)
        rows = self._wrench_rows
        for i in range(n):
            mujoco.mj_contactForce(model, data, i, rows[k + i])
        self.count = k + n
        self._env.append(env)
        self._n.append(n)

    def foot_forces(self, out: np.ndarray, envs: np.ndarray) -> None:
        """Walker.foot_forces of the envs in the bool mask `envs`, into their rows of `out` (n_envs, 2, 2)."""
        E, k = self.n_envs, self.count
        if not k:
            np.copyto(out, 0.0, where=envs[:, None, None])
            return
        pair = np.concatenate(self._geoms) @ self._pair_index
        env = np.repeat(np.array(self._env, dtype=np.intp), self._n)
        slot = env * 3 + self._pair_side[pair]  # (env, foot or neither)
        # the world force's x and z: frame rows normal, tangent 1, tangent 2, columns x and z
        frame = np.concatenate(self._frames).reshape(k, 3, 3)[:, :, ::2]
        w = self.wrench[:k]
        force = frame[:, 0] * w[:, 0, None]
        force += frame[:, 1] * w[:, 1, None]
        force += frame[:, 2] * w[:, 2, None]
        force *= self._pair_sign[pair][:, None]
        forces = np.empty((E, 3, 2))
        forces[..., 0] = np.bincount(slot, weights=force[:, 0], minlength=E * 3).reshape(E, 3)
        forces[..., 1] = np.bincount(slot, weights=force[:, 1], minlength=E * 3).reshape(E, 3)
        np.copyto(out, forces[:, :2], where=envs[:, None, None])


def _read_source(data: mujoco.MjData, name: str, n_muscles: int) -> np.ndarray:
    a = getattr(data, name)
    return a[:n_muscles] if name.startswith("actuator_") else a.reshape(-1)


def _buffer_window(data: mujoco.MjData, n_muscles: int) -> tuple[np.ndarray, np.ndarray]:
    """(window, columns): a flat float64 view of `data`'s main buffer from `qpos` on, and the positions in it of
    READ_FIELDS, so one `take` copies every reading out. MuJoCo allocates these arrays in one buffer
    (mjData.buffer, `nbuffer` bytes) for the data's lifetime; the view keeps `data.qpos`, hence the data, alive."""
    base = data.qpos
    address = base.__array_interface__["data"][0]
    columns = []
    for name in READ_FIELDS:
        a = _read_source(data, name, n_muscles)
        offset = a.__array_interface__["data"][0] - address
        if offset < 0 or offset % 8 or a.dtype != np.float64 or not a.flags.c_contiguous:
            raise RuntimeError(f"MjData.{name} is not where the batched walker expects it (after qpos)")
        columns.append(np.arange(a.size) + offset // 8)
    columns = np.concatenate(columns)
    span = int(columns.max()) + 1
    if span * 8 > data.nbuffer:
        raise RuntimeError("the readings span more than MjData's main buffer")
    window = np.lib.stride_tricks.as_strided(base, shape=(span,), strides=(8,), writeable=False)
    return window, columns.astype(np.intp)


def _sequence(values, n: int, what: str) -> list:
    values = list(values)
    if len(values) != n:
        raise ValueError(f"{what}: expected one value per env ({n}), got {len(values)}")
    return values


def _per_env(value, n: int, what: str, kind: type, sequence_item: bool = False) -> list:
    """One value per env from None, one value for all (a `kind`, or for `sequence_item` a sequence of
    `kind`), or a sequence of n of those; ValueError otherwise."""
    if value is None:
        return [() if sequence_item else None] * n
    if sequence_item:
        items = list(value)
        if all(isinstance(v, kind) for v in items):
            return [items] * n
        items = _sequence(items, n, what)
        for v in items:
            if isinstance(v, kind) or not all(isinstance(p, kind) for p in v):
                raise ValueError(f"{what}: expected a sequence of {kind.__name__} or one such sequence per env")
        return items
    if isinstance(value, kind):
        return [value] * n
    items = _sequence(value, n, what)
    for v in items:
        if v is not None and not isinstance(v, kind):
            raise ValueError(f"{what}: expected a {kind.__name__} (or None) per env, got {type(v).__name__}")
    return items


def _rows(values, shape: tuple[int, int], what: str) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    if a.shape != shape:
        raise ValueError(f"{what} must have shape {shape} (one row per env), not {a.shape}")
    return a

