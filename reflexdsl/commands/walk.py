"""`reflexdsl walk`: run the walker with a topology (and optionally a trained policy), report and record it."""

from __future__ import annotations

import argparse
import difflib
import math
from pathlib import Path

from reflexdsl.errors import UserError

EXAMPLES = """examples:
  reflexdsl walk topologies/h0918_rs2.reflex --params topologies/h0918_rs2.speed1.2.params.json --speed 1.2
  reflexdsl walk topologies/h0918_rs2.reflex --params P.json --push 100 --push-start 3 --push-period 5
  reflexdsl walk topologies/h0918_rs2.reflex --params P.json --weakness soleus=0.83 --video out/weak.mp4
  reflexdsl walk topologies/h0918_rs2.reflex --params P.json --policy policies/residual_h0918_rs2_speed1.2
"""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "walk", help="run the muscle-driven walker and report distance, speed and survival",
        description="Run the H0918 walker driven by a compiled reflex topology (and optionally a trained "
                    "policy); print distance, mean speed, time survived and why it stopped.",
        epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("topology", help="a .reflex topology file")
    p.add_argument("--params", help="a parameter file from `reflexdsl optimize` (default: the topology's literals)")
    p.add_argument("--speed", type=float, default=1.2, help="target speed, m/s (default 1.2)")
    add_scenario_arguments(p)
    p.add_argument("--policy", help="a training run directory or checkpoint from `reflexdsl train`")
    p.add_argument("--residual", help="comma-separated parameter names to use as residual slots")
    p.add_argument("--zero-residual", action="store_true",
                   help="run the residual env with a = 0: the nominal controller, scored by the residual-mode "
                        "reward (to compare with a residual --policy on the same reward)")
    p.add_argument("--seed", type=int, default=0, help="seed for the initial-state noise (default 0)")
    p.add_argument("--noise", type=float, nargs=2, metavar=("POS", "VEL"), default=(0.0, 0.0),
                   help="std of initial position (rad) and velocity (rad/s) noise (default 0 0)")
    p.add_argument("--swap", action="store_true", help="start with the left leg in stance")
    p.add_argument("--video", help="write an MP4 of the run (needs MUJOCO_GL=egl on a headless machine)")
    p.add_argument("--sto", help="write the trajectory as an OpenSim-style .sto file")
    p.add_argument("--npz", help="write the trajectory as .npz")
    p.add_argument("--analyze", metavar="DIR", help="run the gait analysis on the trajectory, write it to DIR")
    p.set_defaults(func=run)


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
    pushes = []
    if args.push is not None:
        if args.push < 0 or not math.isfinite(args.push):
            raise UserError(f"--push must be a non-negative force in newtons (a backward push), got {args.push}",
                            hint="the push always acts backward; give its magnitude")
        try:
            pushes.append(Push(args.push, args.push_start, args.push_duration, args.push_period))
        except ValueError as exc:
            raise UserError(f"--push: {exc}") from None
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
    from reflexdsl.envs.model import MUSCLE_STEMS, MUSCLES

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
            if not (0.0 < scale <= 2.0) or not math.isfinite(scale):
                raise UserError(f"--weakness {part!r}: the scale must be in (0, 2] (1 = nominal strength)")
            if name in MUSCLES:
                out[name] = scale
            elif name in MUSCLE_STEMS:
                out[f"{name}_r"] = out[f"{name}_l"] = scale
            else:
                close = difflib.get_close_matches(name, list(MUSCLE_STEMS) + list(MUSCLES), n=1)
                hint = f"did you mean {close[0]!r}?" if close else f"muscles: {', '.join(MUSCLE_STEMS)} (+ _r/_l)"
                raise UserError(f"--weakness: unknown muscle {name!r}", hint=hint)
    return out


def run(args) -> int:
    import numpy as np

    if not Path(args.topology).exists():
        raise UserError(f"{args.topology}: no such topology file", exit_code=1)
    if args.params and not Path(args.params).exists():
        raise UserError(f"{args.params}: no such parameter file", hint="make one with `reflexdsl optimize`",
                        exit_code=1)
    pushes, weakness = scenario_from_args(args)
    for option, path, suffix in (("--sto", args.sto, ".sto"), ("--npz", args.npz, ".npz")):
        if path and Path(path).suffix != suffix:  # checked now, not after a 25 s run
            raise UserError(f"{option} {path}: the file name must end in {suffix}")
    policy = None
    mode = "reflex"
    if args.policy:
        policy = load_policy_for_user(args.policy)
        mode = {"residual": "residual", "direct": "direct", "dep": "direct"}.get(policy.mode)
        if mode is None:
            raise UserError(f"{args.policy}: a {policy.mode!r} policy cannot drive the walker", exit_code=1)
    if args.zero_residual:
        if policy is not None:
            raise UserError("--zero-residual and --policy exclude each other")
        mode = "residual"
    residual = [s.strip() for s in args.residual.split(",")] if args.residual else None
    env = _make_env(args, mode, pushes, weakness, residual, record=True)
    if policy is not None:
        probe = np.asarray(policy.act(np.zeros(env.observation_space.shape))).reshape(-1)
        if probe.shape != env.action_space.shape:
            raise UserError(f"{args.policy}: the policy gives {probe.size} actions, the env expects "
                            f"{env.action_space.shape[0]}", exit_code=1)
    video = None
    if args.video:
        from reflexdsl.envs.render import VideoWriter

        # every other env step: 20 frames per second of simulated time (software EGL renders ~5 frames/s)
        video = VideoWriter(args.video, fps=int(round(1.0 / (2 * env.walker.control_dt * env.frame_skip))))
    obs, info = env.reset(seed=args.seed)
    x0 = info["distance"]
    total_reward = 0.0
    terminated = truncated = False
    steps = 0
    try:
        while not (terminated or truncated):
            if video is not None and steps % 2 == 0:
                video.add(env.render())
            action = policy.act(obs) if policy is not None else np.zeros(env.action_space.shape)
            obs, reward, terminated, truncated, info = env.step(action)
            total_reward += reward
            steps += 1
    finally:
        if video is not None:
            video.close()
        env.close()
    survived = env.walker.time
    distance = info["distance"] - x0
    reason = info.get("stop_reason", "completed the episode") if terminated else "completed the episode"
    print(f"topology      {args.topology}" + (f"  params {args.params}" if args.params else ""))
    if policy is not None:
        print(f"policy        {args.policy} ({policy.mode})")
    print(f"survived      {survived:.2f} s of {args.duration:.2f} s  ({reason})")
    print(f"distance      {distance:.2f} m")
    print(f"mean speed    {distance / max(survived, 1e-9):.3f} m/s (target {args.speed:.2f})")
    print(f"return        {total_reward:.1f} over {steps} steps")
    traj = env.trajectory({"name": Path(args.topology).stem, "topology": args.topology,
                           "params": args.params or "", "policy": args.policy or "",
                           "stop_reason": reason})
    for path in (args.sto, args.npz):
        if path:
            traj.save(path)
            print(f"wrote         {path}")
    if args.video:
        print(f"wrote         {args.video}")
    if args.analyze:
        from reflexdsl.analysis import format_table, run_analysis

        label = Path(args.params).stem if args.params else Path(args.topology).stem
        metrics = run_analysis([traj], labels=[label], out_dir=args.analyze, target_speed=args.speed)
        print(format_table(metrics))
        print(f"wrote         {args.analyze}/")
    return 0 if not env.walker.error else 1


def _make_env(args, mode, pushes, weakness, residual, record):
    return make_walker_env(mode, args.topology, args.params, args.speed, args.duration, pushes, weakness, residual,
                           args.noise, record=record, render=bool(args.video), swap_legs=args.swap)


def make_walker_env(mode, topology, params, speed, duration, pushes, weakness, residual, noise, *, record=False,
                    render=False, swap_legs=False, random_swap=False):
    """The walker env for `walk` and `evaluate`; a bad setting becomes a UserError."""
    from reflexdsl.envs import make

    try:
        return make(mode, topology=topology, params=params, target_speed=speed,
                    duration_s=duration, pushes=pushes, weakness=weakness, residual=residual,
                    position_noise=noise[0], velocity_noise=noise[1], record=record,
                    render_mode="rgb_array" if render else None, swap_legs=swap_legs, random_swap=random_swap)
    except ValueError as exc:  # reflexdsl.ReflexError is a UserError and passes through
        raise UserError(str(exc)) from None
