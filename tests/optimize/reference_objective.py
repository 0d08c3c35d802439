"""Test oracle: the objective's episode loop and candidate scoring as they were before the batched walker (one
`Walker` per episode, commit 7485dd5). Everything else (settings, search space, starts, perturbations) is the live
module's, so only what the batched runner replaced is kept here."""

from __future__ import annotations

import math

import numpy as np

from reflexdsl.optimize.objective import (
    EpisodeSettings,
    SearchSpace,
    SlotPerturbation,
    _score,
    initial_states,
    perturbed_episodes,
    slot_costs,
)


def run_episode(walker, init, settings: EpisodeSettings, perturbation: SlotPerturbation | None = None,
                keep_inputs: bool = False) -> dict:
    """Simulate one episode and return its cost terms and summary.  The kernel's inputs per control step
    (sensors, phases, residual actions) are recorded when the slot-activity term needs them, and returned as
    "inputs" with `keep_inputs`."""
    w = settings.weights
    walker.reset(init, settings.target_speed)
    duration_s = settings.duration_s
    if perturbation is not None and settings.perturbed_duration_s is not None:
        duration_s = settings.perturbed_duration_s
    n_steps = int(round(duration_s / walker.control_dt))
    kernel = walker.kernel
    n_slots = len(kernel.residual_names)
    actions = (perturbation.actions(n_steps, n_slots, walker.control_dt, settings.slot_ou_tau_s)
               if perturbation is not None else None)
    record = keep_inputs or (w.scores_slots and n_slots > 0)
    if record:
        sensors = {key: np.zeros((n_steps, value.size)) for key, value in walker.sensors.items()}
        phases = np.zeros((n_steps, 2), dtype=np.intp)
    settle_steps = int(round(w.settle_s / walker.control_dt))
    window_steps = int(round(1.0 / walker.control_dt))
    volume = walker.h.muscles.max_isometric_force * walker.h.muscles.optimal_fiber_length
    volume = volume / volume.sum()
    bw = walker.h.body_weight
    h, d = walker.h, walker.data
    effort = grf = limit = pitch = 0.0
    x_settle = None
    window_speeds: list[float] = []
    x_window = None
    steps = 0
    alive = True
    for step in range(n_steps):
        if record:
            for key, value in walker.sensors.items():
                sensors[key][step] = value.ravel()
        alive = walker.control_step(None if actions is None else actions[step])
        if record:
            phases[step] = walker.phase[0]
        steps += 1
        if not alive:
            break
        a = d.act[:18]
        effort += float(np.dot(volume, a * a * a))
        ff = walker.foot_force[:, 1] / bw
        grf += max(0.0, ff[0] - w.grf_limit_bw) + max(0.0, ff[1] - w.grf_limit_bw)
        tau = np.abs(h.limit_torques(d)) - w.joint_limit_free_Nm
        limit += float(np.sum(tau[tau > 0]))
        pitch += (d.qpos[h.tilt_q] - w.target_pitch) ** 2
        if step + 1 == settle_steps:
            x_settle = float(h.com(d)[0][0])
            x_window = x_settle
        elif x_window is not None and (step + 1 - settle_steps) % window_steps == 0:
            x_now = float(h.com(d)[0][0])
            window_speeds.append((x_now - x_window) / 1.0)
            x_window = x_now
    t_end = steps * walker.control_dt
    survived = alive and walker.error is None
    x_end = float(h.com(d)[0][0]) if walker.error is None else (x_settle or 0.0)
    if x_settle is not None and t_end > w.settle_s + 0.5:
        mean_speed = (x_end - x_settle) / (t_end - w.settle_s)
    else:
        mean_speed = 0.0
    n = max(steps, 1)
    target = settings.target_speed
    speed_var = math.sqrt(np.mean([(v - target) ** 2 for v in window_speeds])) if window_speeds else target
    terms = {
        "fall": w.fall * (1.0 - t_end / duration_s) if not survived else 0.0,
        "speed": w.speed * abs(mean_speed - target),
        "speed_variation": w.speed_variation * speed_var,
        "effort": w.effort * (effort / n) / max(mean_speed, 0.3),
        "grf": w.grf * grf / n,
        "joint_limit": w.joint_limit * limit / n,
        "pitch": w.pitch * pitch / n,
    }
    inputs = None
    if record:
        inputs = {"sensors": {k: v[:steps] for k, v in sensors.items()}, "phases": phases[:steps],
                  "residual": None if actions is None else actions[:steps]}
    if w.scores_slots and n_slots > 0:
        terms.update(slot_costs(kernel, kernel.params, inputs, w))
    if not all(math.isfinite(v) for v in terms.values()):
        terms = {k: (v if math.isfinite(v) else 1e3) for k, v in terms.items()}
    out = {"cost": float(sum(terms.values())), "terms": terms, "time": t_end, "survived": bool(survived),
           "speed": float(mean_speed), "error": walker.error}
    if keep_inputs:
        out["inputs"] = inputs
    return out


class Evaluator:
    """Scores candidate vectors; one per worker process (it owns a compiled kernel and a walker)."""

    def __init__(self, topology_text: str, topology_name: str, settings: EpisodeSettings, space_names: list[str]):
        import reflexdsl
        from reflexdsl.envs.walker import Walker

        topo = reflexdsl.loads(topology_text, filename=topology_name)
        self.kernel = reflexdsl.compile(topo, dt=0.005, n_envs=1)
        self.walker = Walker(self.kernel)
        self.settings = settings
        self.space = SearchSpace.from_kernel(self.kernel)
        if self.space.names != space_names:
            raise ValueError("worker search space differs from the driver's")

    def __call__(self, x: np.ndarray, generation: int = 0) -> dict:
        params, offsets, height = self.space.split(x)
        self.kernel.params = params
        episodes = []
        for init in initial_states(self.settings, offsets, height):
            episodes.append(run_episode(self.walker, init, self.settings))
        n_plain = len(episodes)
        n_slots = len(self.kernel.residual_names)
        for init, perturbation in perturbed_episodes(self.settings, offsets, height, n_slots, generation):
            episodes.append(run_episode(self.walker, init, self.settings, perturbation))
        return _score(episodes, n_plain)  # the aggregation did not change; only the episodes are the oracle's
