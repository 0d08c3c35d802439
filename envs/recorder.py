"""Per-control-step recording of a walker run, exported as a `reflexdsl.trajectory.Trajectory` (.sto / .npz)."""

from __future__ import annotations

import math

import numpy as np

from reflexdsl.trajectory import Trajectory


class Recorder:
    """Collects one row per control step, taken just before the physics integrates that step."""

    def __init__(self, body, residual_names: tuple[str, ...] = ()):
        self.body = body
        self.residual_names = tuple(residual_names)
        self.clear()

    def clear(self) -> None:
        self.rows: list[np.ndarray] = []

    @property
    def names(self) -> list[str]:
        b = self.body
        names = list(b.coordinates) + [f"{c}_u" for c in b.coordinates]
        names += ["com_pos_x", "com_pos_y", "com_vel_x", "com_vel_y", "grf_r_x", "grf_r_y", "grf_l_x", "grf_l_y",
                  "phase_r", "phase_l", "push_force"]
        for kind in ("excitation", "activation", "force"):
            names += [f"{m}.{kind}" for m in b.muscle_names]
        names += [f"limit_torque.{dof}" for dof in b.leg_dofs]
        names += [f"residual.{r}" for r in self.residual_names]
        names += ["target_speed"]
        return names

    def record(self, walker, residual: np.ndarray | None) -> None:
        self.record_state(walker.h, walker.data, walker.time, walker.foot_force, walker.phase[0], walker.torso,
                          walker.excitation, residual, walker.target_speed)

    def record_state(self, h, d, time: float, foot_force: np.ndarray, phase: np.ndarray, torso: int,
                     excitation: np.ndarray, residual: np.ndarray | None, target_speed: float = math.nan) -> None:
        """One row from one walker's data `d` and readings (a `Walker`'s, or one env's of a `BatchWalker`), and
        the target speed in force during the step (the last column, `target_speed`)."""
        com, comv = h.com(d)
        n = h.n_muscles
        row = np.concatenate([
            [time],
            d.qpos[h.qpos_index], d.qvel[h.qvel_index],
            com, comv,
            foot_force.reshape(-1),
            phase,
            [-d.xfrc_applied[torso, 0]],
            excitation, d.act[:n], -d.actuator_force[:n],
            h.limit_torques(d),
            (np.asarray(residual).reshape(-1) if residual is not None else np.zeros(len(self.residual_names))),
            [target_speed],
        ])
        self.rows.append(row)

    def trajectory(self, meta: dict | None = None) -> Trajectory:
        names = self.names
        data = np.array(self.rows) if self.rows else np.zeros((0, len(names) + 1))
        columns = {n: data[:, k + 1] for k, n in enumerate(names)}
        return Trajectory(data[:, 0], columns, dict(meta or {}))
