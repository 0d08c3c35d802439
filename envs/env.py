"""Gymnasium environment: a body's walker (envs/model.py `Body`) with the compiled reflex kernel in the loop.

Modes:
- "reflex": the nominal reflex controller, no action (a zero-length action vector).
- "residual": action in [−1, 1]^k on the topology's residual slots, p = p0·(1 + λa) (the paper's method).
- "direct": one excitation per muscle in [0, 1] (the E2E-RL and DEP-RL baselines); the reflex kernel is not used.

One env step is `frame_skip` reflex control steps (default 5 × 5 ms = 25 ms, so a 25 s episode is 1000 steps,
as in the paper and depRL); the action is held over those control steps.
"""

from __future__ import annotations

import difflib
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from reflexdsl.bodyfile import load_body_description
from reflexdsl.limits import MAX_DT_S as MAX_CONTROL_DT
from reflexdsl.limits import (
    MAX_DURATION_S,
    MAX_POSITION_NOISE,
    MAX_STRENGTH,
    MAX_VELOCITY_NOISE,
    finite,
    number,
)
from reflexdsl.limits import MIN_DT_S as MIN_CONTROL_DT
from reflexdsl.resources import DEFAULT_TOPOLOGY, TOPOLOGIES

from .gait_phase import GaitThresholds
from .model import Body, body_of
from .observation import STANDARD, ObservationLayout, check_layout
from .randomization import Randomization
from .recorder import Recorder
from .reward import TERMS, RewardWeights, reward_terms
from .speed import SpeedDraw, SpeedFollower, SpeedSchedule, check_speed_changes, check_speed_range
from .walker import InitialState, Push, Walker

MODES = ("reflex", "residual", "direct")


def default_controller(body, topology, params):
    """(topology, params) of an env: as given, else the body's shipped ones (its description's `defaults`),
    else the default topology. ValueError for a body that ships no topology when none is given."""
    if topology is not None:
        return topology, params
    if body is None:
        return DEFAULT_TOPOLOGY, params
    desc = body.description if isinstance(body, Body) else load_body_description(body)
    if desc.defaults is None:
        raise ValueError(f"body {desc.name} ships no topology: give the topology")
    shipped = desc.defaults.params
    return TOPOLOGIES / desc.defaults.topology, params if params is not None or shipped is None else TOPOLOGIES / shipped


def compile_controller(topology, params=None, residual=None, dt: float = 0.005, speed: float | None = None):
    """Load and compile a topology (path, text-loaded Topology or kernel), then apply a parameter file (a
    per-speed file, or a speed family at `speed`).

    Returns (kernel, extra) where extra is the parameter file's free-form section ({} without one; a family's
    with its initial-state entries at `speed`).
    """
    kernel, family = load_controller(topology, params, residual, dt, speed)
    return kernel, (family.extra_at(speed) if family is not None else {})


def load_controller(topology, params=None, residual=None, dt: float = 0.005, speed: float | None = None):
    """`compile_controller`, returning (kernel, the parameter file as a ParamFamily or None). A per-speed file
    is a family of one knot, applied as it is; a family of several knots needs `speed` (ValueError)."""
    import reflexdsl
    from reflexdsl.lang.tools.paramfile import read_family

    if hasattr(topology, "step") and hasattr(topology, "param_names"):
        kernel = topology
        topo = None
    else:
        topo = reflexdsl.load(topology) if isinstance(topology, (str, Path)) else topology
        kernel = reflexdsl.compile(topo, dt=dt, n_envs=1, residual=residual)
    family = None
    if params is not None:
        if topo is None:
            raise ValueError("a parameter file needs the topology, not a precompiled kernel")
        family = read_family(params, topo)
        if family.varies and speed is None:
            raise ValueError(f"{params} is a speed family: give the target speed to take its parameters at")
        family.apply(kernel, speed)
    return kernel, family


# limits of the env's arguments (check_env_arguments): the walker's bounds come from reflexdsl/limits.py (as the
# commands use them), these are the env's own
MAX_FRAME_SKIP = 1000
MAX_RENDER_SIZE = 4096  # pixels per side


def _real(lo=None, hi=None, *, lo_open=False, optional=False):
    def check(name, value):
        if value is None and optional:
            return
        number(name, value, lo, hi, lo_open=lo_open)
    return check


def _whole(lo, hi):
    def check(name, value):
        if not lo <= number(name, value, whole=True) <= hi:
            raise ValueError(f"{name} must be a whole number in [{lo}, {hi}], got {value!r}")
    return check


def _flag(name, value):
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{name} must be true or false, got {value!r}")


def _mapping(value_check, what):
    def check(name, value):
        if value is None:
            return
        if not isinstance(value, dict):
            raise ValueError(f"{name} must be an object {{name: {what}}}, got {value!r}")
        for key, item in value.items():
            if not isinstance(key, str):
                raise ValueError(f"{name}: the names must be strings, got {key!r}")
            value_check(f"{name}[{key!r}]", item)
    return check


def _names(name, value):
    if value is not None and (not isinstance(value, list | tuple) or not all(isinstance(v, str) for v in value)):
        raise ValueError(f"{name} must be a list of parameter names, got {value!r}")


def _pushes(name, value):
    if value is not None and (not isinstance(value, list | tuple) or not all(isinstance(p, Push) for p in value)):
        raise ValueError(f"{name} must be a list of Push objects (from the command line: `walk`/`evaluate --push`), "
                         f"got {value!r}")


def _render_size(name, value):
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise ValueError(f"{name} must be (width, height), got {value!r}")
    for v in value:
        _whole(1, MAX_RENDER_SIZE)(name, v)


def _randomize(name, value):
    if value is not None:
        Randomization.from_mapping(value)


def _body(name, value):
    if value is not None and not isinstance(value, str | Path | Body):
        raise ValueError(f"body must be a registered body name or a .body.toml path, got {value!r}")


def _render_mode(name, value):
    if value is not None and value != "rgb_array":
        raise ValueError(f"render_mode must be 'rgb_array' or None, got {value!r}")


# what each argument of WalkEnv may be (besides mode, topology, params, target_speed, which are checked where
# they are read); a value outside raises ValueError naming the argument
ARGUMENT_CHECKS = {
    "duration_s": _real(0, MAX_DURATION_S, lo_open=True), "control_dt": _real(MIN_CONTROL_DT, MAX_CONTROL_DT),
    "frame_skip": _whole(1, MAX_FRAME_SKIP), "residual": _names, "reward": _mapping(_real(), "number"),
    "position_noise": _real(0, MAX_POSITION_NOISE), "velocity_noise": _real(0, MAX_VELOCITY_NOISE),
    "random_swap": _flag, "pushes": _pushes,
    "weakness": _mapping(_real(0, MAX_STRENGTH, lo_open=True), f"scale in (0, {MAX_STRENGTH:g}]"),
    "record": _flag, "render_mode": _render_mode, "render_size": _render_size,
    "init_offsets": _mapping(_real(-math.pi, math.pi), "radians in [-pi, pi]"),
    "pelvis_height_offset": _real(-0.5, 0.5, optional=True), "swap_legs": _flag, "randomize": _randomize,
    "body": _body, "observation": check_layout, "speed_range": check_speed_range,
    "speed_changes": check_speed_changes,
}


def check_env_arguments(arguments: dict[str, Any]) -> None:
    """ValueError naming the first argument of the walker env that is unknown, of the wrong type or out of its
    range (ARGUMENT_CHECKS): e.g. an `--env-kwarg` or a policy's recorded env_kwargs, before any env is built."""
    for name, value in arguments.items():
        check = ARGUMENT_CHECKS.get(name)
        if check is None:
            close = difflib.get_close_matches(str(name), list(ARGUMENT_CHECKS), n=1)
            known = f"did you mean {close[0]}?" if close else f"known: {', '.join(ARGUMENT_CHECKS)}"
            raise ValueError(f"the walker env has no argument {name!r} ({known})")
        check(name, value)


def initial_state_from_extra(extra: dict, **overrides) -> InitialState:
    return InitialState(
        offsets=dict(extra.get("init_offsets", {})),
        pelvis_height_offset=float(extra.get("pelvis_height_offset", 0.0)),
        **overrides,
    )


# ---------------------------------------------------------------------------------------------------------------
# What WalkEnv and the vector env (envs/vector_env.py) share: the checks, the spaces, the start of an episode,
# the action handling, the observation, the reward's inputs and the info. Both call these per env, so an env of the
# vector env computes exactly what WalkEnv computes.

def check_mode(mode) -> None:
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; choose one of {', '.join(MODES)}")


def check_target_speed(target_speed) -> None:
    if not (finite(target_speed) and target_speed > 0):
        raise ValueError(f"target speed must be a positive number of m/s, got {target_speed}")


def target_schedule(target_speed) -> SpeedSchedule:
    """The target speed as a schedule (envs/speed.py): a positive number (constant), a `SpeedSchedule` or a
    profile string such as "0.8@0,1.2@10~2,0.8@20~2"; ValueError otherwise."""
    if isinstance(target_speed, SpeedSchedule | str):
        return SpeedSchedule.of(target_speed)
    check_target_speed(target_speed)
    return SpeedSchedule.constant(float(target_speed))


def check_schedule(schedule: SpeedSchedule, family, duration_s: float) -> None:
    """ValueError for a schedule that changes at or after the end of the episode, or a target outside the knot
    range of a speed family of several knots (a per-speed file takes any target, as it always did)."""
    schedule.check_within(duration_s)
    if family is not None and family.varies:
        lo, hi = family.speed_range
        if schedule.is_constant and not lo <= schedule.initial <= hi:
            raise ValueError(f"the target speed {schedule.initial:g} m/s lies outside the knots of the speed family "
                             f"{family.path} [{lo:g}, {hi:g}] m/s")
        schedule.check_within(duration_s, lo, hi, f"the knots of the speed family {family.path}")


def episode_start(extra: dict, position_noise: float, velocity_noise: float,
                  init_offsets: dict[str, float] | None, pelvis_height_offset: float | None,
                  swap_legs: bool) -> InitialState:
    """The initial state an episode starts from: the parameter file's (`extra`), unless the env's arguments say."""
    init = initial_state_from_extra(extra, position_noise=position_noise, velocity_noise=velocity_noise)
    if init_offsets is not None:
        init.offsets = dict(init_offsets)
    if pelvis_height_offset is not None:
        init.pelvis_height_offset = float(pelvis_height_offset)
    init.swap_legs = bool(swap_legs)
    return init


def speed_draw_of(speed_range, speed_changes, duration_s: float, schedule: SpeedSchedule, family) -> SpeedDraw | None:
    """The per-episode target draw of `speed_range` and `speed_changes` (envs/speed.py `SpeedDraw`; None without a
    range); ValueError for a bad value, a range outside a speed family's knots, or a target given as a schedule
    (the draw replaces it at every reset)."""
    draw = SpeedDraw.of(speed_range, speed_changes, duration_s)
    if draw is not None:
        if not schedule.is_constant:
            raise ValueError("speed_range draws the target at every reset: give target_speed as a number, not a "
                             "speed profile (speed_changes draws changes of the target)")
        draw.check_family(family)
    return draw


def target_start(family, schedule: SpeedSchedule, nominal: np.ndarray, position_noise: float,
                 velocity_noise: float, init_offsets: dict[str, float] | None, pelvis_height_offset: float | None,
                 swap_legs: bool) -> tuple[np.ndarray, InitialState]:
    """(kernel parameters, initial state) of an episode whose target is `schedule` (given, or drawn at the reset):
    the parameter file's at its starting speed (a family's interpolated there; `nominal` without a file), as an env
    built with that target starts."""
    speed = schedule.initial
    params = family.vector(speed) if family is not None else nominal
    extra = family.extra_at(speed) if family is not None else {}
    return params, episode_start(extra, position_noise, velocity_noise, init_offsets, pelvis_height_offset, swap_legs)


def draw_episode(rng: np.random.Generator, init: InitialState, random_swap: bool,
                 randomization: Randomization | None, base_strength: np.ndarray, muscles: tuple[str, ...]):
    """The draws of a reset, in their fixed order (the stance leg, then the scenario; the walker's reset draws
    the noise after them; a `speed_range` env draws its target before them all, `SpeedDraw.draw`): (initial
    state, None or (strength, extra pushes, the info's "scenario"))."""
    if random_swap:
        init = InitialState(init.offsets, init.pelvis_height_offset, init.position_noise, init.velocity_noise,
                            swap_legs=bool(rng.random() < 0.5))
    if randomization is None:
        return init, None
    strength, pushes = randomization.draw(rng, base_strength, muscles)
    scenario = {"strength": {m: float(s) for m, s in zip(muscles, strength, strict=True) if s != 1.0},
                "pushes": [(p.force_N, p.start_s, p.period_s) for p in pushes]}
    return init, (strength, pushes, scenario)


def residual_names_of(mode: str, kernel) -> tuple[str, ...]:
    names = tuple(kernel.residual_names) if mode == "residual" else ()
    if mode == "residual" and not names:
        raise ValueError("the topology declares no residual slots; add a `residual` block or pass residual=[...]")
    return names


def action_space_of(mode: str, residual_names: tuple[str, ...], n_muscles: int) -> gym.spaces.Box:
    if mode == "residual":
        return gym.spaces.Box(-1.0, 1.0, shape=(len(residual_names),), dtype=np.float64)
    if mode == "direct":
        return gym.spaces.Box(0.0, 1.0, shape=(n_muscles,), dtype=np.float64)
    return gym.spaces.Box(-1.0, 1.0, shape=(0,), dtype=np.float64)


def reward_action_dim(action_space: gym.spaces.Box, n_muscles: int) -> int:
    """d_a of the reward's muscle-count term: the action dimension; in reflex mode (no action) the number of
    muscles, as in the reference gym where d_a = N."""
    return int(action_space.shape[0]) or n_muscles


def residual_input(action: np.ndarray) -> np.ndarray:
    """The residual action the kernel gets: clipped to [−1, 1]. A non-finite action goes unclipped (clipping
    would turn ±inf into ±1): the kernel's NaN policy refuses it, which ends the episode with info["error"]
    (docs/ENV.md)."""
    return np.clip(action, -1.0, 1.0) if np.isfinite(action).all() else action


def direct_input(action: np.ndarray) -> np.ndarray:
    """The excitations of a direct action (the walker clips them to [0, 1]); NaN becomes 0."""
    return np.nan_to_num(action, nan=0.0)


def observe(out: np.ndarray, h, qpos: np.ndarray, qvel: np.ndarray, xipos: np.ndarray, act: np.ndarray,
            length: np.ndarray, velocity: np.ndarray, force: np.ndarray, excitation: np.ndarray,
            layout: ObservationLayout | None = None, speeds=None) -> None:
    """Fill `out` with the observation (`layout`, default `h.observation`, envs/observation.py) of one walker, out
    (dim,) from its MjData's qpos, qvel, xipos (bodies, 3) and act (muscles,) and its sensors and excitations
    (muscles,) each, or of a batch, every argument with a leading axis of one row per env. A layout with the
    speed blocks takes `speeds` = (target v*, COM forward speed, controller speed), numbers or one per env.
    Copies and exact elementwise arithmetic, and the trunk's quaternion by `math` row by row, so a batch row is
    one walker's observation bit for bit."""
    layout = h.observation if layout is None else layout
    o, b = out, layout.blocks
    o[..., b["fiber_length"]] = length
    o[..., b["fiber_velocity"]] = velocity
    o[..., b["muscle_force"]] = force
    o[..., b["excitation"]] = excitation
    half_tilt = qpos[..., h.tilt_q] / 2
    quat = o[..., b["torso_orientation_quat"]]  # about the figures' +z
    quat[..., 1:3] = 0.0
    if np.ndim(half_tilt) == 0:
        quat[0], quat[3] = math.cos(half_tilt), math.sin(half_tilt)
    else:
        quat[:, 0] = [math.cos(t) for t in half_tilt.tolist()]
        quat[:, 3] = [math.sin(t) for t in half_tilt.tolist()]
    spin = o[..., b["torso_angular_velocity"]]
    spin[..., :2] = 0.0
    spin[..., 2] = qvel[..., h.tilt_v]
    feet = o[..., b["feet_relative_position"]]
    pelvis = xipos[..., h.body["pelvis"], :]
    for k, foot in enumerate(h.feet_bodies[::-1]):  # left foot COM − pelvis COM, then right; figure frame (x, y, z)
        d = xipos[..., foot, :] - pelvis
        feet[..., 3 * k] = d[..., 0]
        feet[..., 3 * k + 1] = d[..., 2]
        feet[..., 3 * k + 2] = -d[..., 1]
    o[..., b["dof_position"]] = qpos[..., h.qpos_index]
    o[..., h.forward_position_index] = 0.0  # forward position removed, as in the reference gym
    o[..., b["dof_velocity"]] = qvel[..., h.qvel_index]
    o[..., b["activation"]] = act
    if layout.has_speed:
        target, com_speed, controller = speeds
        o[..., b["target_speed"].start] = target
        o[..., b["speed_error"].start] = np.subtract(target, com_speed)
        o[..., b["controller_speed"].start] = controller


def walker_reward_terms(weights: RewardWeights, h, data, comv: np.ndarray, contact_load: float,
                        excitation: np.ndarray, prev_excitation: np.ndarray, target_speed: float, action_dim: int,
                        delta_p: np.ndarray | None, prev_delta_p: np.ndarray | None) -> dict[str, float]:
    """The reward terms (envs/reward.py) of one walker after an env step, from its data and readings."""
    d = data
    return reward_terms(
        weights, vx=float(comv[0]), target_speed=target_speed, contact_load=contact_load,
        excitation=excitation, prev_excitation=prev_excitation, activation=d.act[:h.n_muscles],
        action_dim=action_dim, limit_torques=h.limit_torques(d), pitch=float(d.qpos[h.tilt_q]),
        pitch_rate=float(d.qvel[h.tilt_v]), vy=float(comv[1]), delta_p=delta_p, prev_delta_p=prev_delta_p)


def step_info(terms: dict[str, float], com: np.ndarray, comv: np.ndarray, time: float, distance_start: float,
              phase: np.ndarray) -> dict[str, Any]:
    """One walker's info dict (without stop_reason and error): each reward term, time, speed, COM height,
    distance from the reset and the gait phases."""
    info: dict[str, Any] = {f"reward/{k}": v for k, v in terms.items()}
    info.update(time=time, speed=float(comv[0]), com_height=float(com[1]), distance=float(com[0]) - distance_start,
                phase=tuple(phase.tolist()))
    return info


class WalkEnv(gym.Env):
    """A walker as a Gymnasium env. `body` (a registered name such as "myolegs22", a `.body.toml` path or a
    `Body`) defaults to the registered body whose muscles the topology's kernel drives."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 40}

    def __init__(self, mode: str = "reflex", topology: str | Path | None = None,
                 params: str | Path | None = None, target_speed: float = 1.2, duration_s: float = 25.0,
                 control_dt: float = 0.005, frame_skip: int = 5, residual: list[str] | None = None,
                 reward: dict | None = None, position_noise: float = 0.0, velocity_noise: float = 0.0,
                 random_swap: bool = False, pushes: list[Push] | None = None,
                 weakness: dict[str, float] | None = None, record: bool = False,
                 render_mode: str | None = None, render_size: tuple[int, int] = (640, 480),
                 init_offsets: dict[str, float] | None = None, pelvis_height_offset: float | None = None,
                 swap_legs: bool = False, randomize: dict | None = None, body: str | Path | Body | None = None,
                 observation: str = STANDARD, speed_range: tuple[float, float] | None = None,
                 speed_changes: dict | None = None):
        check_mode(mode)
        check_env_arguments(dict(
            duration_s=duration_s, control_dt=control_dt, frame_skip=frame_skip, residual=residual, reward=reward,
            position_noise=position_noise, velocity_noise=velocity_noise, random_swap=random_swap, pushes=pushes,
            weakness=weakness, record=record, render_mode=render_mode, render_size=render_size,
            init_offsets=init_offsets, pelvis_height_offset=pelvis_height_offset, swap_legs=swap_legs,
            randomize=randomize, body=body, observation=observation, speed_range=speed_range,
            speed_changes=speed_changes))
        self.speed_schedule = target_schedule(target_speed)
        self.mode = mode
        self.target_speed = float(self.speed_schedule.initial)  # at the reset; speed_schedule.at(t) after
        self.duration_s = float(duration_s)
        self.frame_skip = int(frame_skip)
        self.render_mode = render_mode
        self.render_size = render_size
        topology, params = default_controller(body, topology, params)
        self.kernel, self.family = load_controller(topology, params, residual, control_dt, self.target_speed)
        check_schedule(self.speed_schedule, self.family, self.duration_s)
        # training over random targets: each reset draws the episode's target (and its start) first
        self.speed_draw = speed_draw_of(speed_range, speed_changes, self.duration_s, self.speed_schedule, self.family)
        self._start_arguments = (position_noise, velocity_noise, init_offsets, pelvis_height_offset, swap_legs)
        self._nominal_params = self.kernel.params.copy() if self.speed_draw is not None else None
        extra = self.family.extra_at(self.target_speed) if self.family is not None else {}
        self.follower = SpeedFollower(self.speed_schedule, self.family)
        self._start_params = self.kernel.params.copy() if self.follower.active else None
        self.param_extra = extra
        self.body = body_of(self.kernel, body)
        self.walker = Walker(self.kernel if mode != "direct" else None, control_dt=control_dt, weakness=weakness,
                             pushes=pushes or [], gait=GaitThresholds.from_mapping(dict(self.kernel.gait)),
                             model=self.body)
        self.init = episode_start(extra, *self._start_arguments)
        self.random_swap = random_swap
        # training-only scenario randomization (envs/randomization.py): drawn per episode on top of these
        self.randomization = Randomization.from_mapping(randomize, self.body.muscle_names) \
            if randomize is not None else None
        self._base_strength = self.walker.strength.copy()
        self._base_pushes = list(self.walker.pushes)
        self.weights = RewardWeights.from_mapping(reward or {})
        self.residual_names = residual_names_of(mode, self.kernel)
        self.action_space = action_space_of(mode, self.residual_names, self.body.n_muscles)
        self.action_dim = reward_action_dim(self.action_space, self.body.n_muscles)
        self.observation_layout = self.body.observation.with_kind(observation)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(self.observation_layout.dim,),
                                                dtype=np.float64)
        self.recorder = Recorder(self.body, self.residual_names) if record else None
        self.walker.recorder = self.recorder
        self._renderer = None
        self._obs = np.zeros(self.observation_layout.dim)
        self._delta_p = np.zeros(len(self.residual_names))
        self._prev_delta_p = np.zeros(len(self.residual_names))
        self._steps = 0
        self._distance_start = 0.0
        self._max_steps = int(round(self.duration_s / (control_dt * frame_skip)))

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        start = self.init
        if self.speed_draw is not None:
            start = self._start_drawn_target(self.speed_draw.draw(self.np_random))
        init, drawn = draw_episode(self.np_random, start, self.random_swap, self.randomization, self._base_strength,
                                   self.body.muscle_names)
        scenario = None
        if drawn is not None:
            strength, pushes, scenario = drawn
            self.walker.set_strength(strength)
            self.walker.pushes = self._base_pushes + pushes
        if self._start_params is not None:  # a family that followed a schedule: back to its start speed
            self.kernel.params = self._start_params
        self.follower.reset()
        self.walker.reset(init, self.target_speed, self.np_random)
        self._steps = 0
        self._delta_p[:] = 0.0
        self._prev_delta_p[:] = 0.0
        com, comv = self.walker.com()
        self._distance_start = float(com[0])
        info = self._info({}, com, comv)
        if scenario is not None:
            info["scenario"] = scenario
        if self.speed_draw is not None:
            info["speed_profile"] = self.speed_schedule.text()
        return self._observation(comv), info

    def _start_drawn_target(self, schedule: SpeedSchedule) -> InitialState:
        """This episode's target: the schedule, its follower, and the parameters and initial state at its start."""
        self.speed_schedule = schedule
        self.target_speed = float(schedule.initial)
        self.follower = SpeedFollower(schedule, self.family)
        params, init = target_start(self.family, schedule, self._nominal_params, *self._start_arguments)
        self._start_params = params if self.follower.active else None
        self.kernel.params = params
        self.param_extra = self.family.extra_at(self.target_speed) if self.family is not None else {}
        return init

    def step(self, action):
        walker = self.walker
        residual = excitation = None
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        if self.mode == "residual":
            if action.shape != (len(self.residual_names),):
                raise ValueError(f"residual action must have {len(self.residual_names)} values, got {action.shape}")
            residual = residual_input(action).reshape(1, -1)
            self._prev_delta_p[:] = self._delta_p
            self._delta_p[:] = self.kernel.residual_scale * np.asarray(self.kernel.residual_nominal) * residual[0]
        elif self.mode == "direct":
            if action.shape != (self.body.n_muscles,):
                raise ValueError(f"direct action must have {self.body.n_muscles} excitations, got {action.shape}")
            excitation = direct_input(action)
        prev_excitation = walker.excitation.copy()
        alive = True
        follow = self.follower.active or not self.speed_schedule.is_constant
        for _ in range(self.frame_skip):
            if follow:
                self._follow_target()
            alive = walker.control_step(residual=residual, excitation=excitation)
            if not alive:
                break
        self._steps += 1
        error = walker.error
        terminated = not alive
        truncated = (not terminated) and self._steps >= self._max_steps
        com, comv = walker.com()  # read once for the reward and the info
        if error is not None:
            obs = self._obs.copy()  # the last good observation
            terms = {t: 0.0 for t in TERMS}
        else:
            obs = self._observation(comv)
            terms = self._reward_terms(prev_excitation, comv)
        reward = float(sum(terms.values()))
        info = self._info(terms, com, comv)
        if terminated:
            info["stop_reason"] = walker.stop_reason()
        if error is not None:
            info["error"] = error
        return obs, reward, terminated, truncated, info

    def _follow_target(self) -> None:
        """Before a control step: the target in force, and the family's parameters at it (direct mode has no
        controller to give them: its gait thresholds stay the start's, as in the vector env)."""
        w = self.walker
        w.target_speed = self.speed_schedule.at(w.time)
        params = self.follower.params_at(w.time)
        if params is not None and self.mode != "direct":
            w.set_controller_params(params)

    def current_target(self) -> float:
        """The target speed now (the reward's v*): the schedule at the walker's time."""
        return self.speed_schedule.at(self.walker.time)

    def _reward_terms(self, prev_excitation: np.ndarray, comv: np.ndarray) -> dict[str, float]:
        w = self.walker
        residual = self.mode == "residual"
        return walker_reward_terms(self.weights, w.h, w.data, comv, w.contact_load(), w.excitation, prev_excitation,
                                   self.current_target(), self.action_dim, self._delta_p if residual else None,
                                   self._prev_delta_p if residual else None)

    def _info(self, terms: dict[str, float], com: np.ndarray, comv: np.ndarray) -> dict[str, Any]:
        w = self.walker
        return step_info(terms, com, comv, w.time, self._distance_start, w.phase[0])

    def _observation(self, comv: np.ndarray) -> np.ndarray:
        w = self.walker
        d, s = w.data, w.sensors
        speeds = None
        if self.observation_layout.has_speed:
            target = self.current_target()
            speeds = (target, float(comv[0]), self.follower.speed if self.follower.active else target)
        observe(self._obs, w.h, d.qpos, d.qvel, d.xipos, d.act[:w.h.n_muscles], s["length"][0], s["velocity"][0],
                s["force"][0], w.excitation, self.observation_layout, speeds)
        return self._obs.copy()

    # ------------------------------------------------------------------ extras
    def trajectory(self, meta: dict | None = None):
        """The recorded run as a Trajectory (needs record=True)."""
        if self.recorder is None:
            raise RuntimeError("create the env with record=True to record trajectories")
        base = {"body": self.body.name, "body_weight_N": self.walker.h.body_weight, "target_speed_m_s": self.target_speed,
                "mode": self.mode, "control_dt": self.walker.control_dt}
        if not self.speed_schedule.is_constant:
            base["speed_profile"] = self.speed_schedule.text()
        base.update(meta or {})
        return self.recorder.trajectory(base)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            from .render import WalkerRenderer

            self._renderer = WalkerRenderer(self.walker, *self.render_size)
        return self._renderer.frame()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


__all__ = ["WalkEnv", "ObservationLayout", "MODES", "compile_controller", "load_controller", "SpeedSchedule"]
