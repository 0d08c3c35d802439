"""The reference interpreter: the paper's equations (§3.3–3.4) transcribed literally, one pathway at a time.

Slow on purpose and independent of the lowering: it walks the resolved topology, keeps its own sensor
history as a list of samples, and evaluates

    u_i = clamp( Σ_{g active for i's leg} [ C + kp·(θ(t−d) − ref) + kd·θ̇(t−d)
                                             + Σ_j KL·g(l̃_j(t−d) − L0) + KV·g(ṽ_j(t−d) − V0) + KF·g(f̃_j(t−d) − F0) ] )

with p = p0·(1 + λ·a) for the parameters named by residual slots, and a window (ConditionalMuscleReflex)
leaving only C while the delayed DOF is outside [min, max] and moving further out.  It is the test oracle
for the kernel; it has the same interface (params, reset, step).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from reflexdsl.lang.model.names import field_names, parameter_table
from reflexdsl.lang.model.topology import GAIT_PHASES, SENSE_FIELDS, Param, Topology
from reflexdsl.lang.passes.defaults import DEFAULT_RESIDUAL_SCALE
from reflexdsl.lang.passes.pipeline import resolve


class ReferenceInterpreter:
    def __init__(self, topo: Topology, dt: float = 0.005, n_envs: int = 1, residual: list[str] | None = None):
        self.topo = resolve(topo)
        self.dt = dt
        self.n_envs = n_envs
        self.table = parameter_table(self.topo)
        self.param_names = self.table.names
        self.params = np.array([s.value for s in self.table.specs], dtype=float)
        legs = self.topo.leg_names
        self.muscles = tuple(f"{m}_{leg}" for leg in legs for m in self.topo.muscle_names)
        self.dofs = tuple(f"{d}_{leg}" for leg in legs for d in self.topo.dof_names)
        if residual is not None:
            self.residual_names = tuple(f"a{i + 1}" for i in range(len(residual)))
            refs = list(residual)
        elif self.topo.residual is not None:
            self.residual_names = tuple(s.name for s in self.topo.residual.slots)
            refs = [s.ref for s in self.topo.residual.slots]
        else:
            self.residual_names, refs = (), []
        self.residual_params = tuple(self.table.canonical(r) for r in refs)
        scale = self.topo.residual.scale if self.topo.residual is not None else None
        self.residual_scale = DEFAULT_RESIDUAL_SCALE if scale is None else float(scale.value)
        self.history: list[list[dict[str, np.ndarray]]] = [[] for _ in range(n_envs)]
        self.max_steps = max([self._steps(p) for _b, p in self.topo.pathways()] + [0])

    def _steps(self, p) -> int:
        seconds = p.delay.seconds if p.delay is not None else 0.0
        return int(round(seconds / self.dt))

    def reset(self, mask=None) -> None:
        for e in range(self.n_envs):
            if mask is None or bool(np.asarray(mask)[e]):
                self.history[e] = []

    def _value(self, group: str, p, fld: str, lit: Param, a: np.ndarray) -> float:
        if not lit.tunable:
            return float(lit.value.value)
        name = field_names(self.topo, group, p, fld)[0]
        value = float(self.params[self.table.index[name]])
        if name in self.residual_params:
            k = self.residual_params.index(name)
            value = value * (1.0 + self.residual_scale * float(a[k]))
        return value

    def step(self, sensors: Mapping[str, np.ndarray], phase, residual=None) -> np.ndarray:
        topo = self.topo
        phase = np.asarray(phase)
        k = len(self.residual_names)
        actions = np.zeros((self.n_envs, k)) if residual is None else np.asarray(residual, dtype=float).reshape(
            self.n_envs, k)
        lo, hi = (float(v.value) for v in topo.output)
        out = np.zeros((self.n_envs, len(self.muscles)))
        for e in range(self.n_envs):
            sample = {key: np.array(np.asarray(value, dtype=float)[e], dtype=float) for key, value in sensors.items()}
            self.history[e].append(sample)
            if len(self.history[e]) > self.max_steps + 1:
                self.history[e].pop(0)
            u = np.zeros(len(self.muscles))
            for block, p in topo.pathways():
                group = topo.group(block.group)
                leg = topo.leg_names.index(p.leg)
                if GAIT_PHASES[int(phase[e, leg])] not in group.phases:
                    continue
                past = self.history[e][max(len(self.history[e]) - 1 - self._steps(p), 0)]
                a = actions[e]
                contribution = self._value(block.group, p, "C", p.const, a) if p.const is not None else 0.0
                gated = False
                if p.window is not None:
                    d = self.dofs.index(f"{p.window.dof}_{p.leg}")
                    q, qd = float(past["dof_pos"][d]), float(past["dof_vel"][d])
                    q_min = (self._value(block.group, p, "pos_min", p.window.pos_min, a)
                             if p.window.pos_min is not None else -np.inf)
                    q_max = (self._value(block.group, p, "pos_max", p.window.pos_max, a)
                             if p.window.pos_max is not None else np.inf)
                    gated = (q > q_max and qd > 0) or (q < q_min and qd < 0)
                if not gated:
                    for term in p.senses:
                        gain_f, rest_f = SENSE_FIELDS[term.sense]
                        j = self.muscles.index(f"{p.source_name}_{p.leg}")
                        delta = float(past[term.sense][j]) - self._value(block.group, p, rest_f, term.rest, a)
                        if term.clip:
                            delta = max(0.0, delta)
                        contribution += self._value(block.group, p, gain_f, term.gain, a) * delta
                    if p.pd is not None:
                        theta, theta_rate = float(past["trunk_pitch"]), float(past["trunk_pitch_rate"])
                        kp = self._value(block.group, p, "KP", p.pd.kp, a)
                        kd = self._value(block.group, p, "KD", p.pd.kd, a)
                        ref = self._value(block.group, p, "P0", p.pd.ref, a)
                        contribution += kp * (theta - ref) + kd * theta_rate
                u[self.muscles.index(f"{p.target}_{p.leg}")] += contribution
            out[e] = np.minimum(np.maximum(u, lo), hi)
        return out
