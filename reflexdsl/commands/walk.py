"""`reflexdsl walk`: run the walker with a topology (and optionally a trained policy), report and record it."""

from __future__ import annotations

from pathlib import Path

from reflexdsl.errors import UserError
from reflexdsl.resources import DEFAULT_TOPOLOGY

from . import options
from .common import command_parser
from .scenario import add_scenario_arguments, load_policy_for_user, make_walker_env, scenario_from_args

EXAMPLES = """examples:
  reflexdsl walk topologies/h0918_rs2.reflex --params topologies/h0918_rs2.speed1.2.params.json --speed 1.2
  reflexdsl walk topologies/h0918_rs2.reflex --params P.json --push 100 --push-start 3 --push-period 5
  reflexdsl walk topologies/h0918_rs2.reflex --params P.json --weakness soleus=0.83 --video out/weak.mp4
  reflexdsl walk topologies/h0918_rs2.reflex --policy policies/residual_h0918_rs2_speed1.2   # on its own nominal
"""


def register(subparsers) -> None:
    p = command_parser(
        subparsers, "walk", help="run the muscle-driven walker and report distance, speed and survival",
        description="Run the H0918 walker driven by a compiled reflex topology (and optionally a trained "
                    "policy); print distance, mean speed, time survived and why it stopped.",
        examples=EXAMPLES)
    p.add_argument("topology", nargs="?", default=str(DEFAULT_TOPOLOGY),
                   help=f"a .reflex topology file (default: the shipped {DEFAULT_TOPOLOGY.name})")
    p.add_argument("--params", help="a parameter file from `reflexdsl optimize` (default: the topology's literals; "
                                     "with --policy, the policy's nominal)")
    p.add_argument("--speed", type=float, default=1.2, help="target speed, m/s (default 1.2)")
    add_scenario_arguments(p)
    p.add_argument("--policy", help="a shipped policy folder (policies/NAME), a training run directory or a "
                                     "checkpoint from `reflexdsl train`")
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


def run(args) -> int:
    import numpy as np

    from reflexdsl.agents.evaluation import run_episode, walk_outcome

    if not Path(args.topology).exists():
        raise UserError(f"{args.topology}: no such topology file", exit_code=1)
    if args.params and not Path(args.params).exists():
        raise UserError(f"{args.params}: no such parameter file", hint="make one with `reflexdsl optimize`",
                        exit_code=1)
    pushes, weakness = scenario_from_args(args)
    options.check_all(args, {"--seed": options.seed})
    for option, path, suffix in (("--sto", args.sto, ".sto"), ("--npz", args.npz, ".npz"),
                                 ("--video", args.video, ".mp4")):
        if path and Path(path).suffix.lower() != suffix:  # checked now, not after a 25 s run
            raise UserError(f"{option} {path}: the file name must end in {suffix}")
        options.output_path(path, option)
    options.output_path(args.analyze, "--analyze", folder=True)
    policy = None
    mode = "reflex"
    if args.policy:
        policy = load_policy_for_user(args.policy)
        mode = {"residual": "residual", "direct": "direct", "dep": "direct"}.get(policy.mode)
        if mode is None:
            raise UserError(f"{args.policy}: a {policy.mode!r} policy cannot drive the walker", exit_code=1)
        from reflexdsl.agents.bundle import policy_params

        args.params = policy_params(policy, args.policy, args.topology, args.params)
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
    act = policy.act if policy is not None else lambda obs: np.zeros(env.action_space.shape)

    def film(step: int) -> None:
        if step % 2 == 0:
            video.add(env.render())

    try:
        episode = run_episode(env, act, args.seed, before_step=film if video is not None else None)
    finally:
        if video is not None:
            video.close()
        env.close()
    outcome = walk_outcome(env, episode)
    survived, distance = outcome["survived_s"], outcome["distance"]
    completed = "completed the episode"
    reason = episode["info"].get("stop_reason", completed) if episode["fell"] else completed
    print(f"topology      {args.topology}" + (f"  params {args.params}" if args.params else ""))
    if policy is not None:
        print(f"policy        {args.policy} ({policy.mode})")
    print(f"survived      {survived:.2f} s of {args.duration:.2f} s  ({reason})")
    print(f"distance      {distance:.2f} m")
    print(f"mean speed    {outcome['speed']:.3f} m/s (target {args.speed:.2f})")
    print(f"return        {episode['return']:.1f} over {episode['length']} steps")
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
