"""`reflexdsl evaluate`: a trained residual policy against the nominal reflex controller (a = 0), episode by
episode from the same initial states, scored by the same reward; a policy on the muscles (E2E-RL, DEP-RL) alone,
scored by the same paper's reward."""

from __future__ import annotations

import argparse
from functools import partial
from pathlib import Path

from reflexdsl.agents.bundle import MUSCLE_MODES
from reflexdsl.agents.config import EVAL_SEED_OFFSET
from reflexdsl.errors import UserError
from reflexdsl.fileio import write_json_atomic

from . import options
from .common import command_parser
from .scenario import (
    add_scenario_arguments,
    load_policy_for_user,
    make_walker_env,
    make_walker_vector_env,
    scenario_from_args,
)

EXAMPLES = """examples:
  reflexdsl evaluate policies/residual_h0918_rs2_speed1.2/policy.ckpt
  reflexdsl evaluate runs/residual --episodes 10 --noise 0.02 0.1 --legs random --json out/eval.json
  reflexdsl evaluate runs/residual --noise 0 0 --episodes 1 --weakness soleus=0.83
  reflexdsl evaluate runs/ft6 --checkpoints --episodes 10 --from-step 40000   # choose a checkpoint on validation starts
  reflexdsl evaluate policies/dep_h0918_rs2_speed1.2 --episodes 10 --first-seed 1000   # DEP-RL alone (no a = 0)
"""


def register(subparsers) -> None:
    p = command_parser(
        subparsers, "evaluate", help="compare a residual policy with the nominal controller (a = 0) on the same starts",
        description="Run a trained residual policy and the nominal reflex controller (a = 0) from the same "
                    "initial states (seeds 0..N-1 unless --first-seed; by default the starts it was trained on), "
                    "scored by the residual-mode reward; print survival, mean speed, speed error and return per "
                    "episode and on average. A policy on the muscles (E2E-RL `direct`, DEP-RL `dep`) has no a = 0: "
                    "it runs alone, scored by the same reward.",
        examples=EXAMPLES)
    p.add_argument("policy", help="a shipped policy folder (policies/NAME), or a training run directory or "
                                   "checkpoint from `reflexdsl train` (residual, direct or dep)")
    p.add_argument("--params", help="parameter file (default: the one the policy was trained with: a shipped "
                                    "folder's nominal.params.json)")
    p.add_argument("--speed", type=float, help="target speed, m/s (default: the policy's)")
    add_scenario_arguments(p)
    p.add_argument("--episodes", type=int, default=5, help="episodes per controller (default 5)")
    p.add_argument("--first-seed", type=int,
                   help=f"seed of the first episode's initial state (default 0; with --checkpoints "
                        f"{EVAL_SEED_OFFSET}, the range the trainer's evaluations draw from: validation starts)")
    p.add_argument("--noise", type=float, nargs=2, metavar=("POS", "VEL"),
                   help="std of initial position (rad) and velocity (rad/s) noise (default: the policy's training "
                        "starts, else 0 0)")
    p.add_argument("--legs", choices=("right", "left", "random"),
                   help="leg in stance at the start: right, left, or drawn per episode from its seed (default: as "
                        "in training, else right)")
    p.add_argument("--checkpoints", action="store_true",
                   help="evaluate every checkpoint of the run folder POLICY (keep them with `reflexdsl train "
                        "--keep-checkpoints 0`) and choose one: among those that survive every start and earn more "
                        "reward than a = 0 (a run on the muscles: that survive every start), the smallest speed "
                        "error")
    p.add_argument("--from-step", type=int, default=0, metavar="N", help="with --checkpoints: skip earlier ones")
    p.add_argument("--json", metavar="FILE", help="also write every episode and the summary as JSON")
    p.add_argument("--batch", type=int, default=DEFAULT_BATCH, metavar="N",
                   help=f"episodes run side by side in one vector env (default {DEFAULT_BATCH}, or fewer when "
                        "there are fewer episodes); each episode's numbers are those it has alone")
    # one env, one episode at a time (the path before the vector env; the tests compare the two)
    p.add_argument("--no-batch", action="store_true", help=argparse.SUPPRESS)
    p.set_defaults(func=run)


DEFAULT_BATCH = 32  # envs per vector env (fewer when there are fewer episodes): 6 % less CPU than 16 for 20 episodes
MAX_BATCH = 1024


def run(args) -> int:
    from reflexdsl.agents.comparison import compare_with_nominal, score_policy

    if args.episodes < 1:
        raise UserError(f"--episodes must be at least 1, got {args.episodes}")
    options.check_all(args, {"--episodes": options.whole(1, 100_000),
                             "--first-seed": options.whole(0, options.MAX_SEED - 100_000),
                             "--from-step": options.whole(0), "--batch": options.whole(1, MAX_BATCH)})
    options.output_path(args.json, "--json")
    if args.first_seed is None:
        args.first_seed = EVAL_SEED_OFFSET if args.checkpoints else 0
    if args.checkpoints:
        return _choose_checkpoint(args)
    policy = load_policy_for_user(args.policy)
    _check_walker_policy(args.policy, policy)
    alone = policy.mode in MUSCLE_MODES
    env, setting = _walker_env(args, policy, args.episodes * (1 if alone else 2))  # the policy's and a = 0's
    try:
        if alone:
            episodes, summary = score_policy(policy, env, _seeds(args), args.speed)
        else:
            episodes, summary = compare_with_nominal(policy, env, _seeds(args), args.speed)
    finally:
        env.close()
    print(f"policy   {args.policy} (step {policy.config['step']})")
    print(_describe(setting, args))
    print(_table(episodes, summary))
    if args.json:
        write_json_atomic(args.json, {"policy": str(args.policy), "step": policy.config["step"], **setting,
                                      "episodes": episodes, "summary": summary})
        print(f"wrote    {args.json}")
    return 0


def _choose_checkpoint(args) -> int:
    """--checkpoints: every checkpoint of a run against a = 0 (scored once) on the same starts, and the choice."""
    from reflexdsl.agents import comparison
    from reflexdsl.agents.checkpoint import list_checkpoints

    run_dir = Path(args.policy)
    if not run_dir.is_dir():
        raise UserError(f"--checkpoints needs a run folder, not {args.policy}", exit_code=1)
    found = [(step, path) for step, path in list_checkpoints(run_dir) if step >= args.from_step]
    if not found:
        raise UserError(f"no checkpoint at or after step {args.from_step} in {run_dir / 'checkpoints'}",
                        hint="keep every checkpoint with `reflexdsl train --keep-checkpoints 0`", exit_code=1)
    first = load_policy_for_user(found[0][1])
    _check_walker_policy(found[0][1], first)
    alone = first.mode in MUSCLE_MODES
    env, setting = _walker_env(args, first, args.episodes)
    seeds = _seeds(args)
    rows = []
    nominal = n = None
    try:
        if not alone:
            zero = None if args.batch_envs else comparison.nominal_action(first.act_dim)
            nominal = comparison.score_episodes(env, zero, seeds, args.speed)
            n = comparison.summarize(nominal)
        print(f"run      {run_dir}: {len(found)} checkpoint{'s' if len(found) > 1 else ''} from step {found[0][0]}, "
              f"starts {seeds.start}..{seeds.stop - 1}")
        print(_describe(setting, args))
        print(f"{'step':>8} {'survived':>8} {'speed err':>9} {'return':>8}"
              + (f"   (a {first.mode} policy: no a = 0)" if alone else "   (a = 0 on the same starts below)"))
        load = partial(_policy_of_mode, mode=first.mode)
        for row in comparison.score_checkpoints(found, load, env, seeds, args.speed, nominal):
            rows.append(row)
            print(f"{row['step']:>8} {_checkpoint_cells(row)}" + ("  qualifies" if row["qualifies"] else ""),
                  flush=True)
    finally:
        env.close()
    if n is not None:
        print(f"{'a = 0':>8} {_checkpoint_cells(n)}")
    chosen = comparison.choose_checkpoint(rows)
    if chosen:
        print(f"chosen: step {chosen['step']} ({chosen['checkpoint']}), speed error {chosen['speed_error']:.4f} "
              f"on these starts")
    else:
        print("no checkpoint survives every start" + ("" if alone else " and beats a = 0 on reward"))
    if args.json:
        write_json_atomic(args.json, {"run": str(run_dir), **setting, "seeds": list(seeds), "checkpoints": rows, "nominal": n,
                                      "chosen": chosen})
        print(f"wrote    {args.json}")
    return 0


def _checkpoint_cells(s: dict) -> str:
    return f"{s['survived']:>5}/{s['episodes']} {s['speed_error']:>9.4f} {s['return']:>8.1f}"


def _policy_of_mode(path, mode: str):
    """A checkpoint of the run being scored: a policy of the run's mode (its first checkpoint's)."""
    policy = load_policy_for_user(path)
    if policy.mode != mode:
        raise UserError(f"{path}: a {policy.mode!r} policy among the {mode!r} checkpoints of its run", exit_code=1)
    return policy


def _check_walker_policy(path, policy) -> None:
    if policy.mode not in ("residual", *MUSCLE_MODES):
        raise UserError(f"{path}: a {policy.mode!r} policy ({policy.spec.env_id}) does not drive the walker",
                        hint="evaluate runs walker policies (residual, direct, dep); a Gymnasium env's policy is "
                             "scored by its training run's eval.csv", exit_code=1)


def _walker_env(args, policy, episodes: int):
    """The env the policy runs in, in its walker mode (residual, or direct for E2E-RL and DEP-RL), from the
    policy's training settings and the options: a vector
    env of min(--batch, episodes) envs (autoreset disabled: an env whose episode ended waits to be refilled),
    or with --no-batch the single env; fills args.speed, args.noise and args.batch_envs (0: the single env).
    Returns (env, the settings as recorded in --json)."""
    from reflexdsl.agents.comparison import comparison_setting

    if args.params is not None:  # a note when a bundle runs on other values, or a policy on the muscles ignores them
        from reflexdsl.agents.bundle import policy_params

        args.params = policy_params(policy, str(args.policy), None, args.params)
    where = comparison_setting(policy.config, params=args.params, speed=args.speed, noise=args.noise, legs=args.legs)
    topology, params, legs = where["topology"], where["params"], where["legs"]
    if policy.mode in MUSCLE_MODES:
        params = None  # no reflex controller runs: the env's parameter file changes nothing
    args.speed, args.noise = where["speed"], where["noise"]
    for label, path in (("topology", topology), ("parameter file", params)):
        if path and not Path(path).exists():
            raise UserError(f"{path}: the policy's {label} is not here", hint="run from the directory it was trained "
                            "in, or give --params", exit_code=1)
    pushes, weakness = scenario_from_args(args)
    args.batch_envs = 0 if args.no_batch else min(args.batch, episodes)
    mode = policy.spec.walker_mode  # residual, or direct (E2E-RL and DEP-RL act on the muscles alike)
    if args.batch_envs:
        env = make_walker_vector_env(mode, args.batch_envs, topology, params, args.speed, args.duration, pushes,
                                     weakness, args.noise, swap_legs=legs == "left", random_swap=legs == "random",
                                     observation=policy.observation)
        actions = env.single_action_space.shape
    else:
        env = make_walker_env(mode, topology, params, args.speed, args.duration, pushes, weakness, None, args.noise,
                              swap_legs=legs == "left", random_swap=legs == "random",
                              observation=policy.observation)
        actions = env.action_space.shape
    if actions != (policy.act_dim,):
        env.close()
        raise UserError(f"{args.policy}: the policy gives {policy.act_dim} actions, the env expects "
                        f"{actions[0]}", exit_code=1)
    setting = {"topology": topology, "params": params, "speed": args.speed, "duration_s": args.duration,
               "noise": list(args.noise), "legs": legs, "pushes": [vars(p) for p in pushes] if pushes else [],
               "weakness": weakness}
    if policy.observation != "standard":  # only then: the JSON of every other policy stays as it was
        setting["observation"] = policy.observation
    if policy.mode in MUSCLE_MODES:  # likewise
        setting["mode"] = policy.mode
    return env, setting


def _seeds(args) -> range:
    return range(args.first_seed, args.first_seed + args.episodes)


def _describe(setting: dict, args) -> str:
    on = f"a {setting['mode']} policy on the muscles" if "mode" in setting else f"params {setting['params']}"
    return (f"walker   {setting['topology']}  {on}  target {args.speed:.2f} m/s, "
            f"{args.duration:g} s episodes, start noise {args.noise[0]:g} rad / {args.noise[1]:g} rad/s, "
            f"{setting['legs']} leg in stance")


def _table(episodes: list[dict], summary: dict) -> str:
    from reflexdsl.agents.comparison import policy_wins

    head = (f"{'seed':>5}  {'policy: survived':>16} {'speed':>6} {'|err|':>6} {'return':>8}   "
            f"{'nominal: survived':>17} {'speed':>6} {'|err|':>6} {'return':>8}")
    if "nominal" not in summary:  # a policy on the muscles, alone
        rows = [f"{row['seed']:>5}  {_cell(row['policy'], 16)}" for row in episodes]
        return "\n".join([head.split("   nominal")[0].rstrip(), *rows,
                          f"{'mean':>5}  {_mean_cell(summary['policy'], 16)}"])
    lines = [head]
    for row in episodes:
        p, n = row["policy"], row["nominal"]
        lines.append(f"{row['seed']:>5}  {_cell(p, 16)}   {_cell(n, 17)}")
    sp, sn = summary["policy"], summary["nominal"]
    lines.append(f"{'mean':>5}  {_mean_cell(sp, 16)}   {_mean_cell(sn, 17)}")
    better = policy_wins(summary)
    lines.append(f"policy better on: {', '.join(better) if better else 'nothing'}")
    return "\n".join(lines)


def _cell(r: dict, width: int) -> str:
    survived = f"{r['survived_s']:.2f} s" + (" fell" if r["fell"] else "")
    return f"{survived:>{width}} {r['speed']:>6.3f} {r['speed_error']:>6.3f} {r['return']:>8.1f}"


def _mean_cell(s: dict, width: int) -> str:
    survived = f"{s['survived']}/{s['episodes']} ({s['survived_s']:.1f} s)"
    return f"{survived:>{width}} {'':>6} {s['speed_error']:>6.3f} {s['return']:>8.1f}"
