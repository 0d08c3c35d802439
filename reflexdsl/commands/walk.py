"""`reflexdsl walk`: run the walker with a topology (and optionally a trained policy), report and record it."""

from __future__ import annotations

from pathlib import Path

from reflexdsl.errors import UserError
from reflexdsl.fileio import write_json_atomic
from reflexdsl.resources import DEFAULT_TOPOLOGY

from . import options
from .common import command_parser
from .scenario import add_scenario_arguments, load_policy_for_user, make_walker_env, scenario_from_args

EXAMPLES = """examples:
  reflexdsl walk topologies/h0918_rs2.reflex --params topologies/h0918_rs2.speed1.2.params.json --speed 1.2
  reflexdsl walk topologies/h0918_rs2.reflex --params P.json --push 100 --push-start 3 --push-period 5
  reflexdsl walk topologies/h0918_rs2.reflex --params P.json --weakness soleus=0.83 --video out/weak.mp4
  reflexdsl walk topologies/h0918_rs2.reflex --policy policies/residual_h0918_rs2_speed1.2   # on its own nominal
  reflexdsl walk topologies/h0918_rs2.reflex --params topologies/h0918_rs2.speeds.params.json --duration 30 \
      --speed-profile 0.8@0,1.2@10~2,0.8@20~2 --speed-figure out/schedule.png     # steps and ramps of the target
  reflexdsl walk topologies/h0918_rs2.reflex --params topologies/h0918_rs2.speeds.params.json --speed 0.9 \
      --starts 20 --seed 100 --noise 0.02 0.1 --json out/family_0.9.json       # 20 noisy starts side by side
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
    p.add_argument("--speed", type=float, help="target speed, m/s (default 1.2)")
    p.add_argument("--speed-profile", metavar="PROFILE",
                   help="the target speed as steps and ramps, SPEED[@TIME[~RAMP]],... e.g. 0.8@0,1.2@10~2,0.8@20~2 "
                        "(from 10 s ramp to 1.2 m/s over 2 s, ...; docs/ENV.md); a speed family's parameters follow it")
    p.add_argument("--starts", type=int, default=1, metavar="N",
                   help="walk N starts, seeds --seed .. --seed+N-1 (with --noise), side by side; print each and "
                        "the summary (default 1)")
    p.add_argument("--speed-figure", metavar="PNG",
                   help="draw the target and the realized speed over time (every start; falls marked)")
    p.add_argument("--json", metavar="FILE", help="write every start's outcome (and its tracking of each speed "
                                                 "change) and the summary as JSON")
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
    schedule = _schedule(args)
    pushes, weakness = scenario_from_args(args)
    if schedule is None:  # (made once scenario_from_args has checked --speed)
        from reflexdsl.envs.speed import SpeedSchedule

        schedule = SpeedSchedule.constant(float(args.speed))
    options.check_all(args, {"--starts": options.whole(1, 10_000)})
    options.output_path(args.json, "--json")
    options.output_path(args.speed_figure, "--speed-figure")
    if args.speed_figure and Path(args.speed_figure).suffix.lower() != ".png":
        raise UserError(f"--speed-figure {args.speed_figure}: the file name must end in .png")
    if args.starts > 1:
        for flag, value in (("--video", args.video), ("--sto", args.sto), ("--npz", args.npz),
                            ("--analyze", args.analyze), ("--swap", args.swap),
                            ("--zero-residual", args.zero_residual), ("--residual", args.residual)):
            if value:
                raise UserError(f"--starts {args.starts} walks the controller (or --policy) from many starts side "
                                f"by side: {flag} is for one walk", hint="drop --starts, or the option")
        return _many_starts(args, schedule, pushes, weakness)
    options.check_all(args, {"--seed": options.seed})
    for option, path, suffix in (("--sto", args.sto, ".sto"), ("--npz", args.npz, ".npz"),
                                 ("--video", args.video, ".mp4")):
        if path and Path(path).suffix.lower() != suffix:  # checked now, not after a 25 s run
            raise UserError(f"{option} {path}: the file name must end in {suffix}")
        options.output_path(path, option)
    options.output_path(args.analyze, "--analyze", folder=True)
    policy, mode = _policy(args)
    if args.zero_residual:
        if policy is not None:
            raise UserError("--zero-residual and --policy exclude each other")
        mode = "residual"
    residual = [s.strip() for s in args.residual.split(",")] if args.residual else None
    env = make_walker_env(mode, args.topology, args.params, schedule, args.duration, pushes, weakness, residual,
                          args.noise, record=True, render=bool(args.video), swap_legs=args.swap,
                          observation=policy.observation if policy is not None else "standard")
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
    target_text = f"{args.speed:.2f}" if args.speed_profile is None else f"profile {schedule.text()}"
    print(f"mean speed    {outcome['speed']:.3f} m/s (target {target_text})")
    print(f"return        {episode['return']:.1f} over {episode['length']} steps")
    traj = env.trajectory({"name": Path(args.topology).stem, "topology": args.topology,
                           "params": args.params or "", "policy": args.policy or "",
                           "stop_reason": reason})
    start = _start_result(args.seed, schedule, traj, outcome, episode)
    for row in start["tracking"]:
        print(_tracking_line(row))
    _write_starts(args, schedule, [traj], [start], _summary([start], schedule))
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


def _schedule(args):
    """--speed-profile as a SpeedSchedule (None without one: the constant --speed, default 1.2); sets args.speed to
    its start. UserError (exit 2) for a malformed profile, one beyond --duration, or --speed given with it."""
    from reflexdsl.envs.speed import SpeedSchedule

    if args.speed_profile is None:
        args.speed = 1.2 if args.speed is None else args.speed
        return None
    if args.speed is not None:
        raise UserError("--speed and --speed-profile exclude each other: the profile's first entry is the start speed")
    try:
        schedule = SpeedSchedule.parse(args.speed_profile)
        options.check_all(args, {"--duration": options.duration})
        schedule.check_within(args.duration)
    except ValueError as exc:
        raise UserError(f"--speed-profile {args.speed_profile}: {exc}",
                        hint="SPEED[@TIME[~RAMP]],... in time order, every change before --duration, "
                             "e.g. 0.8@0,1.2@10~2,0.8@20~2") from None
    args.speed = schedule.initial
    return schedule


def _start_result(seed: int, schedule, traj, outcome: dict, episode: dict) -> dict:
    from reflexdsl.envs.speed import tracking

    return {"seed": int(seed), "survived_s": float(outcome["survived_s"]), "fell": bool(episode["fell"]),
            "stop_reason": episode["info"].get("stop_reason") if episode["fell"] else None,
            "distance_m": float(outcome["distance"]), "speed_m_s": float(outcome["speed"]),
            "return": float(episode["return"]),
            "tracking": tracking(schedule, traj.time, traj["com_pos_x"]) if not schedule.is_constant else []}


def _tracking_line(row: dict) -> str:
    change = f"{row['change_s']:g} s" + (f"~{row['ramp_s']:g}" if row["ramp_s"] else "")
    realized = ("walk ended before" if row["realized"] is None
                else f"{row['realized']:.3f} m/s (error {row['error']:+.3f})")
    return f"after change {change:<8} target {row['target']:.2f} m/s at {row['at_s']:g} s: realized {realized}"


def _summary(starts: list[dict], schedule) -> dict:
    import numpy as np

    walked = [s for s in starts if not s["fell"]]
    out = {"starts": len(starts), "walked": len(walked),
           "mean_speed_m_s": float(np.mean([s["speed_m_s"] for s in starts])),
           "mean_abs_speed_error_m_s": float(np.mean([abs(s["speed_m_s"] - schedule.initial) for s in starts]))
           if schedule.is_constant else None}
    if not schedule.is_constant:
        errors = [abs(r["error"]) for s in starts for r in s["tracking"] if r["error"] is not None]
        changes = len(schedule.changes) - 1
        out["tracked_within_0.05"] = sum(all(r["error"] is not None and abs(r["error"]) <= 0.05 for r in s["tracking"])
                                         for s in starts)
        out["max_abs_tracking_error_m_s"] = float(max(errors)) if errors else None
        out["mean_abs_tracking_error_by_change_m_s"] = [
            float(np.mean([abs(s["tracking"][k]["error"]) for s in starts if s["tracking"][k]["error"] is not None]))
            if any(s["tracking"][k]["error"] is not None for s in starts) else None for k in range(changes)]
    return out


def _setting(args, schedule) -> dict:
    return {"topology": args.topology, "params": args.params, "speed_profile": schedule.text(),
            "duration_s": args.duration, "first_seed": args.seed, "noise": list(args.noise)}


def _title(args, schedule, n: int) -> str:
    controller = Path(args.params).name if args.params else Path(args.topology).name
    if args.policy:
        controller = f"policy {Path(args.policy).name} on {controller}"
    return f"{controller}: {schedule.text()} m/s, {n} start" + ("s" if n != 1 else "")


def _policy(args):
    """(the --policy loaded, or None; the walker mode it drives: reflex without one); fills args.params with the
    file the policy runs on (a bundle's nominal copy unless --params says otherwise)."""
    if not args.policy:
        return None, "reflex"
    policy = load_policy_for_user(args.policy)
    if policy.mode == "gym":
        raise UserError(f"{args.policy}: a {policy.mode!r} policy cannot drive the walker", exit_code=1)
    mode = policy.spec.walker_mode  # residual, or direct (E2E-RL and DEP-RL act on the muscles alike)
    from reflexdsl.agents.bundle import policy_params

    args.params = policy_params(policy, args.policy, args.topology, args.params)
    return policy, mode


def _many_starts(args, schedule, pushes, weakness) -> int:
    """--starts N: the controller (or the --policy on it) from N starts in one vector env, each start's outcome
    and tracking."""
    from gymnasium.vector import AutoresetMode

    from reflexdsl.agents.evaluation import EpisodeJob, episode_outcome, run_batched_episodes
    from reflexdsl.envs import make_vector

    n = args.starts
    policy, mode = _policy(args)
    try:
        venv = make_vector(mode, min(n, 32), topology=args.topology, params=args.params, target_speed=schedule,
                           duration_s=args.duration, pushes=pushes, weakness=weakness, position_noise=args.noise[0],
                           velocity_noise=args.noise[1], record=True, autoreset_mode=AutoresetMode.DISABLED,
                           observation=policy.observation if policy is not None else "standard")
    except ValueError as exc:  # a speed outside a family's knots, say (reflexdsl.ReflexError passes through)
        raise UserError(str(exc)) from None
    if policy is not None and venv.single_action_space.shape != (policy.act_dim,):
        venv.close()
        raise UserError(f"{args.policy}: the policy gives {policy.act_dim} actions, the env expects "
                        f"{venv.single_action_space.shape[0]}", exit_code=1)
    actor = policy.act_rows if policy is not None else None
    starts: list[dict | None] = [None] * n
    trajectories: list = [None] * n

    def finish(j: int, e: int, run: dict) -> None:
        traj = venv.trajectory(e)
        trajectories[j] = traj
        starts[j] = _start_result(args.seed + j, schedule, traj, episode_outcome(run, run["survived_s"]), run)

    run_batched_episodes(venv, [EpisodeJob(args.seed + j, actor) for j in range(n)], finish)
    venv.close()
    print(f"topology      {args.topology}" + (f"  params {args.params}" if args.params else ""))
    if policy is not None:
        print(f"policy        {args.policy} ({policy.mode})")
    print(f"target        {schedule.text()} m/s, {args.duration:g} s, {n} starts (seeds {args.seed}.."
          f"{args.seed + n - 1}, noise {args.noise[0]:g} rad {args.noise[1]:g} rad/s)")
    for s in starts:
        line = (f"seed {s['seed']:<6} {'fell at' if s['fell'] else 'walked '} {s['survived_s']:6.2f} s  "
                f"mean speed {s['speed_m_s']:.3f} m/s")
        if s["tracking"]:
            line += "  after changes: " + " ".join("ended" if r["error"] is None else f"{r['error']:+.3f}"
                                                  for r in s["tracking"])
        print(line)
    summary = _summary(starts, schedule)
    print(f"walked        {summary['walked']}/{n} the whole {args.duration:g} s")
    if schedule.is_constant:
        print(f"speed         mean {summary['mean_speed_m_s']:.3f} m/s, mean |v - v*| "
              f"{summary['mean_abs_speed_error_m_s']:.3f} m/s")
    else:
        print(f"tracking      {summary['tracked_within_0.05']}/{n} starts within 0.05 m/s 3 s after every change; "
              f"mean |error| by change " + ", ".join("–" if v is None else f"{v:.3f}"
                                                      for v in summary["mean_abs_tracking_error_by_change_m_s"])
              + " m/s")
    _write_starts(args, schedule, trajectories, starts, summary)
    return 0


def _write_starts(args, schedule, trajectories, starts: list[dict], summary: dict) -> None:
    """--speed-figure and --json of the walked starts."""
    if args.speed_figure:
        speed_figure(trajectories, starts, schedule, args.speed_figure, _title(args, schedule, len(starts)))
        print(f"wrote         {args.speed_figure}")
    if args.json:
        write_json_atomic(args.json, {"setting": _setting(args, schedule), "starts": starts, "summary": summary})
        print(f"wrote         {args.json}")


def speed_figure(trajectories, starts: list[dict], schedule, path: str, title: str) -> None:
    """Target and realized speed over time: the target (black), each start's COM speed averaged over a centred
    1-s window (one thin line per start), a red cross where a start fell, and the tracking windows (grey)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from reflexdsl.envs.speed import TRACKING_WINDOW_S

    fig, ax = plt.subplots(figsize=(9, 4.2), dpi=110)
    end = max(float(t.time[-1]) for t in trajectories) if trajectories else 1.0
    for row in (starts[0]["tracking"] if starts else []):
        ax.axvspan(row["at_s"] - TRACKING_WINDOW_S / 2, row["at_s"] + TRACKING_WINDOW_S / 2, color="0.9", zorder=0)
    for k, (traj, start) in enumerate(zip(trajectories, starts, strict=True)):
        t, v = np.asarray(traj.time), np.asarray(traj["com_vel_x"])
        width = max(1, int(round(1.0 / max(float(t[1] - t[0]), 1e-9)))) if len(t) > 1 else 1
        smooth = np.convolve(v, np.ones(width) / width, mode="same") if len(v) >= width else v
        keep = (t >= 0.5) & (t <= t[-1] - 0.5) if len(t) > width else np.ones(len(t), bool)
        ax.plot(t[keep], smooth[keep], lw=0.8, alpha=0.55, color="tab:blue", label="realized (1-s mean)" if k == 0
                else None)
        if start["fell"]:
            ax.plot([t[-1]], [smooth[keep][-1] if keep.any() else v[-1]], "x", color="red", ms=8, mew=2,
                    label="fell" if not any(s["fell"] for s in starts[:k]) else None)
    grid = np.linspace(0, end, 2000)
    ax.plot(grid, [schedule.at(x) for x in grid], color="black", lw=2, label="target v*")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("forward speed (m/s)")
    walked = sum(not s["fell"] for s in starts)
    ax.set_title(f"{title}; walked {walked}/{len(starts)}", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
