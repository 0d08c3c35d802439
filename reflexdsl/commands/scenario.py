"""The walker options `walk` and `evaluate` share: the episode's scenario (length, pushes, muscle weakness), the
walker env and a trained policy, each with the user's mistakes turned into messages (UserError)."""

from __future__ import annotations

import difflib
import math
from pathlib import Path

from reflexdsl.errors import UserError
from reflexdsl.limits import MAX_POSITION_NOISE, MAX_STRENGTH, MAX_VELOCITY_NOISE

from . import options


def add_scenario_arguments(p) -> None:
    """The episode's conditions shared by `walk` and `evaluate`: length, pushes, weakness."""
    p.add_argument("--duration", type=float, default=25.0, help="episode length, s (default 25)")
    p.add_argument("--push", type=float, metavar="FORCE_N", help="backward torso push force, N")
    p.add_argument("--push-start", type=float, default=3.0, metavar="S", help="push start time, s (default 3.0)")
    p.add_argument("--push-duration", type=float, default=0.1, metavar="S", help="push duration, s (default 0.1)")
    p.add_argument("--push-period", type=float, metavar="S", help="repeat the push every S seconds")
    p.add_argument("--weakness", action="append", default=[], metavar="MUSCLE=SCALE",
                   help="scale a muscle's Fmax, e.g. soleus=0.83 (both legs) or soleus_r=0.9; repeatable")


def scenario_from_args(args) -> tuple[list, dict[str, float]]:
    """Check speed, duration, noise and pushes; return (pushes, weakness). UserError on bad values."""
    from reflexdsl.envs.walker import Push

    if not (args.speed > 0 and math.isfinite(args.speed)):
        raise UserError(f"--speed must be a positive number of m/s, got {args.speed}")
    if not (args.duration > 0 and math.isfinite(args.duration)):
        raise UserError(f"--duration must be a positive number of seconds, got {args.duration}")
    if not all(n >= 0 and math.isfinite(n) for n in args.noise):
        raise UserError(f"--noise takes two standard deviations >= 0 (rad, rad/s), got {args.noise[0]} {args.noise[1]}")
    if args.noise[0] > MAX_POSITION_NOISE or args.noise[1] > MAX_VELOCITY_NOISE:
        raise UserError(f"--noise {args.noise[0]:g} {args.noise[1]:g}: at most {MAX_POSITION_NOISE:g} rad and "
                        f"{MAX_VELOCITY_NOISE:g} rad/s", hint="e.g. --noise 0.02 0.1")
    pushes = []
    if args.push is not None:
        if args.push < 0 or not math.isfinite(args.push):
            raise UserError(f"--push must be a non-negative force in newtons (a backward push), got {args.push}",
                            hint="the push always acts backward; give its magnitude")
        try:
            pushes.append(Push(args.push, args.push_start, args.push_duration, args.push_period))
        except ValueError as exc:
            raise UserError(f"--push: {exc}") from None
    options.check_all(args, {"--speed": options.speed, "--duration": options.duration, "--push": options.push_force,
                             "--push-start": options.push_time, "--push-duration": options.push_period,
                             "--push-period": options.push_period})
    return pushes, parse_weakness(args.weakness)


def load_policy_for_user(path: str):
    """`load_policy` for a command: a missing path gets a hint, a corrupt or foreign file raises CheckpointError
    (a UserError, exit code 1). Acting is one small forward pass per step: one torch thread, idle OpenMP threads
    asleep (agents/threads.py)."""
    from reflexdsl.agents.threads import setup_torch_threads

    setup_torch_threads(1)
    from reflexdsl.agents import load_policy

    if not Path(path).exists():
        raise UserError(f"{path}: no such policy file or run directory", hint="train one with `reflexdsl train`",
                        exit_code=1)
    return load_policy(path)


def parse_weakness(items: list[str]) -> dict[str, float]:
    from reflexdsl.envs.model import registered_muscles

    MUSCLES, MUSCLE_STEMS = registered_muscles()

    out: dict[str, float] = {}
    for item in items:
        for part in item.split(","):
            name, eq, value = part.partition("=")
            name = name.strip()
            if not eq:
                raise UserError(f"--weakness {part!r}: expected MUSCLE=SCALE, e.g. soleus=0.83")
            try:
                scale = float(value)
            except ValueError:
                raise UserError(f"--weakness {part!r}: {value!r} is not a number") from None
            if not (0.0 < scale <= MAX_STRENGTH) or not math.isfinite(scale):
                raise UserError(f"--weakness {part!r}: the scale must be in (0, {MAX_STRENGTH:g}] (1 = nominal strength)")
            if name in MUSCLES:
                out[name] = scale
            elif name in MUSCLE_STEMS:
                out[f"{name}_r"] = out[f"{name}_l"] = scale
            else:
                close = difflib.get_close_matches(name, list(MUSCLE_STEMS) + list(MUSCLES), n=1)
                hint = f"did you mean {close[0]!r}?" if close else f"muscles: {', '.join(MUSCLE_STEMS)} (+ _r/_l)"
                raise UserError(f"--weakness: unknown muscle {name!r}", hint=hint)
    return out


def make_walker_env(mode, topology, params, speed, duration, pushes, weakness, residual, noise, *, record=False,
                    render=False, swap_legs=False, random_swap=False, observation="standard"):
    """The walker env for `walk` and `evaluate` (`observation`: a policy's layout, `Policy.observation`); a bad
    setting becomes a UserError."""
    from reflexdsl.envs import make

    try:
        return make(mode, topology=topology, params=params, target_speed=speed,
                    duration_s=duration, pushes=pushes, weakness=weakness, residual=residual,
                    position_noise=noise[0], velocity_noise=noise[1], record=record,
                    render_mode="rgb_array" if render else None, swap_legs=swap_legs, random_swap=random_swap,
                    observation=observation)
    except ValueError as exc:  # reflexdsl.ReflexError is a UserError and passes through
        raise UserError(str(exc)) from None


def make_walker_vector_env(mode, num_envs, topology, params, speed, duration, pushes, weakness, noise, *,
                           swap_legs=False, random_swap=False, observation="standard"):
    """`make_walker_env`'s env as a vector env of `num_envs` (envs/vector_env.py) whose ended envs wait to be
    reset (autoreset disabled), for running many episodes side by side; a bad setting becomes a UserError."""
    from gymnasium.vector import AutoresetMode

    from reflexdsl.envs import make_vector

    try:
        return make_vector(mode, num_envs, topology=topology, params=params, target_speed=speed,
                           duration_s=duration, pushes=pushes, weakness=weakness, position_noise=noise[0],
                           velocity_noise=noise[1], swap_legs=swap_legs, random_swap=random_swap,
                           autoreset_mode=AutoresetMode.DISABLED, observation=observation)
    except ValueError as exc:
        raise UserError(str(exc)) from None
