"""The gait objective CMA-ES minimizes: survive, hold the target speed, walk cheaply and softly.

In the spirit of SCONE's gait measure (docs/MODEL.md, "SCONE's gait measure"). Every term and weight is listed in
`ObjectiveWeights` and documented in docs/OPTIMIZE.md. The human reference bands stay out of the objective,
as in the paper: they are for evaluation only.

A candidate is a vector over `SearchSpace.names`: the topology's tunable parameters, then the initial-state
offsets (rad) and the pelvis height offset (m). It is scored from several initial states (the nominal one and
seeded perturbations of it, the same for every candidate) and its cost is the mean over them.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass, field

import numpy as np

from reflexdsl.lang.backend.activity import active_share, sensor_rows, slot_authority, slot_terms, trace_terms

PELVIS_HEIGHT = "pelvis_height_offset"


@functools.lru_cache(maxsize=16)
def body_coordinates(body: str | None = None) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(the coordinates an initial-state offset may move: the trunk pitch and the leg DOFs, every coordinate) of
    a body (a registered name or a description path; None: the default body)."""
    from reflexdsl.bodyfile import load_body_description
    from reflexdsl.resources import DEFAULT_BODY

    desc = load_body_description(body or DEFAULT_BODY)
    return (desc.root.pitch, *desc.leg_coordinates()), desc.coordinates()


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
    slot_activity: float = 0.0  # × Σ_slots [slot_min_share − active share of the slot's terms]_+ (off by default)
    slot_min_share: float = 0.2  # a slot's terms should be active in at least this share of their group's time
    slot_reach: float = 0.0  # × Σ_slots [slot_min_share − reaching share]_+: active with the target not clamped at
    # an output bound (off by default; a signed term can sit active under the 0.01 floor and move nothing)
    slot_authority: float = 0.0  # × Σ_slots [authority − slot_authority_max]_+ (off by default): how far a = ±0.5
    slot_authority_max: float = 0.1  # on the slot moves its muscles' stimulation, open loop (reflexdsl inspect)

    @property
    def scores_slots(self) -> bool:
        return self.slot_activity > 0 or self.slot_reach > 0 or self.slot_authority > 0

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class FamilySettings:
    """A speed family optimized jointly (docs/OPTIMIZE.md, "Speed families"): one parameter set per knot speed,
    linear in the target speed between knots. Every candidate walks `n_initial_states` episodes at each of
    `speeds` (the family at that speed) and one from the nominal start under each of `schedules` (profiles in
    envs/speed.py's one-line form), its parameters following the target as it changes. Only the `free` knots
    move; the others keep their start values."""

    knots: tuple[float, ...]
    free: tuple[float, ...]
    speeds: tuple[float, ...]
    schedules: tuple[str, ...] = ()
    transition_rate: float | None = None  # m/s per s: how fast the parameters follow a changing target
    deceleration_rate: float | None = None  # m/s per s for a falling target (None: transition_rate)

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
    # Robustness to a residual policy's exploration: `perturbed_states` extra episodes per candidate, each from a
    # noisy start with the residual slots perturbed, drawn anew every generation (the same for every candidate
    # of a generation).  Constant offsets put ±slot_offset on one random slot; the Ornstein–Uhlenbeck a(t) has
    # stationary std slot_ou_std and time constant slot_ou_tau_s on every slot.  With both, episodes alternate.
    # "every-slot" instead: one episode per slot and sign (±slot_offset), then `perturbed_states` OU episodes.
    # Without resampling every generation sees generation 0's set (a deterministic objective).
    perturbed_states: int = 0
    slot_offset: float = 0.0
    slot_ou_std: float = 0.0
    slot_ou_tau_s: float = 0.5
    perturbation_design: str = "random"  # "random" | "every-slot"
    resample_perturbations: bool = True
    perturbed_duration_s: float | None = None  # None: duration_s
    family: FamilySettings | None = None  # a speed family instead of one parameter set

    def as_dict(self) -> dict:
        out = asdict(self)
        out.pop("weights")
        if self.family is None:
            out.pop("family")
        return out


@dataclass
class SearchSpace:
    """The optimized vector: kernel parameters, then initial-state offsets and the pelvis height offset."""

    names: list[str]
    x0: np.ndarray
    std: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    n_kernel: int
    body: str | None = None  # the body the kernel drives (None: the default body)
    knots: tuple[float, ...] = ()  # a family's knot speeds (empty: one parameter set)

    @property
    def offset_coordinates(self) -> tuple[str, ...]:
        return body_coordinates(self.body)[0]

    @classmethod
    def from_kernel(cls, kernel, init_offsets: dict[str, float] | None = None,
                    pelvis_height_offset: float = 0.0, body: str | None = None) -> SearchSpace:
        from reflexdsl.envs.model import body_for_muscles

        body = body or getattr(kernel, "model", None) or body_for_muscles(kernel.muscles)
        coordinates = body_coordinates(body)[0]
        n = len(coordinates)
        init_offsets = init_offsets or {}
        names = list(kernel.param_names) + [f"init.{c}" for c in coordinates] + [PELVIS_HEIGHT]
        x0 = np.concatenate([kernel.params, [init_offsets.get(c, 0.0) for c in coordinates],
                             [pelvis_height_offset]])
        std = np.concatenate([kernel.param_std, np.full(n, 0.01), [0.005]])
        lower = np.concatenate([kernel.param_lower, np.full(n, -0.5), [-0.03]])
        upper = np.concatenate([kernel.param_upper, np.full(n, 0.5), [0.06]])
        return cls(names, x0.astype(float), std.astype(float), lower.astype(float), upper.astype(float),
                   len(kernel.param_names), body)

    @classmethod
    def for_family(cls, base: SearchSpace, knots: tuple[float, ...], starts: list[np.ndarray],
                   free: tuple[float, ...]) -> SearchSpace:
        """One copy of `base` per knot speed (names `V/NAME`), starting at `starts[k]`; the knots not in `free`
        get std 0 (held)."""
        size = len(base.names)
        names = [f"{v:g}/{n}" for v in knots for n in base.names]
        std = np.concatenate([base.std if v in free else np.zeros(size) for v in knots])
        space = cls(names, np.concatenate(starts).astype(float), std, np.tile(base.lower, len(knots)),
                    np.tile(base.upper, len(knots)), base.n_kernel, base.body)
        space.knots = tuple(knots)
        return space

    def split_family(self, x: np.ndarray) -> list[tuple[np.ndarray, dict[str, float], float]]:
        """A family vector as (params, offsets, pelvis height) per knot."""
        x = np.clip(np.asarray(x, dtype=float), self.lower, self.upper)
        size = len(self.names) // len(self.knots)
        single = SearchSpace(self.names[:size], self.x0[:size], self.std[:size], self.lower[:size],
                             self.upper[:size], self.n_kernel, self.body)
        return [single.split(x[k * size:(k + 1) * size]) for k in range(len(self.knots))]

    def family(self, x: np.ndarray, transition_rate: float | None = None,
               deceleration_rate: float | None = None):
        """A family vector as the speed family it stands for (a paramfile.ParamFamily of no file: its knots,
        interpolated as a family file's are)."""
        from reflexdsl.lang.tools.paramfile import Knot, ParamFamily

        knots = [Knot(speed, params, offsets, height)
                 for speed, (params, offsets, height) in zip(self.knots, self.split_family(x), strict=True)]
        names = tuple(n.partition("/")[2] for n in self.names[:self.n_kernel])
        return ParamFamily("<candidate>", "", "", names, knots, transition_rate=transition_rate,
                           deceleration_rate=deceleration_rate)

    def split(self, x: np.ndarray) -> tuple[np.ndarray, dict[str, float], float]:
        x = np.clip(np.asarray(x, dtype=float), self.lower, self.upper)
        k = self.n_kernel
        coordinates = self.offset_coordinates
        offsets = {c: float(v) for c, v in zip(coordinates, x[k:k + len(coordinates)], strict=True)}
        return x[:k], offsets, float(x[k + len(coordinates)])


def _noisy_start(rng: np.random.Generator, settings: EpisodeSettings, offsets: dict[str, float],
                 pelvis_height_offset: float, body: str | None = None):
    """The nominal start with seeded position offsets N(0, position_noise) and velocity offsets N(0, velocity_noise)."""
    from reflexdsl.envs.walker import InitialState

    offset_coordinates, coordinates = body_coordinates(body)
    perturbed = dict(offsets)
    for c in offset_coordinates:
        perturbed[c] = perturbed.get(c, 0.0) + float(rng.normal(0.0, settings.position_noise))
    velocity = dict(zip(coordinates, rng.normal(0.0, settings.velocity_noise, len(coordinates)), strict=True))
    return InitialState(perturbed, pelvis_height_offset, velocity_offsets=velocity)


def initial_states(settings: EpisodeSettings, offsets: dict[str, float], pelvis_height_offset: float,
                   body: str | None = None):
    """The nominal initial state and `n − 1` seeded perturbations (identical for every candidate)."""
    from reflexdsl.envs.walker import InitialState

    rng = np.random.default_rng(settings.noise_seed)
    return [InitialState(dict(offsets), pelvis_height_offset)] + [
        _noisy_start(rng, settings, offsets, pelvis_height_offset, body) for _ in range(settings.n_initial_states - 1)]

@dataclass
class SlotPerturbation:
    """A residual action for every control step of one episode: a constant offset or an OU process."""

    kind: str  # "offset" | "ou"
    slot: int = -1  # the slot a constant offset is on
    amplitude: float = 0.0  # the offset, or the OU stationary std
    seed: int = 0

    def actions(self, n_steps: int, n_slots: int, dt: float, tau_s: float) -> np.ndarray:
        a = np.zeros((n_steps, n_slots))
        if self.kind == "offset":
            a[:, self.slot] = self.amplitude
            return a
        rng = np.random.default_rng(self.seed)
        decay = math.exp(-dt / tau_s)
        kick = self.amplitude * math.sqrt(1.0 - decay * decay)
        state = rng.normal(0.0, self.amplitude, n_slots)
        for step in range(n_steps):
            a[step] = state
            state = decay * state + kick * rng.normal(0.0, 1.0, n_slots)
        return np.clip(a, -1.0, 1.0)


def perturbed_episodes(settings: EpisodeSettings, offsets: dict[str, float], pelvis_height_offset: float,
                       n_slots: int, generation: int, body: str | None = None):
    """The generation's `perturbed_states` (initial state, slot perturbation) pairs, the same for every candidate."""
    kinds = [k for k, on in (("offset", settings.slot_offset > 0), ("ou", settings.slot_ou_std > 0)) if on]
    if not kinds or n_slots == 0:
        return []
    if settings.perturbation_design not in ("random", "every-slot"):
        raise ValueError(f"unknown perturbation design {settings.perturbation_design!r}")
    generation = generation if settings.resample_perturbations else 0
    every_slot = settings.perturbation_design == "every-slot"
    n = settings.perturbed_states
    if every_slot:
        n = (2 * n_slots if settings.slot_offset > 0 else 0) + (n if settings.slot_ou_std > 0 else 0)
    out = []
    for k in range(n):
        rng = np.random.default_rng([settings.noise_seed, generation, k])
        init = _noisy_start(rng, settings, offsets, pelvis_height_offset, body)
        if every_slot:
            kind = "offset" if settings.slot_offset > 0 and k < 2 * n_slots else "ou"
        else:
            kind = kinds[k % len(kinds)]
        if kind == "offset" and every_slot:
            sign = 1.0 if k % 2 == 0 else -1.0
            perturbation = SlotPerturbation("offset", k // 2, sign * settings.slot_offset)
        elif kind == "offset":
            sign = 1.0 if rng.random() < 0.5 else -1.0
            perturbation = SlotPerturbation("offset", int(rng.integers(n_slots)), sign * settings.slot_offset)
        else:
            perturbation = SlotPerturbation("ou", amplitude=settings.slot_ou_std, seed=int(rng.integers(2**31)))
        out.append((init, perturbation))
    return out


@dataclass
class EpisodeJob:
    """One episode of a candidate: its kernel parameters, start, length and slot perturbation (None: a = 0)."""

    params: np.ndarray
    init: object  # reflexdsl.envs.walker.InitialState
    duration_s: float
    perturbation: SlotPerturbation | None = None
    target_speed: float | None = None  # None: the settings' target speed
    schedule: object = None  # an envs.speed.SpeedSchedule the target follows (None: constant)
    follow: object = None  # time (s) -> the parameter vector at the target then, or None if unchanged


def family_jobs(space: SearchSpace, settings: EpisodeSettings, x: np.ndarray) -> list[EpisodeJob]:
    """A family candidate's episodes: `n_initial_states` at each of the family's speeds, then one per schedule
    from its nominal start."""
    from reflexdsl.envs.speed import SpeedFollower, SpeedSchedule
    from reflexdsl.envs.walker import InitialState

    fam = settings.family
    family = space.family(x, fam.transition_rate, fam.deceleration_rate)
    jobs = []
    for speed in fam.speeds:
        start = family.start(speed)
        for init in initial_states(settings, start["init_offsets"], start["pelvis_height_offset"], space.body):
            jobs.append(EpisodeJob(family.vector(speed), init, settings.duration_s, target_speed=float(speed)))
    for text in fam.schedules:
        schedule = SpeedSchedule.parse(text)
        start = family.start(schedule.initial)
        follower = SpeedFollower(schedule, family)
        follower.reset()
        jobs.append(EpisodeJob(family.vector(schedule.initial),
                               InitialState(start["init_offsets"], start["pelvis_height_offset"]),
                               settings.duration_s, target_speed=schedule.initial, schedule=schedule,
                               follow=follower.params_at))
    return jobs


def candidate_jobs(space: SearchSpace, settings: EpisodeSettings, x: np.ndarray, generation: int,
                   n_slots: int) -> tuple[list[EpisodeJob], int]:
    """A candidate's episodes: the plain starts, then the perturbed ones; and how many are plain."""
    if settings.family is not None:
        jobs = family_jobs(space, settings, x)
        return jobs, len(jobs)
    params, offsets, height = space.split(x)
    jobs = [EpisodeJob(params, init, settings.duration_s)
            for init in initial_states(settings, offsets, height, space.body)]
    n_plain = len(jobs)
    jobs += [EpisodeJob(params, init, _perturbed_duration(settings), perturbation)
             for init, perturbation in perturbed_episodes(settings, offsets, height, n_slots, generation, space.body)]
    return jobs, n_plain


def _perturbed_duration(settings: EpisodeSettings) -> float:
    return settings.perturbed_duration_s if settings.perturbed_duration_s is not None else settings.duration_s


def run_episodes(walkers, jobs: list[EpisodeJob], settings: EpisodeSettings, keep_inputs: bool = False) -> list[dict]:
    """Simulate `jobs` (at most `walkers.n_envs`) side by side on a BatchWalker, one env each, and return each
    one's cost terms and summary. Every env's episode, and the cost accumulated along it, is the one a lone
    walker would give: the trajectories are BatchWalker's (bit-identical to Walker's) and every sum runs over
    one env's values in time order. The kernel's inputs per control step (sensors, phases, residual actions) are
    recorded when the slot-activity term needs them, and returned as "inputs" with `keep_inputs`."""
    w = settings.weights
    n_jobs = len(jobs)
    if not 0 < n_jobs <= walkers.n_envs:
        raise ValueError(f"{n_jobs} episodes for a batch of {walkers.n_envs} walkers")
    kernel, h, dt = walkers.kernel, walkers.h, walkers.control_dt
    n_slots = len(kernel.residual_names)
    envs = np.arange(n_jobs)
    for e, job in enumerate(jobs):
        if kernel.per_env_params:
            kernel.set_params(job.params, envs=[e])
        else:
            kernel.set_params(job.params)
    walkers.active[n_jobs:] = False  # envs this batch leaves unused are not stepped
    own_speeds = any(job.target_speed is not None for job in jobs)
    speeds = [settings.target_speed if job.target_speed is None else job.target_speed for job in jobs]
    walkers.reset(envs, [job.init for job in jobs], speeds if own_speeds else settings.target_speed)
    scheduled = [e for e, job in enumerate(jobs) if job.schedule is not None]
    window_targets: list[list[float]] = [[] for _ in range(n_jobs)]
    target_sum = np.zeros(n_jobs)
    n_steps = np.array([int(round(job.duration_s / dt)) for job in jobs])
    max_steps = int(n_steps.max())
    actions = [job.perturbation.actions(n, n_slots, dt, settings.slot_ou_tau_s) if job.perturbation else None
               for job, n in zip(jobs, n_steps, strict=True)]
    # every env's residual action at every step, zero where unperturbed: one row block per step, no loop over envs
    residual_steps = None
    if any(a is not None for a in actions):
        residual_steps = np.zeros((max_steps, walkers.n_envs, n_slots))
        for e, a in enumerate(actions):
            if a is not None:
                residual_steps[:len(a), e] = a
    score_slots = w.scores_slots and n_slots > 0
    record = keep_inputs or score_slots
    if record:
        sensors = {key: np.zeros((max_steps, n_jobs, value[0].size)) for key, value in walkers.sensors.items()}
        phases = np.zeros((max_steps, n_jobs, 2), dtype=np.intp)
    settle_steps = int(round(w.settle_s / dt))
    window_steps = int(round(1.0 / dt))
    n_muscles = h.n_muscles
    volume = h.muscles.max_isometric_force * h.muscles.optimal_fiber_length
    volume = volume / volume.sum()
    bw = h.body_weight
    sensordata, qpos = walkers.reading("sensordata")[:n_jobs], walkers.reading("qpos")[:n_jobs]
    com_x = h._com_xy[0]
    effort, grf, limit, pitch = (np.zeros(n_jobs) for _ in range(4))
    x_settle = np.full(n_jobs, np.nan)
    x_window = np.full(n_jobs, np.nan)
    window_speeds: list[list[float]] = [[] for _ in range(n_jobs)]
    steps = np.zeros(n_jobs, dtype=np.int64)
    alive = np.ones(n_jobs, dtype=bool)
    datas = walkers.datas
    for step in range(max_steps):
        stepping = walkers.active[:n_jobs].copy()
        if not stepping.any():
            break
        if record:
            for key, value in walkers.sensors.items():
                sensors[key][step] = value[:n_jobs].reshape(n_jobs, -1)
        for e in scheduled:  # a scheduled episode's parameters follow its target (the family at v*(t))
            if stepping[e]:
                job = jobs[e]
                new = None if job.follow is None else job.follow(step * dt)
                if new is not None:
                    kernel.set_params(new, envs=[e])
                    walkers.set_gait(e, walkers._kernel_gait(e))
                target_sum[e] += job.schedule.at(step * dt)
        now = walkers.step(None if residual_steps is None else residual_steps[step])[:n_jobs]
        if record:
            phases[step] = walkers.phase[:n_jobs]
        steps += stepping
        alive[stepping] = now[stepping]
        ok = stepping & now
        for e in ok.nonzero()[0].tolist():
            d = datas[e]
            a = d.act[:n_muscles]
            effort[e] += float(np.dot(volume, a * a * a))
            tau = np.abs(h.limit_torques(d)) - w.joint_limit_free_Nm
            limit[e] += float(np.sum(tau[tau > 0]))
        ff = walkers.foot_force[:n_jobs, :, 1] / bw
        over = np.maximum(0.0, ff[:, 0] - w.grf_limit_bw) + np.maximum(0.0, ff[:, 1] - w.grf_limit_bw)
        tilt = (qpos[:, h.tilt_q] - w.target_pitch) ** 2
        grf[ok] += over[ok]
        pitch[ok] += tilt[ok]
        if step + 1 == settle_steps:
            x_settle[ok] = sensordata[ok, com_x]
            x_window[ok] = x_settle[ok]
            target_sum[:] = 0.0
        elif step + 1 > settle_steps and (step + 1 - settle_steps) % window_steps == 0:
            for e in (ok & ~np.isnan(x_window)).nonzero()[0].tolist():
                x_now = float(sensordata[e, com_x])
                window_speeds[e].append((x_now - x_window[e]) / 1.0)
                x_window[e] = x_now
                if jobs[e].schedule is not None:
                    window_targets[e].append(target_sum[e] / window_steps)
            target_sum[:] = 0.0
        done = ok & (steps >= n_steps)
        if done.any():
            walkers.active[:n_jobs][done] = False  # the episode's time is up: stop stepping it
    out = []
    for e, job in enumerate(jobs):
        target = settings.target_speed if job.target_speed is None else job.target_speed
        duration_s = job.duration_s
        t_end = int(steps[e]) * dt
        error = walkers.error[e]
        survived = bool(alive[e]) and error is None
        settled = not np.isnan(x_settle[e])
        x_end = float(h.com(datas[e])[0][0]) if error is None else (float(x_settle[e]) if settled else 0.0)
        if settled and t_end > w.settle_s + 0.5:
            mean_speed = (x_end - float(x_settle[e])) / (t_end - w.settle_s)
        else:
            mean_speed = 0.0
        n = max(int(steps[e]), 1)
        speeds = window_speeds[e]
        if job.schedule is not None:  # against the window's mean target: the error of every 1-s window, then their mean
            errors = [v - t for v, t in zip(speeds, window_targets[e], strict=True)]
            speed_error = float(np.mean(np.abs(errors))) if errors else target
            speed_var = math.sqrt(np.mean(np.square(errors))) if errors else target
        else:
            speed_error = abs(mean_speed - target)
            speed_var = math.sqrt(np.mean([(v - target) ** 2 for v in speeds])) if speeds else target
        terms = {
            "fall": w.fall * (1.0 - t_end / duration_s) if not survived else 0.0,
            "speed": w.speed * speed_error,
            "speed_variation": w.speed_variation * speed_var,
            "effort": w.effort * (float(effort[e]) / n) / max(mean_speed, 0.3),
            "grf": w.grf * float(grf[e]) / n,
            "joint_limit": w.joint_limit * float(limit[e]) / n,
            "pitch": w.pitch * float(pitch[e]) / n,
        }
        inputs = None
        if record:
            k = int(steps[e])
            inputs = {"sensors": {key: v[:k, e] for key, v in sensors.items()},
                      "phases": phases[:k, e], "residual": None if actions[e] is None else actions[e][:k]}
        if score_slots:
            terms.update(slot_costs(kernel, job.params, inputs, w))
        if not all(math.isfinite(v) for v in terms.values()):
            terms = {k: (v if math.isfinite(v) else 1e3) for k, v in terms.items()}
        result = {"cost": float(sum(terms.values())), "terms": terms, "time": t_end, "survived": survived,
                  "speed": float(mean_speed), "error": error}
        if keep_inputs:
            result["inputs"] = inputs
        out.append(result)
    return out


def run_episode(walkers, init, settings: EpisodeSettings, perturbation: SlotPerturbation | None = None,
                keep_inputs: bool = False, params: np.ndarray | None = None) -> dict:
    """One episode on env 0 of `walkers` (a BatchWalker); `params` default to the kernel's (its first env's)."""
    kernel = walkers.kernel
    if params is None:
        params = kernel.params[0] if kernel.per_env_params else kernel.params
    duration_s = _perturbed_duration(settings) if perturbation is not None else settings.duration_s
    return run_episodes(walkers, [EpisodeJob(np.array(params), init, duration_s, perturbation)], settings,
                        keep_inputs)[0]


def slot_costs(kernel, params, inputs: dict, w: ObjectiveWeights) -> dict[str, float]:
    """The weighted slot terms of one episode from its recorded inputs (sensors, phases, residual) and
    parameter vector: `slot_activity` and `slot_reach`, Σ over slots of how far the slot's active (reaching)
    share of its group's time falls short of `slot_min_share`; `slot_authority`, Σ over slots of how far its
    authority (`activity.slot_authority` at a = ±0.5) exceeds `slot_authority_max`. Only the terms whose
    weight is on are computed and returned."""
    plan = kernel.plan
    rows = sensor_rows(plan, inputs["sensors"])
    trace = trace_terms(plan, params, rows, inputs["phases"], inputs["residual"])  # shared by every slot term
    columns = slot_terms(plan)
    out: dict[str, float] = {}
    if w.slot_activity > 0:
        out["slot_activity"] = w.slot_activity * float(sum(
            max(0.0, w.slot_min_share - active_share(trace, cols)) for cols in columns))
    if w.slot_reach > 0:
        out["slot_reach"] = w.slot_reach * float(sum(
            max(0.0, w.slot_min_share - active_share(trace, cols, reaching=True)) for cols in columns))
    if w.slot_authority > 0:
        moves = slot_authority(plan, params, rows, inputs["phases"], inputs["residual"], base=trace)
        out["slot_authority"] = w.slot_authority * float(sum(max(0.0, m - w.slot_authority_max) for m in moves))
    return out


DEFAULT_BATCH_ENVS = 32  # walkers per BatchWalker call in a worker (docs/PERFORMANCE.md, "Batched walker")


class Evaluator:
    """Scores candidate vectors; one per worker process. It owns a kernel compiled for `batch_envs` envs with
    per-env parameters and a BatchWalker, and runs the episodes of its candidates side by side, up to
    `batch_envs` at a time; each candidate's score is what it would get alone."""

    def __init__(self, topology_text: str, topology_name: str, settings: EpisodeSettings, space_names: list[str],
                 batch_envs: int = DEFAULT_BATCH_ENVS):
        import reflexdsl
        from reflexdsl.envs.batch_walker import BatchWalker

        topo = reflexdsl.loads(topology_text, filename=topology_name)
        self.kernel = reflexdsl.compile(topo, dt=0.005, n_envs=batch_envs, per_env_params=True)
        self.walkers = BatchWalker(self.kernel)
        self.settings = settings
        self.space = SearchSpace.from_kernel(reflexdsl.compile(topo, dt=0.005, n_envs=1))
        if settings.family is not None:
            fam = settings.family
            self.space = SearchSpace.for_family(self.space, fam.knots, [self.space.x0] * len(fam.knots), fam.free)
        if self.space.names != space_names:
            raise ValueError("worker search space differs from the driver's")

    def __call__(self, x: np.ndarray, generation: int = 0) -> dict:
        return self.evaluate_many([x], generation)[0]

    def evaluate_many(self, xs: list[np.ndarray], generation: int = 0) -> list[dict]:
        n_slots = len(self.kernel.residual_names)
        jobs, owners, plain = [], [], []
        for k, x in enumerate(xs):
            candidate, n_plain = candidate_jobs(self.space, self.settings, x, generation, n_slots)
            jobs += candidate
            owners += [k] * len(candidate)
            plain.append(n_plain)
        size = self.walkers.n_envs
        episodes = []
        for first in range(0, len(jobs), size):
            episodes += run_episodes(self.walkers, jobs[first:first + size], self.settings)
        return [_score([e for e, o in zip(episodes, owners, strict=True) if o == k], plain[k]) for k in range(len(xs))]


def _score(episodes: list[dict], n_plain: int) -> dict:
    """A candidate's result: the mean cost and terms over its episodes, and what survived."""
    cost = float(np.mean([e["cost"] for e in episodes]))
    terms = {k: float(np.mean([e["terms"][k] for e in episodes])) for k in episodes[0]["terms"]}
    return {"cost": cost, "terms": terms, "survived": sum(e["survived"] for e in episodes),
            "survived_plain": sum(e["survived"] for e in episodes[:n_plain]),
            "survived_perturbed": sum(e["survived"] for e in episodes[n_plain:]),
            "episodes": len(episodes), "n_plain": n_plain,
            "speed": float(np.mean([e["speed"] for e in episodes])),
            "sim_time": float(sum(e["time"] for e in episodes)),
            "min_time": float(min(e["time"] for e in episodes))}
