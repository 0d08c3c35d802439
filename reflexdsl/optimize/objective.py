"""The gait objective CMA-ES minimizes: survive, hold the target speed, walk cheaply and softly.

In the spirit of SCONE's gait measure (reference h0918.md end of §8). Every term and weight is listed in
`ObjectiveWeights` and documented in docs/OPTIMIZE.md. The human reference bands stay out of the objective,
as in the paper: they are for evaluation only.

A candidate is a vector over `SearchSpace.names`: the topology's tunable parameters, then the initial-state
offsets (rad) and the pelvis height offset (m). It is scored from several initial states (the nominal one and
seeded perturbations of it, the same for every candidate) and its cost is the mean over them.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

INIT_OFFSET_COORDINATES = ("pelvis_tilt", "hip_flexion_r", "knee_angle_r", "ankle_angle_r",
                           "hip_flexion_l", "knee_angle_l", "ankle_angle_l")
PELVIS_HEIGHT = "pelvis_height_offset"


@dataclass
class ObjectiveWeights:
    fall: float = 100.0  # × fraction of the episode not survived
    speed: float = 20.0  # × |mean speed − target| (m/s), mean over [settle_s, end]
    speed_variation: float = 5.0  # × RMS over 1-s windows of (window speed − target) (m/s)
    effort: float = 20.0  # × volume-weighted mean cubed activation per m/s (a cost-of-transport proxy)
    grf: float = 10.0  # × mean over time of Σ_feet [F_y/BW − grf_limit_bw]_+
    grf_limit_bw: float = 1.4
    joint_limit: float = 0.05  # × mean over time of Σ_joints [|τ_limit| − joint_limit_free_Nm]_+  (N·m)
    joint_limit_free_Nm: float = 2.0
    pitch: float = 50.0  # × mean over time of (pelvis tilt − target_pitch)² (rad²)
    target_pitch: float = -0.105
    settle_s: float = 2.0  # speed is measured after this much time

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class EpisodeSettings:
    target_speed: float = 1.2
    duration_s: float = 10.0
    n_initial_states: int = 3
    position_noise: float = 0.02  # rad, for the perturbed initial states
    velocity_noise: float = 0.1  # rad/s and m/s
    noise_seed: int = 12345
    weights: ObjectiveWeights = field(default_factory=ObjectiveWeights)


@dataclass
class SearchSpace:
    """The optimized vector: kernel parameters, then initial-state offsets and the pelvis height offset."""

    names: list[str]
    x0: np.ndarray
    std: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    n_kernel: int

    @classmethod
    def from_kernel(cls, kernel, init_offsets: dict[str, float] | None = None,
                    pelvis_height_offset: float = 0.0) -> SearchSpace:
        init_offsets = init_offsets or {}
        names = list(kernel.param_names) + [f"init.{c}" for c in INIT_OFFSET_COORDINATES] + [PELVIS_HEIGHT]
        x0 = np.concatenate([kernel.params, [init_offsets.get(c, 0.0) for c in INIT_OFFSET_COORDINATES],
                             [pelvis_height_offset]])
        std = np.concatenate([kernel.param_std, np.full(7, 0.01), [0.005]])
        lower = np.concatenate([kernel.param_lower, np.full(7, -0.5), [-0.03]])
        upper = np.concatenate([kernel.param_upper, np.full(7, 0.5), [0.06]])
        return cls(names, x0.astype(float), std.astype(float), lower.astype(float), upper.astype(float),
                   len(kernel.param_names))

    def split(self, x: np.ndarray) -> tuple[np.ndarray, dict[str, float], float]:
        x = np.clip(np.asarray(x, dtype=float), self.lower, self.upper)
        k = self.n_kernel
        offsets = {c: float(v) for c, v in zip(INIT_OFFSET_COORDINATES, x[k:k + 7], strict=True)}
        return x[:k], offsets, float(x[k + 7])


def initial_states(settings: EpisodeSettings, offsets: dict[str, float], pelvis_height_offset: float):
    """The nominal initial state and `n − 1` seeded perturbations (identical for every candidate)."""
    from reflexdsl.envs.model import COORDINATES
    from reflexdsl.envs.walker import InitialState

    states = [InitialState(dict(offsets), pelvis_height_offset)]
    rng = np.random.default_rng(settings.noise_seed)
    for _ in range(settings.n_initial_states - 1):
        perturbed = dict(offsets)
        for c in INIT_OFFSET_COORDINATES:
            perturbed[c] = perturbed.get(c, 0.0) + float(rng.normal(0.0, settings.position_noise))
        velocity = dict(zip(COORDINATES, rng.normal(0.0, settings.velocity_noise, 9), strict=True))
        states.append(InitialState(perturbed, pelvis_height_offset, velocity_offsets=velocity))
    return states


def run_episode(walker, init, settings: EpisodeSettings) -> dict:
    """Simulate one episode and return its cost terms and summary (nothing recorded per step)."""
    w = settings.weights
    walker.reset(init, settings.target_speed)
    n_steps = int(round(settings.duration_s / walker.control_dt))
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
        alive = walker.control_step()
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
        "fall": w.fall * (1.0 - t_end / settings.duration_s) if not survived else 0.0,
        "speed": w.speed * abs(mean_speed - target),
        "speed_variation": w.speed_variation * speed_var,
        "effort": w.effort * (effort / n) / max(mean_speed, 0.3),
        "grf": w.grf * grf / n,
        "joint_limit": w.joint_limit * limit / n,
        "pitch": w.pitch * pitch / n,
    }
    if not all(math.isfinite(v) for v in terms.values()):
        terms = {k: (v if math.isfinite(v) else 1e3) for k, v in terms.items()}
    return {"cost": float(sum(terms.values())), "terms": terms, "time": t_end, "survived": bool(survived),
            "speed": float(mean_speed), "error": walker.error}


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

    def __call__(self, x: np.ndarray) -> dict:
        params, offsets, height = self.space.split(x)
        self.kernel.params = params
        episodes = []
        for init in initial_states(self.settings, offsets, height):
            episodes.append(run_episode(self.walker, init, self.settings))
        cost = float(np.mean([e["cost"] for e in episodes]))
        terms = {k: float(np.mean([e["terms"][k] for e in episodes])) for k in episodes[0]["terms"]}
        return {"cost": cost, "terms": terms, "survived": sum(e["survived"] for e in episodes),
                "speed": float(np.mean([e["speed"] for e in episodes])),
                "sim_time": float(sum(e["time"] for e in episodes)),
                "min_time": float(min(e["time"] for e in episodes))}
