"""The walker as a Gymnasium vector env: N walker envs advanced by one `BatchWalker` call per control step.

    venv = WalkVectorEnv("residual", 16, params=SPEED_1_2_PARAMS, position_noise=0.01, velocity_noise=0.05)
    obs, infos = venv.reset(seed=0)                        # env e from seed 0 + e, as SyncVectorEnv seeds
    obs, rewards, terminations, truncations, infos = venv.step(actions)    # actions (16, 4)

Env by env it is `WalkEnv` (envs/env.py): the same arguments, the same reset draws from the env's own
`np_random`, the same `frame_skip` control steps per env step, observation, reward and info, computed by the same
functions of env.py, so env e's observations, rewards, terminations and truncations equal bit for bit those of an
`WalkEnv` reset with env e's seeds (tests/envs/test_vector_env.py). The walkers are one `BatchWalker`
(envs/batch_walker.py), whose every env is bit-identical to a `Walker`.

Settings: `topology`, `control_dt`, `frame_skip`, `residual` and `record` are shared (one kernel); every setting of
ENV_SETTINGS is one value for all envs as a keyword, and `per_env` (one dict per env) overrides it env by env;
`configure(env, **settings)` replaces one env's overrides from its next reset on (e.g. to refill an env with
another episode). Not supported: rendering (use WalkEnv) and a precompiled kernel as `topology`.

Infos are a dict of arrays, one row per env, each key `k` with its mask `_k` (Gymnasium's convention): the
`reward/<term>`s, time, speed, com_height, distance, phase (n, 2), and, for the envs that ended, stop_reason and
error (object arrays); a reset's info has time, speed, com_height, distance, phase and, with `randomize`, scenario.

Autoreset (metadata["autoreset_mode"]): NEXT_STEP (Gymnasium's default) resets an ended env at the next `step`
(its rows then are the reset's: observation, reward 0, neither flag, the reset's info), continuing its
`np_random`; DISABLED leaves an ended env alone: it is not stepped until `reset(options={"reset_mask": m})`
starts it again, and meanwhile its rows read its last observation, reward 0, neither flag and no info (masks
False), so an evaluation can let the envs that ended wait for the others, or refill them. SAME_STEP (what the
trainer uses, as with SyncVectorEnv) resets an ended env in the step it ended: its observation row is the new
episode's first, `infos["final_obs"]` (an object array, mask `_final_obs`) holds its last observation, and the
step's other info rows stay the ended episode's (the reset's info is not merged in).
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .batch_walker import BatchWalker
from .env import (
    ARGUMENT_CHECKS,
    WalkEnv,
    action_space_of,
    check_env_arguments,
    check_mode,
    check_schedule,
    default_controller,
    direct_input,
    draw_episode,
    observe,
    residual_names_of,
    reward_action_dim,
    speed_draw_of,
    target_schedule,
    target_start,
)
from .gait_phase import GaitThresholds
from .model import Body, body_of
from .observation import STANDARD
from .randomization import Randomization
from .recorder import Recorder
from .reward import TERMS, RewardWeights, terms_from_sums
from .speed import SpeedDraw, SpeedFollower, SpeedSchedule
from .walker import InitialState, Push, strength_of

# what one env of the vector env may set for itself (per_env, configure); the rest is shared
ENV_SETTINGS = ("params", "target_speed", "duration_s", "reward", "position_noise", "velocity_noise", "random_swap",
                "swap_legs", "pushes", "weakness", "init_offsets", "pelvis_height_offset", "randomize", "speed_range",
                "speed_changes")
SHARED_SETTINGS = ("topology", "control_dt", "frame_skip", "residual", "record", "body", "observation")
_DEFAULTS = {name: p.default for name, p in inspect.signature(WalkEnv.__init__).parameters.items()
             if name in ENV_SETTINGS}
AUTORESET_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.DISABLED, AutoresetMode.SAME_STEP)
STEP_INFO_FLOATS = (*(f"reward/{t}" for t in TERMS), "time", "speed", "com_height", "distance")
RESET_INFO_FLOATS = ("time", "speed", "com_height", "distance")


@dataclass
class _EnvSettings:
    """One env's settings, resolved: what a reset and a step of that env read."""

    settings: dict[str, Any]  # as given (merged over the shared ones)
    params: np.ndarray  # the kernel's parameter vector
    init: InitialState
    target_speed: float
    max_steps: int
    weights: RewardWeights
    random_swap: bool
    randomization: Randomization | None
    strength: np.ndarray  # Fmax scales, one per muscle (weakness)
    pushes: list[Push]
    schedule: SpeedSchedule | None = None  # the target over the episode (target_speed: its start)
    family: Any = None  # the parameter file as a ParamFamily (None: the nominal)
    draw: SpeedDraw | None = None  # speed_range: the target drawn at every reset

    @property
    def scheduled(self) -> bool:
        return self.schedule is not None and not self.schedule.is_constant


class WalkVectorEnv(VectorEnv):
    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, mode: str = "reflex", num_envs: int | None = None, *,
                 topology: str | Path | None = None, control_dt: float = 0.005, frame_skip: int = 5,
                 residual: list[str] | None = None, record: bool = False,
                 per_env: Sequence[Mapping[str, Any] | None] | None = None,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
                 body: str | Path | Body | None = None, observation: str = STANDARD, **settings):
        import reflexdsl

        check_mode(mode)
        n = _num_envs(num_envs, per_env)
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        self.metadata = {"autoreset_mode": self.autoreset_mode}
        check_env_arguments(dict(control_dt=control_dt, frame_skip=frame_skip, residual=residual, record=record,
                                 body=body, observation=observation))
        _check_setting_names(settings, "")
        overrides = [dict(o or {}) for o in per_env] if per_env is not None else [{} for _ in range(n)]
        for e, o in enumerate(overrides):
            _check_setting_names(o, f"per_env[{e}]: ")
        self.mode = mode
        self.num_envs = n
        self.frame_skip = int(frame_skip)
        self.control_dt = float(control_dt)
        topology, shipped_params = default_controller(body, topology, settings.get("params"))
        if shipped_params is not None:
            settings["params"] = shipped_params
        self._shared = {**_DEFAULTS, **settings}
        self._topology = reflexdsl.load(topology) if isinstance(topology, (str, Path)) else topology
        if hasattr(self._topology, "step") and hasattr(self._topology, "param_names"):
            raise ValueError("the vector env compiles its own kernel: give the topology (a path or a loaded "
                             "Topology), not a compiled kernel")
        self.kernel = reflexdsl.compile(self._topology, dt=control_dt, n_envs=n, residual=residual,
                                        per_env_params=True)
        self._nominal = self.kernel.params[0].copy()
        self.body = body_of(self.kernel, body)
        self._param_files: dict[str, Any] = {}
        self._envs = [self._resolve({**self._shared, **o}, f"per_env[{e}]: " if o else "") for e, o in
                      enumerate(overrides)]
        self._episodes = list(self._envs)  # each env's settings in force this episode (a drawn target's)
        self.residual_names = residual_names_of(mode, self.kernel)
        self.single_action_space = action_space_of(mode, self.residual_names, self.body.n_muscles)
        self.observation_layout = self.body.observation.with_kind(observation)
        obs_dim = self.observation_layout.dim
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float64)
        self.action_space = batch_space(self.single_action_space, n)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_dim = reward_action_dim(self.single_action_space, self.body.n_muscles)
        for e, env in enumerate(self._envs):
            self.kernel.set_params(env.params, envs=[e])
        first_gait = self._gait_of(0) if mode == "direct" else None
        self.walkers = BatchWalker(self.kernel if mode != "direct" else None, n, control_dt=control_dt,
                                   weakness=[None] * n, pushes=[list(env.pushes) for env in self._envs],
                                   gait=first_gait, model=self.body)
        for e, env in enumerate(self._envs):
            self.walkers.set_strength(e, env.strength)
        self.recorders = [Recorder(self.body, self.residual_names) for _ in range(n)] if record else None
        self.walkers.recorders = self.recorders
        k = len(self.residual_names)
        self._obs = np.zeros((n, obs_dim))
        self._fresh_obs = np.zeros((n, obs_dim))
        self._activation_thresholds = np.array([env.weights.activation_threshold for env in self._envs])
        self._delta_p = np.zeros((n, k))
        self._prev_delta_p = np.zeros((n, k))
        self._steps = np.zeros(n, dtype=np.int64)
        self._max_steps = np.array([env.max_steps for env in self._envs], dtype=np.int64)
        self._distance_start = np.zeros(n)
        self._running = np.zeros(n, dtype=bool)  # reset, not ended: stepped by `step`
        self._autoreset = np.zeros(n, dtype=bool)  # NEXT_STEP: ended at the last step, reset at the next
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._followers: list[SpeedFollower | None] = [None] * n  # envs whose target follows a schedule
        self._zero_actions = np.zeros((n, self.single_action_space.shape[0]))  # reflex mode: (n, 0)

    # ------------------------------------------------------------------ settings
    def _resolve(self, settings: dict[str, Any], where: str) -> _EnvSettings:
        """Check one env's settings as WalkEnv checks its arguments and resolve them."""
        checked = {name: value for name, value in settings.items() if name not in ("params", "target_speed")}
        s = settings
        try:
            check_env_arguments(checked)
            schedule = target_schedule(s["target_speed"])
            family = self._params_of(s["params"])
            check_schedule(schedule, family, float(s["duration_s"]))
            draw = speed_draw_of(s["speed_range"], s["speed_changes"], float(s["duration_s"]), schedule, family)
            params, init = self._start(family, schedule, s)
            return _EnvSettings(
                settings=dict(s), params=params, schedule=schedule, family=family, init=init,
                target_speed=float(schedule.initial),
                max_steps=int(round(float(s["duration_s"]) / (self.control_dt * self.frame_skip))),
                weights=RewardWeights.from_mapping(s["reward"] or {}), random_swap=s["random_swap"],
                randomization=Randomization.from_mapping(s["randomize"], self.body.muscle_names)
                if s["randomize"] is not None else None,
                strength=strength_of(s["weakness"], self.body), pushes=list(s["pushes"] or []), draw=draw)
        except ValueError as exc:
            raise ValueError(f"{where}{exc}") from None

    def _params_of(self, params):
        """A parameter file as a ParamFamily (a per-speed file: a family of one knot), each file read once;
        None: the nominal."""
        from reflexdsl.lang.tools.paramfile import read_family

        if params is None:
            return None
        if not isinstance(params, str | Path):
            raise ValueError(f"params must be the path of a parameter file, got {params!r}")
        key = str(params)
        if key not in self._param_files:
            self._param_files[key] = read_family(params, self._topology)
        return self._param_files[key]

    def configure(self, env: int, **settings) -> None:
        """Env `env`'s settings from its next reset on: the shared ones (the constructor's keywords) with these
        (ENV_SETTINGS) in place of its per_env overrides. ValueError for an unknown or a shared setting, or a bad
        value."""
        e = self._env_index(env)
        _check_setting_names(settings, f"configure({e}): ")
        self._envs[e] = self._resolve({**self._shared, **settings}, f"configure({e}): ")
        self._max_steps[e] = self._envs[e].max_steps
        self._activation_thresholds[e] = self._envs[e].weights.activation_threshold

    def settings(self, env: int) -> dict[str, Any]:
        """Env `env`'s settings (every ENV_SETTINGS key)."""
        return dict(self._envs[self._env_index(env)].settings)

    def _gait_of(self, e: int) -> GaitThresholds:
        return GaitThresholds.from_mapping({name: float(v[e]) for name, v in self.kernel.gait.items()})

    def _env_index(self, env) -> int:
        if not isinstance(env, int | np.integer) or isinstance(env, bool) or not 0 <= env < self.num_envs:
            raise ValueError(f"env must be an env index in 0..{self.num_envs - 1}, got {env!r}")
        return int(env)

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict | None = None):
        """Reset every env, or those of options["reset_mask"] (a bool array (num_envs,)); `seed` is None, an int
        (env e gets seed + e) or one seed (or None) per env, as SyncVectorEnv takes it."""
        n = self.num_envs
        seeds = _seeds(seed, n)
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if options:
            raise ValueError(f"reset options: only reset_mask is known, got {', '.join(map(repr, options))}")
        if mask is None:
            mask = np.ones(n, dtype=bool)
        elif not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (n,):
            raise ValueError(f"options['reset_mask'] must be a bool numpy array of shape ({n},), got {mask!r}")
        elif not mask.any():
            raise ValueError("options['reset_mask'] selects no env")
        if isinstance(seed, int):
            super().reset(seed=seed)
        index = np.flatnonzero(mask).tolist()
        infos = _Infos(n)
        self._reset_envs(index, seeds, infos)
        return self._obs.copy(), infos.done()

    def _reset_envs(self, index: list[int], seeds: list[int | None], infos: _Infos) -> None:
        """WalkEnv.reset for each env of `index`, the walkers reset in one call."""
        w, kernel = self.walkers, self.kernel
        inits, speeds, rngs = [], [], []
        for e in index:
            if seeds[e] is not None:
                self._rngs[e] = seeding.np_random(seeds[e])[0]
            elif self._rngs[e] is None:
                self._rngs[e] = seeding.np_random()[0]
            env, rng = self._envs[e], self._rngs[e]
            if env.draw is not None:  # WalkEnv._start_drawn_target: the target first, then the other draws
                env = self._drawn(env, env.draw.draw(rng))
                infos.put_object(e, "speed_profile", env.schedule.text())
            self._episodes[e] = env
            kernel.set_params(env.params, envs=[e])
            self._followers[e] = SpeedFollower(env.schedule, env.family) if env.scheduled else None
            if self._followers[e] is not None:
                self._followers[e].reset()
            if self.mode == "direct":
                w.set_gait(e, self._gait_of(e))
            init, drawn = draw_episode(rng, env.init, env.random_swap, env.randomization, env.strength,
                                       self.body.muscle_names)
            strength, pushes = env.strength, env.pushes
            if drawn is not None:
                strength, extra_pushes, scenario = drawn
                pushes = pushes + extra_pushes
                infos.put_object(e, "scenario", scenario)
            if not np.array_equal(w.strength[e], strength):
                w.set_strength(e, strength)
            w.pushes[e] = list(pushes)
            inits.append(init)
            speeds.append(env.target_speed)
            rngs.append(rng)
        w.reset(index, inits=inits, target_speed=speeds, rngs=rngs)
        mask = np.zeros(self.num_envs, dtype=bool)
        mask[index] = True
        self._steps[mask] = 0
        self._delta_p[mask] = 0.0
        self._prev_delta_p[mask] = 0.0
        com, comv = self._com()
        self._distance_start[mask] = com[mask, 0]
        self._observe(mask, comv)
        self._walker_info(infos, mask, com, comv)
        self._running |= mask
        self._autoreset &= ~mask

    def _start(self, family, schedule: SpeedSchedule, s: dict[str, Any]) -> tuple[np.ndarray, InitialState]:
        """(kernel parameters, initial state) of an env of settings `s` whose target is `schedule` (envs/env.py
        `target_start`)."""
        return target_start(family, schedule, self._nominal, s["position_noise"], s["velocity_noise"],
                            s["init_offsets"], s["pelvis_height_offset"], s["swap_legs"])

    def _drawn(self, env: _EnvSettings, schedule: SpeedSchedule) -> _EnvSettings:
        """Env settings `env` for an episode whose target `schedule` was drawn."""
        params, init = self._start(env.family, schedule, env.settings)
        return dataclasses.replace(env, params=params, init=init, schedule=schedule,
                                   target_speed=float(schedule.initial))

    def _target(self, e: int) -> float:
        """Env e's target now (the reward's v*), as WalkEnv.current_target gives it."""
        env = self._episodes[e]
        return env.schedule.at(float(self.walkers.time[e])) if env.scheduled else env.target_speed

    def step(self, actions):
        """One env step of every running env: the action held over `frame_skip` control steps, each one
        `BatchWalker.step`. `actions` is (num_envs, action dim) (None or (num_envs, 0) in reflex mode); the rows
        of envs that do not step are ignored."""
        n, w, mode = self.num_envs, self.walkers, self.mode
        actions = self._check_actions(actions)
        running = self._running.copy()
        residual = excitation = None
        if mode == "residual":
            finite = np.isfinite(actions).all(axis=1)
            # residual_input row by row: a non-finite row goes unclipped, the kernel refuses it (info["error"])
            residual = np.where(finite[:, None], np.clip(actions, -1.0, 1.0), actions)
            residual[~running] = 0.0
            np.copyto(self._prev_delta_p, self._delta_p, where=running[:, None])
            delta_p = self.kernel.residual_scale * self.kernel.residual_nominal * residual
            np.copyto(self._delta_p, delta_p, where=running[:, None])
        elif mode == "direct":
            excitation = np.where(running[:, None], direct_input(actions), 0.0)
        prev_excitation = w.excitation.copy()
        scheduled = [e for e in np.flatnonzero(running).tolist() if self._followers[e] is not None]
        if running.any():
            for _ in range(self.frame_skip):
                if scheduled:
                    self._follow_targets(scheduled)
                w.step(residual=residual, excitation=excitation)
                if not w.active.any():
                    break
        self._steps += running
        terminated = running & ~w.active
        truncated = running & ~terminated & (self._steps >= self._max_steps)
        if truncated.any():
            w.stop(truncated)
        failed = np.array([e is not None for e in w.error]) & running
        good = running & ~failed  # a failed env keeps its last good observation, and its terms are 0
        com, comv = self._com()
        for e in np.flatnonzero(failed).tolist():
            com[e], comv[e] = w.h.com(w.datas[e])  # its readings are the last healthy step's; WalkEnv reads the data
        self._observe(good, comv)
        rewards, terms = self._rewards(good, prev_excitation, comv)
        infos = _Infos(n)
        for i, t in enumerate(TERMS):
            infos.put_column(f"reward/{t}", terms[:, i], running)
        self._walker_info(infos, running, com, comv)
        for e in np.flatnonzero(terminated).tolist():
            infos.put_object(e, "stop_reason", w.stop_reason(e))
        for e in np.flatnonzero(failed).tolist():
            infos.put_object(e, "error", w.error[e])
        ended = terminated | truncated
        self._running &= ~ended
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            again = np.flatnonzero(self._autoreset).tolist()
            if again:  # they ended at the last step: this step is their reset
                self._reset_envs(again, [None] * n, infos)
            self._autoreset = ended
        out = infos.done()
        if self.autoreset_mode == AutoresetMode.SAME_STEP and ended.any():
            final = np.empty(n, dtype=object)
            index = np.flatnonzero(ended).tolist()
            for e in index:
                final[e] = self._obs[e].copy()
            self._reset_envs(index, [None] * n, _Infos(n))
            out["final_obs"], out["_final_obs"] = final, ended.copy()
        return self._obs.copy(), rewards, terminated, truncated, out

    def _follow_targets(self, envs: list[int]) -> None:
        """WalkEnv._follow_target for each scheduled env still walking: the target now, the family's parameters."""
        w = self.walkers
        for e in envs:
            if not w.active[e]:
                continue
            t = float(w.time[e])
            w.target_speed[e] = self._episodes[e].schedule.at(t)
            params = self._followers[e].params_at(t)
            if params is not None and self.mode != "direct":
                self.kernel.set_params(params, envs=[e])
                w.set_gait(e, self._gait_of(e))

    def _com(self) -> tuple[np.ndarray, np.ndarray]:
        """Every env's COM position and velocity (x, y) from its last readings, as Body.com reads them."""
        sensordata = self.walkers.reading("sensordata")
        h = self.walkers.h
        return sensordata[:, h._com_xy], sensordata[:, h._comv_xy]

    def _observe(self, rows: np.ndarray, comv: np.ndarray) -> None:
        """The observation of the envs of the bool mask `rows`, from their last readings (env.py's `observe`)."""
        if not rows.any():
            return
        w = self.walkers
        s = w.sensors
        xipos = w.reading("xipos").reshape(self.num_envs, -1, 3)
        speeds = None
        if self.observation_layout.has_speed:
            target = np.array([self._target(e) for e in range(self.num_envs)])
            controller = np.array([f.speed if f is not None and f.active else target[e]
                                   for e, f in enumerate(self._followers)])
            speeds = (target, comv[:, 0], controller)
        observe(self._fresh_obs, w.h, w.reading("qpos"), w.reading("qvel"), xipos, w.reading("act"), s["length"],
                s["velocity"], s["force"], w.excitation, self.observation_layout, speeds)
        np.copyto(self._obs, self._fresh_obs, where=rows[:, None])

    def _rewards(self, rows: np.ndarray, prev_excitation: np.ndarray, comv: np.ndarray):
        """The rewards (num_envs,) and terms (num_envs, TERMS) of the envs of `rows` (0 elsewhere): the sums
        over muscles, joints and slots for every env at once, each row rounded as one env's, then env.py's
        scalar formula per env (`terms_from_sums`: Python's `**` and `math.exp`, as WalkEnv computes them)."""
        n, w, h = self.num_envs, self.walkers, self.walkers.h
        rewards, terms = np.zeros(n), np.zeros((n, len(TERMS)))
        index = np.flatnonzero(rows).tolist()
        if not index:
            return rewards, terms
        qpos, qvel, act = w.reading("qpos"), w.reading("qvel"), w.reading("act")
        excitation_change = np.sum((w.excitation - prev_excitation) ** 2, axis=1)
        active = np.count_nonzero(act > self._activation_thresholds[:, None], axis=1)
        limit = np.zeros((n, len(h.limit_actuators)))
        for e in index:
            limit[e] = h.limit_torques(w.datas[e])
        joint_limit = np.mean(np.abs(limit), axis=1)
        residual = None
        if self.mode == "residual":
            residual = np.sum((self._delta_p - self._prev_delta_p) ** 2, axis=1).tolist() if self._delta_p.size \
                else None
        pitch, pitch_rate = qpos[:, h.tilt_q].tolist(), qvel[:, h.tilt_v].tolist()
        vx, vy = comv[:, 0].tolist(), comv[:, 1].tolist()
        excitation_change, active, joint_limit = excitation_change.tolist(), active.tolist(), joint_limit.tolist()
        for e in index:
            env = self._episodes[e]
            t = terms_from_sums(
                env.weights, vx=vx[e], target_speed=self._target(e), contact_load=w.contact_load(e),
                excitation_change=excitation_change[e], muscles=self.body.n_muscles, active_muscles=float(active[e]),
                action_dim=self.action_dim, joint_limit=joint_limit[e], pitch=pitch[e], pitch_rate=pitch_rate[e],
                vy=vy[e], residual_change=None if residual is None else residual[e])
            values = list(t.values())
            terms[e] = values
            rewards[e] = float(sum(values))
        return rewards, terms

    def _walker_info(self, infos: _Infos, rows: np.ndarray, com: np.ndarray, comv: np.ndarray) -> None:
        """env.py's `step_info` (time, speed, com_height, distance, phase) of the envs of `rows`."""
        w = self.walkers
        infos.put_column("time", w.time, rows)
        infos.put_column("speed", comv[:, 0], rows)
        infos.put_column("com_height", com[:, 1], rows)
        infos.put_column("distance", com[:, 0] - self._distance_start, rows)
        infos.put_column("phase", w.phase, rows)

    def _check_actions(self, actions) -> np.ndarray:
        n, mode = self.num_envs, self.mode
        k = self.single_action_space.shape[0]
        if mode == "reflex":
            if actions is not None and np.size(actions) != 0:
                raise ValueError(f"reflex mode takes no action: give None or an array of shape ({n}, 0), got "
                                 f"shape {np.shape(actions)}")
            return self._zero_actions
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{mode} actions must be numbers, an array of shape ({n}, {k})") from None
        if a.shape != (n, k):
            what = "residual values" if mode == "residual" else "excitations"
            raise ValueError(f"{mode} actions must have shape ({n}, {k}): {k} {what} for each of the {n} envs, "
                             f"got shape {a.shape}")
        return a

    # ------------------------------------------------------------------ extras
    @property
    def running(self) -> np.ndarray:
        """Which envs `step` advances: reset and not ended, (num_envs,) bool (a copy)."""
        return self._running.copy()

    def trajectory(self, env: int, meta: dict | None = None):
        """Env `env`'s episode so far as a Trajectory (needs record=True), as WalkEnv.trajectory gives it."""
        e = self._env_index(env)
        if self.recorders is None:
            raise RuntimeError("create the vector env with record=True to record trajectories")
        episode = self._episodes[e]
        base = {"body": self.body.name, "body_weight_N": self.walkers.h.body_weight,
                "target_speed_m_s": episode.target_speed, "mode": self.mode, "control_dt": self.control_dt}
        if episode.scheduled:
            base["speed_profile"] = episode.schedule.text()
        base.update(meta or {})
        return self.recorders[e].trajectory(base)

    def __repr__(self) -> str:
        return f"WalkVectorEnv({self.mode!r}, num_envs={self.num_envs}, topology={self.kernel.plan.name!r})"


class _Infos:
    """A vector info dict under construction: every key an array of one row per env and its `_key` mask."""

    def __init__(self, n: int):
        self.n = n
        self.arrays: dict[str, np.ndarray] = {}
        self.masks: dict[str, np.ndarray] = {}

    def put_column(self, key: str, values: np.ndarray, rows: np.ndarray) -> None:
        """Rows `rows` (a bool mask) of `values` (num_envs, ...) as this key's rows (after any given earlier)."""
        if key not in self.arrays:
            self.arrays[key] = np.zeros_like(values)
            self.masks[key] = np.zeros(self.n, dtype=bool)
        array = self.arrays[key]
        array[rows] = values[rows]
        self.masks[key] |= rows

    def put_object(self, e: int, key: str, value) -> None:
        if key not in self.arrays:
            self.arrays[key] = np.full(self.n, None, dtype=object)
            self.masks[key] = np.zeros(self.n, dtype=bool)
        self.arrays[key][e] = value
        self.masks[key][e] = True

    def done(self) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        for key, array in self.arrays.items():
            out[key] = array
            out[f"_{key}"] = self.masks[key]
        return out


def _num_envs(num_envs, per_env) -> int:
    if per_env is not None:
        if isinstance(per_env, Mapping) or not isinstance(per_env, Sequence) or not all(
                o is None or isinstance(o, Mapping) for o in per_env):
            raise ValueError("per_env must be a list of one settings dict (or None) per env")
        if num_envs is None:
            num_envs = len(per_env)
        if len(per_env) != num_envs:
            raise ValueError(f"per_env has {len(per_env)} entries for num_envs = {num_envs}: give one per env")
    if num_envs is None:
        raise ValueError("give num_envs (or per_env, one settings dict per env)")
    if not isinstance(num_envs, int | np.integer) or isinstance(num_envs, bool) or not 1 <= num_envs <= 100_000:
        raise ValueError(f"num_envs must be a whole number >= 1, got {num_envs!r}")
    return int(num_envs)


def _autoreset_mode(mode) -> AutoresetMode:
    given = mode
    try:
        mode = mode if isinstance(mode, AutoresetMode) else AutoresetMode(mode)
    except ValueError:
        mode = None
    if mode not in AUTORESET_MODES:
        raise ValueError(f"autoreset_mode must be one of {', '.join(m.value for m in AUTORESET_MODES)}, "
                         f"got {given!r}")
    return mode


def _check_setting_names(settings: Mapping[str, Any], where: str) -> None:
    for name in settings:
        if name in ENV_SETTINGS:
            continue
        if name in SHARED_SETTINGS or name == "mode":
            raise ValueError(f"{where}{name} is shared by every env of a vector env: give it once, to the "
                             "constructor")
        if name in ("render_mode", "render_size"):
            raise ValueError(f"{where}the vector env does not render ({name}); use WalkEnv to render")
        if name not in ARGUMENT_CHECKS:
            try:
                check_env_arguments({name: None})  # the walker env's message, with a close match
            except ValueError as exc:
                raise ValueError(f"{where}{exc}") from None
        raise ValueError(f"{where}{name} is not a setting of the vector env")  # pragma: no cover


def _seeds(seed, n: int) -> list[int | None]:
    if seed is None:
        return [None] * n
    if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
        return [int(seed) + e for e in range(n)]
    if isinstance(seed, Sequence) and not isinstance(seed, str):
        seeds = list(seed)
        if len(seeds) != n:
            raise ValueError(f"seed: give one seed (or None) per env, {n}, got {len(seeds)}")
        for s in seeds:
            if s is not None and (not isinstance(s, int | np.integer) or isinstance(s, bool) or s < 0):
                raise ValueError(f"seed: every seed must be a whole number >= 0 or None, got {s!r}")
        return [None if s is None else int(s) for s in seeds]
    raise ValueError(f"seed must be None, a whole number or one per env, got {seed!r}")


__all__ = ["WalkVectorEnv", "ENV_SETTINGS", "SHARED_SETTINGS"]
