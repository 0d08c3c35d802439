"""`reflexdsl train`: learn a policy with MPO on the walker (residual, direct, dep) or a Gymnasium env.

    reflexdsl train --mode residual --params topologies/h0918_rs2.speed1.2.params.json --speed 1.2 \\
        --steps 2000000 --envs 4 --out runs/residual
    reflexdsl train --env-id Pendulum-v1 --steps 20000 --out runs/pendulum
    reflexdsl train --steps 4000000 --resume --out runs/residual      # continue a run to 4e6 steps
    reflexdsl train --mode residual ... --init-from runs/residual --out runs/tuned   # fine-tune a trained policy
    reflexdsl train --config runs/residual/config.json --seed 2 --out runs/residual_seed2  # a recorded recipe again
    reflexdsl train --config policies/residual_h0918_rs2_speed1.2_plain/config.json \
        --init-from policies/residual_h0918_rs2_speed1.2_plain/stage1.ckpt --out runs/ft6_again   # its stage 2

A --config FILE is a run's config.json (or any part of one); a flag given on the command line overrides the
file's value, --env-kwarg adds to its env_kwargs, --set to its hyperparameters.
RUN_DIR gets config.json, train.csv, eval.csv, tensorboard/, checkpoints/step_*.ckpt and, at the end,
summary.json. `reflexdsl walk --policy RUN_DIR` runs the newest checkpoint's deterministic policy.
"""

from __future__ import annotations

import argparse
import dataclasses
import difflib
import json
import math
import signal
import sys
from pathlib import Path

from reflexdsl.agents.config import DEVICES, MAX_STEPS, SCHEDULES, VECTORIZATIONS, WALKER_MODES
from reflexdsl.errors import UserError
from reflexdsl.fileio import _TEMPORARY
from reflexdsl.resources import DEFAULT_TOPOLOGY

from . import options

# RunOptions field -> the flag (its dest) that overrides it when a --config file gives it
RECIPE_OPTION_FLAGS = {"steps": "steps", "n_envs": "envs", "seed": "seed", "vectorization": "vector",
                       "schedule": "schedule", "eval_every": "eval_every", "eval_episodes": "eval_episodes",
                       "checkpoint_every": "checkpoint_every", "keep_checkpoints": "keep_checkpoints",
                       "log_every": "log_every", "save_replay": "save_replay", "progress": "progress",
                       "tensorboard": "tensorboard", "init_from": "init_from", "ray_actors": "ray_actors",
                       "device": "device"}

# run options that may differ when a run is resumed; everything else must match the saved run
RESUMABLE_OPTIONS = ("eval_every", "eval_episodes", "checkpoint_every", "keep_checkpoints", "log_every",
                     "save_replay", "progress", "tensorboard", "ray_actors", "device")


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "train", help="train an MPO policy (residual reflex, E2E, DEP-RL, or a Gymnasium env)",
        description=__doc__.splitlines()[0], epilog="\n".join(__doc__.splitlines()[1:]),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    target = parser.add_mutually_exclusive_group()
    target.add_argument("--mode", choices=WALKER_MODES,
                        help="walker: residual (4 reflex residuals), direct (18 excitations, E2E-RL), "
                             "dep (direct + DEP exploration, DEP-RL)")
    target.add_argument("--env-id", metavar="ID", help="any registered Gymnasium env with Box spaces")
    parser.add_argument("--topology", metavar="T", help=f"walker topology (default: the shipped {DEFAULT_TOPOLOGY.name})")
    parser.add_argument("--params", metavar="P", help="walker parameter file (default: the env's)")
    parser.add_argument("--speed", type=float, metavar="V", help="walker target speed in m/s (default 1.2)")
    parser.add_argument("--env-kwarg", action="append", default=[], metavar="NAME=VALUE", dest="env_kwargs",
                        help="extra keyword for the env constructor, VALUE in JSON (e.g. position_noise=0.05, "
                             "random_swap=true); repeatable")
    parser.add_argument("--config", metavar="FILE",
                        help="a training recipe: a run's config.json (env, hyperparameters, options); the flags "
                             "given here override its values")
    parser.add_argument("--steps", type=_count, metavar="N",
                        help="total env steps (transitions over all envs), e.g. 2e6 (required unless --config "
                             "gives options.steps)")
    parser.add_argument("--envs", type=_positive, metavar="K", help="parallel envs, one batched policy (default 8 for the walker, 1 for --env-id)")
    parser.add_argument("--vector", choices=("auto", *VECTORIZATIONS),
                        help="how the K envs step: in this process (sync), in worker processes (async), the "
                             "walker's K envs in this process in one batched call per control step (batch), or on "
                             "Ray actors, K/N envs each, the learner here (ray; pip install '.[ray]'); "
                             "auto = batch for the walker with --schedule overlap, async for the walker with K >= 2 and "
                             "--schedule rounds, else sync (default auto)")
    parser.add_argument("--ray-actors", type=_positive, metavar="N",
                        help="with --vector ray: the actors the K envs are split over, one CPU each (default: as many "
                             "as the Ray cluster offers CPUs, at most K)")
    parser.add_argument("--ray-address", metavar="HOST:PORT",
                        help="with --vector ray: the Ray cluster to sample on, the address `ray start --head` printed "
                             "(default: RAY_ADDRESS if set, else a local Ray started here)")
    parser.add_argument("--device", choices=DEVICES,
                        help="torch device of the learner (networks and MPO updates): cpu (default), cuda, or auto "
                             "(cuda when torch finds one, else cpu); the envs always run on the CPU")
    parser.add_argument("--schedule", choices=SCHEDULES,
                        help="MPO updates in rounds of batch_iterations every steps_between_batches steps (the "
                             "reference; default for --env-id), or each "
                             "round in a background thread while the envs step with the previous round's actor (same "
                             "count; default for the walker)")
    parser.add_argument("--seed", type=int, metavar="S", help="seed for networks, sampling and envs (default 0)")
    parser.add_argument("--eval-every", type=_count0, metavar="N", help="steps between evaluations (0: never)")
    parser.add_argument("--eval-episodes", type=_positive, metavar="N", help="episodes per evaluation (default 3)")
    parser.add_argument("--checkpoint-every", type=_count, metavar="N", help="steps between checkpoints "
                        "(default 25000; a killed run loses at most this many steps)")
    parser.add_argument("--keep-checkpoints", type=_count0, metavar="N",
                        help="how many of the newest checkpoints to keep (default 2; 0 keeps all, e.g. to choose "
                             "one later with `reflexdsl evaluate`)")
    parser.add_argument("--log-every", type=_count, metavar="N", help="steps between train.csv rows")
    parser.add_argument("--save-replay", action="store_true", default=None,
                        help="also checkpoint the replay buffer (large; lets --resume keep learning at once)")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.NAME=VALUE", dest="overrides",
                        help="override a hyperparameter, e.g. --set mpo.batch_size=100 (repeatable; "
                             "see agents/config.py)")
    parser.add_argument("--threads", type=_positive, metavar="N", help="torch threads for the updates (default 1; 2 pays only on an idle machine)")
    parser.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                        help="show the progress bar (default: only on a terminal)")
    parser.add_argument("--tensorboard", action=argparse.BooleanOptionalAction, default=None,
                        help="write TensorBoard logs (default on)")
    parser.add_argument("--init-from", metavar="POLICY",
                        help="start a new run from a trained policy's networks, duals and observation statistics "
                             "(a run folder, a checkpoint file or a shipped policy folder), e.g. to fine-tune it "
                             "under another --env-kwarg reward or scenario; same --mode and action space")
    parser.add_argument("--resume", action="store_true", help="continue RUN_DIR from its newest checkpoint")
    parser.add_argument("--out", required=True, metavar="RUN_DIR", help="run folder (new, or existing with --resume)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from reflexdsl.agents.threads import setup_torch_threads

    setup_torch_threads(args.threads)
    out = Path(args.out)
    args.file_env_kwargs, args.file_hyperparameters = {}, {}
    if args.config is not None:
        if args.resume:
            raise UserError("--config starts a new run; --resume continues one with its own config",
                            hint="drop one of them")
        _apply_recipe(args)
    options.check_all(args, {"--seed": options.seed})
    options.output_path(out, "--out", folder=True)  # before any env is built: a file there, or /proc, is refused
    if args.device is not None:
        _device(args.device)  # --device cuda without CUDA: exit 2 before anything is built
    if args.steps is None:
        raise UserError("--steps is required", hint="e.g. --steps 2e6, or a --config whose options give steps")
    if args.resume:
        if args.init_from is not None:
            raise UserError("--init-from starts a new run; --resume continues one from its own checkpoint",
                            hint="drop one of them")
        trainer = _resume(args, out)
        if trainer is None:
            return 0
    else:
        trainer = _fresh(args, out)
    previous = signal.getsignal(signal.SIGTERM)
    signal.signal(signal.SIGTERM, _on_term)  # a `kill` saves a final checkpoint, as Ctrl-C does
    try:
        summary = trainer.train()
    except KeyboardInterrupt:
        print(f"interrupted; continue with: reflexdsl train --resume --out {out} --steps {args.steps}",
              file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
    line = f"trained to step {summary['steps']} in {summary['session']['wall_s']:.1f} s"
    if "return" in summary["last_eval"]:
        line += f"; last eval return {summary['last_eval']['return']:.2f}"
    print(f"{line}; checkpoint {out / summary['checkpoint']}")
    return 0


def _on_term(signum, frame) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second TERM must not cut the final save short
    raise KeyboardInterrupt


def _apply_recipe(args) -> None:
    """Fill each option not given on the command line from the --config file; its env settings apply when the
    command line trains the same kind of env (walker, or the same Gymnasium id). UserError for a bad file."""
    from reflexdsl.agents.recipe import read_recipe

    try:
        recipe = read_recipe(args.config)
    except ValueError as exc:
        raise UserError(f"--config {exc}", hint="a training config is a run's config.json", exit_code=1) from None
    _check_recipe(args.config, recipe, args.mode)
    args.from_file = set()
    for name, dest in RECIPE_OPTION_FLAGS.items():
        if name in recipe.options and getattr(args, dest) is None:
            setattr(args, dest, recipe.options[name])
            args.from_file.add(dest)
    env = recipe.env
    file_gym = env.get("mode") == "gym"
    if args.mode is None and args.env_id is None:
        args.env_id, args.mode = (env.get("env_id"), None) if file_gym else (None, env.get("mode"))
    same_env = args.env_id == env.get("env_id") if file_gym else args.env_id is None
    if same_env:
        for name in ("topology", "params", "speed") if not file_gym else ():
            if getattr(args, name) is None:
                setattr(args, name, env.get(name))
        args.file_env_kwargs = env.get("env_kwargs", {})
    args.file_hyperparameters = recipe.hyperparameters


def _check_recipe(path: str, recipe, mode: str | None) -> None:
    """A --config file's values, checked as the flags and --set values they stand for are, and blamed on the file
    and the key (exit 1): run options by the flag's type, hyperparameters by HyperParameters.validate, the env by
    check_spec with the walker's speed range."""
    from reflexdsl.agents.config import HyperParameters
    from reflexdsl.agents.environments import EnvSpec, check_spec

    def bad(key: str, problem: str) -> UserError:
        return UserError(f"--config {path}: {key} {problem}".rstrip(), hint="a recipe's value has the range of the flag "
                         "or hyperparameter it stands for", exit_code=1)

    for name, value in recipe.options.items():
        parse = RECIPE_OPTION_TYPES.get(name)
        if parse is None or value is None:
            continue
        try:
            parse(str(value))
        except argparse.ArgumentTypeError as exc:
            raise bad(f"options.{name}", str(exc)) from None
    env = recipe.env
    file_mode = env.get("mode") or mode or "residual"
    hparams = HyperParameters.for_mode(file_mode)
    try:
        for section, values in recipe.hyperparameters.items():
            setattr(hparams, section, dataclasses.replace(getattr(hparams, section), **values))
        hparams.validate()
    except (TypeError, ValueError) as exc:
        raise bad(f"hyperparameters.{exc}", "") from None
    if "speed" in env:
        try:
            options.speed(repr(env["speed"]))
        except argparse.ArgumentTypeError as exc:
            raise bad("env.speed", str(exc)) from None
    try:
        check_spec(EnvSpec(mode=file_mode, env_id=env.get("env_id") or ("?" if file_mode == "gym" else None),
                           topology=env.get("topology"), params=env.get("params"), speed=env.get("speed", 1.2),
                           env_kwargs=env.get("env_kwargs", {})))
    except ValueError as exc:
        raise bad("env", str(exc)) from None


def _fresh(args, out: Path):
    from reflexdsl.agents.config import HyperParameters
    from reflexdsl.agents.trainer import RunOptions, write_run_config

    if out.is_dir() and all(_TEMPORARY.match(p.name) for p in out.iterdir()):
        from reflexdsl.fileio import remove_stale_temporaries

        remove_stale_temporaries(out)  # a run killed while writing its config.json left only its temporary
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise UserError(f"run folder {out} already exists and is not empty",
                        hint="add --resume to continue it, or choose a new --out")
    if args.init_from is not None and args.env_id is None:
        _bundle_defaults(args)
    spec = _env_spec(args)
    hparams = HyperParameters.for_mode(spec.mode)
    for section, values in args.file_hyperparameters.items():  # the --config file's, then --set's
        setattr(hparams, section, dataclasses.replace(getattr(hparams, section), **values))
    _apply_overrides(hparams, args.overrides)
    source = _warm_start_source(args.init_from) if args.init_from is not None else None
    walker = spec.mode != "gym"
    # the walker's defaults are the fastest measured on 2 cores (docs/PERFORMANCE.md): 8 envs stepped in this
    # process while a background thread runs the updates
    n_envs = args.envs or (8 if walker else 1)
    schedule = args.schedule or ("overlap" if walker else "rounds")
    vectorization = _vectorization(args.vector or "auto", walker, n_envs, schedule)
    if vectorization == "batch" and not walker:
        raise UserError("--vector batch is for the walker (--mode residual/direct/dep), not --env-id",
                        hint="use --vector sync or async for a Gymnasium env")
    _check_ray(args, vectorization, n_envs)
    options = RunOptions(
        steps=args.steps, n_envs=n_envs, seed=0 if args.seed is None else args.seed,
        vectorization=vectorization, schedule=schedule, ray_actors=args.ray_actors,
        device=_device(args.device or "cpu"),
        eval_every=_default(args.eval_every, 50_000 if walker else 5_000),
        eval_episodes=_default(args.eval_episodes, 3),
        checkpoint_every=_default(args.checkpoint_every, 25_000),
        keep_checkpoints=_default(args.keep_checkpoints, 2),
        log_every=_default(args.log_every, 5_000 if walker else 1_000),
        save_replay=bool(args.save_replay), progress=args.progress,
        tensorboard=_default(args.tensorboard, True),
        init_from=None if source is None else str(source[0]))
    trainer = _make_trainer(out, spec, hparams, options, args.ray_address)
    if source is not None:
        path, payload = source
        try:
            trainer.warm_start(payload)
        except ValueError as exc:
            trainer.close()
            raise UserError(f"--init-from {args.init_from}: {exc}",
                            hint="a policy can only start a run of the same mode and action space") from None
        print(f"starting from {path} (step {payload['counters']['steps']} of {payload['env']['mode']} run)")
    out.mkdir(parents=True, exist_ok=True)
    write_run_config(out, spec, hparams, options)
    return trainer


def _resume(args, out: Path):
    from reflexdsl.agents.checkpoint import CheckpointError, checkpoint_dir, list_checkpoints, load_checkpoint
    from reflexdsl.agents.policy import check_policy_payload
    from reflexdsl.agents.trainer import RunOptions
    from reflexdsl.fileio import remove_stale_temporaries

    if not out.is_dir():
        raise UserError(f"--resume: no run folder {out}", hint="start it without --resume first")
    found = list_checkpoints(out)
    if not found:
        raise UserError(f"--resume: no checkpoint in {out / 'checkpoints'}",
                        hint="the run never reached its first checkpoint; start a new --out")
    for folder in (out, checkpoint_dir(out)):  # what a kill -9 during a checkpoint write left behind
        for stale in remove_stale_temporaries(folder):
            print(f"removed {stale}, left by an interrupted write", file=sys.stderr)
    step, path = found[-1]
    hint = f"delete it to resume from {found[-2][1].name}" if len(found) > 1 else "no older checkpoint exists"
    try:
        payload = load_checkpoint(path)
        hparams, spec = check_policy_payload(payload, path)
        saved = payload.get("options")
        if not isinstance(saved, dict):
            raise CheckpointError(f"{path} holds no run options")
        options = RunOptions(**saved)
    except CheckpointError as exc:
        raise UserError(str(exc), hint=hint, exit_code=1) from None
    except TypeError as exc:
        raise UserError(f"{path}: its run options are not this version's: {exc}", hint=hint, exit_code=1) from None
    _check_unchanged(args, spec, options.to_dict())
    if args.steps <= payload["counters"]["steps"]:
        print(f"{out} is already at step {payload['counters']['steps']} >= --steps {args.steps}; nothing to do")
        return None
    options.steps = args.steps
    for name in RESUMABLE_OPTIONS:
        value = getattr(args, name)
        if value is not None:
            setattr(options, name, value)
    _check_ray(args, options.vectorization, options.n_envs)
    if options.device not in DEVICES:
        raise UserError(f"{path}: its run options name the device {options.device!r}", hint=hint, exit_code=1)
    options.device = _device(options.device)
    trainer = _make_trainer(out, spec, hparams, options, args.ray_address)
    try:
        trainer.restore(payload)
    except (KeyError, TypeError, ValueError, RuntimeError, IndexError, AttributeError) as exc:
        trainer.close()
        reason = str(exc).splitlines()[0][:300] if str(exc) else type(exc).__name__
        raise UserError(f"{path}: the training state does not load: {reason}", hint=hint, exit_code=1) from None
    print(f"resuming {out} from {path.name} (step {step})")
    return trainer


def _bundle_defaults(args) -> None:
    """--init-from a shipped bundle: the new run's topology and parameter file default to the bundle's (its
    nominal copy), and the topology must have the structure and residual slots the policy was trained on."""
    from reflexdsl.agents.bundle import find_bundle

    if not Path(args.init_from).exists():
        return  # _warm_start_source says so
    bundle = find_bundle(args.init_from)  # a broken bundle: BundleError, exit 1
    if bundle is None:
        return
    if args.params is None and bundle.nominal_path is not None:
        args.params = str(bundle.nominal_path)
    args.topology = str(bundle.check_topology(args.topology))


def _warm_start_source(given: str):
    """(checkpoint path, payload) of --init-from; a missing or corrupt file is a CheckpointError (exit 1)."""
    from reflexdsl.agents.checkpoint import load_checkpoint
    from reflexdsl.agents.policy import check_policy_payload, resolve_checkpoint

    path = resolve_checkpoint(given)
    payload = load_checkpoint(path)
    if not isinstance(payload, dict) or not {"env", "agent", "obs_dim", "act_dim", "action_map", "counters"} <= payload.keys():
        raise UserError(f"--init-from {given}: {path} is not a training checkpoint", exit_code=1)
    check_policy_payload(payload, path)  # a forged config or arrays: CheckpointError, exit 1
    return path, payload


def _check_unchanged(args, spec, saved: dict) -> None:
    if args.env_kwargs:
        raise UserError("--resume keeps the run's env; --env-kwarg is not allowed",
                        hint="start a new --out to change the env")
    given = {"--mode": (args.mode, spec.mode if spec.mode != "gym" else None),
             "--env-id": (args.env_id, spec.env_id), "--topology": (args.topology, spec.topology),
             "--params": (args.params, spec.params), "--speed": (args.speed, spec.speed),
             "--envs": (args.envs, saved["n_envs"]), "--seed": (args.seed, saved["seed"])}
    for flag, (value, kept) in given.items():
        if value is not None and value != kept:
            raise UserError(f"--resume continues the run as it was started, with {flag} {kept}, not {value}",
                            hint=f"drop {flag}, or start a new --out")
    for flag, name in (("--vector", "vectorization"), ("--schedule", "schedule")):
        value = getattr(args, name if name != "vectorization" else "vector")
        if value is not None and value != "auto" and value != saved[name]:  # (--vector auto: keep the saved)
            raise UserError(f"--resume continues the run with {flag} {saved[name]}",
                            hint=f"drop {flag}, or start a new --out")
    if args.overrides:
        raise UserError("--resume keeps the run's hyperparameters; --set is not allowed",
                        hint="start a new --out to change hyperparameters")


def _env_spec(args):
    from reflexdsl.agents.environments import EnvSpec

    if args.env_id is not None:
        for flag, value in (("--topology", args.topology), ("--params", args.params), ("--speed", args.speed)):
            if value is not None:
                raise UserError(f"{flag} is a walker option; it does not apply to --env-id {args.env_id}")
        _check_gym_id(args.env_id)
        kwargs = {**args.file_env_kwargs, **_env_kwargs(args.env_kwargs)}
        _check_gym_kwargs(args.env_id, kwargs)
        return EnvSpec(mode="gym", env_id=args.env_id, env_kwargs=kwargs)
    if args.mode is None:
        raise UserError("choose what to train: --mode residual|direct|dep (the walker) or --env-id ID "
                        "(a Gymnasium env)")
    topology = args.topology or str(DEFAULT_TOPOLOGY)
    if not Path(topology).is_file():
        raise UserError(f"topology file not found: {topology}", hint="pass --topology PATH to a .reflex file")
    if args.params is not None and not Path(args.params).is_file():
        raise UserError(f"parameter file not found: {args.params}")
    speed = 1.2 if args.speed is None else args.speed
    if not speed > 0:
        raise UserError(f"--speed must be a positive speed in m/s, got {speed}")
    options.check("--speed", speed, options.speed)
    return EnvSpec(mode=args.mode, topology=topology, params=args.params, speed=speed,
                   env_kwargs={**args.file_env_kwargs, **_env_kwargs(args.env_kwargs)})


def _env_kwargs(items: list[str]) -> dict:
    kwargs = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name.strip().isidentifier():
            raise UserError(f"--env-kwarg {item}: expected NAME=VALUE, e.g. position_noise=0.05")
        if len(text) > 10_000:
            raise UserError(f"--env-kwarg {name.strip()}: the value is {len(text)} characters long (at most 10000)")
        try:
            kwargs[name.strip()] = json.loads(text)
        except json.JSONDecodeError:
            kwargs[name.strip()] = text  # a bare string
        except RecursionError:
            raise UserError(f"--env-kwarg {name.strip()}: the value is nested too deeply") from None
    return kwargs


def _check_gym_id(env_id: str) -> None:
    import gymnasium as gym

    try:
        gym.spec(env_id)
    except gym.error.Error as exc:
        raise UserError(f"--env-id {env_id}: {exc}", hint="e.g. Pendulum-v1, MountainCarContinuous-v0") from None


# what gym.make itself takes besides the env's own arguments
GYM_MAKE_ARGUMENTS = {"max_episode_steps": int, "disable_env_checker": bool}


def _check_gym_kwargs(env_id: str, kwargs: dict) -> None:
    """--env-kwarg values for a Gymnasium env, against its constructor's signature (exit 2 before any env is
    built): a name it has (or gym.make's own), and a value of its default's kind (a number for g=10.0), a
    render_mode it lists. An env whose constructor takes **kwargs accepts any name."""
    import inspect

    import gymnasium as gym

    spec = gym.spec(env_id)
    try:
        creator = gym.envs.registration.load_env_creator(spec.entry_point) if isinstance(spec.entry_point, str) \
            else spec.entry_point
        parameters = inspect.signature(creator).parameters
    except (ImportError, AttributeError, TypeError, ValueError):
        return  # not inspectable here: gym.make's own error stands
    open_ended = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values())
    metadata = getattr(creator, "metadata", {}) or {}
    for name, value in kwargs.items():
        shown = repr(value) if len(repr(value)) <= 60 else f"{repr(value)[:40]}…"
        if name in GYM_MAKE_ARGUMENTS:
            kind = GYM_MAKE_ARGUMENTS[name]
            if value is not None and not (isinstance(value, kind) and (kind is bool or not isinstance(value, bool))):
                raise UserError(f"--env-kwarg {name}: gym.make takes {kind.__name__}, got {shown}")
            continue
        parameter = parameters.get(name)
        if parameter is None or parameter.kind in (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD):
            if open_ended:
                continue
            known = [n for n, p in parameters.items() if p.kind is not inspect.Parameter.VAR_POSITIONAL
                     and n != "self"] + list(GYM_MAKE_ARGUMENTS)
            close = [k for k in known if k.lower() == name.lower()] or difflib.get_close_matches(name, known, n=1)
            raise UserError(f"--env-kwarg {name}: unexpected keyword argument {name!r} for {env_id}",
                            hint="check the --env-kwarg values; " + (f"did you mean {close[0]}?" if close
                                                                     else f"it takes {', '.join(known)}"))
        default = parameter.default
        if name == "render_mode":
            modes = metadata.get("render_modes", [])
            if value is not None and value not in modes:
                raise UserError(f"--env-kwarg render_mode: {env_id} renders {', '.join(map(repr, modes)) or 'nothing'}, "
                                f"not {shown}")
        elif isinstance(default, bool):
            if not isinstance(value, bool):
                raise UserError(f"--env-kwarg {name}: {env_id} takes true or false (default {default}), got {shown}")
        elif isinstance(default, int | float):
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise UserError(f"--env-kwarg {name}: {env_id} takes a finite number (default {default!r}), "
                                f"got {shown}")
        elif isinstance(default, str) and not isinstance(value, str):
            raise UserError(f"--env-kwarg {name}: {env_id} takes a string (default {default!r}), got {shown}")


def _device(choice: str) -> str:
    """The learner's device for a --device choice (or a recipe's or a saved run's); exit 2 for cuda without CUDA."""
    from reflexdsl.agents.trainer import resolve_device

    try:
        return resolve_device(choice)
    except ValueError as exc:
        raise UserError(f"--{exc}", hint="use --device cpu, or --device auto (cuda when there is one)") from None


def _check_ray(args, vectorization: str, n_envs: int) -> None:
    """--ray-actors and --ray-address belong to --vector ray (a --config file's ray_actors is dropped for another
    --vector); with it, Ray must be installed, the actors at most the envs, and a cluster address must answer (a
    message within seconds, not minutes of ray.init's retries)."""
    if vectorization != "ray":
        if args.ray_actors is not None and "ray_actors" in getattr(args, "from_file", ()):
            args.ray_actors = None
        for flag, value in (("--ray-actors", args.ray_actors), ("--ray-address", args.ray_address)):
            if value is not None:
                raise UserError(f"{flag} is for --vector ray (this run steps its envs with {vectorization})",
                                hint=f"add --vector ray, or drop {flag}")
        return
    from reflexdsl.agents.ray_envs import require_ray

    require_ray()
    if args.ray_actors is not None and args.ray_actors > n_envs:
        raise UserError(f"--ray-actors {args.ray_actors}: more actors than the {n_envs} envs (--envs); each "
                        "actor holds at least one", hint=f"use --ray-actors {n_envs} or fewer, or more --envs")
    options.ray_address(args.ray_address, "--ray-address")


def _make_trainer(out: Path, spec, hparams, options, ray_address: str | None = None):
    """Build (and reset once, in this process) one env first, so that a bad env option is reported as a
    message before any worker process starts or any file is written."""
    import gymnasium as gym

    from reflexdsl.agents.environments import check_spec, make_env
    from reflexdsl.agents.trainer import Trainer

    try:
        check_spec(spec)  # a bad --env-kwarg, or a recipe's env, before any env is built
        probe = make_env(spec)
        try:
            probe.reset(seed=options.seed)
            if spec.mode == "gym":  # an env argument of the right kind can still break a step
                probe.action_space.seed(options.seed)
                probe.step(probe.action_space.sample())
        finally:
            probe.close()
        return Trainer(out, spec, hparams, options, ray_address=ray_address)
    except (ValueError, TypeError, AttributeError) as exc:  # spaces MPO cannot handle, or a bad --env-kwarg
        hint = "check the --env-kwarg values" if spec.env_kwargs else None
        raise UserError(f"{spec.describe()}: {str(exc).splitlines()[0][:500] if str(exc) else type(exc).__name__}",
                        hint=hint) from None
    except gym.error.DependencyNotInstalled as exc:
        raise UserError(f"{spec.describe()}: {exc}", exit_code=1) from None


def _apply_overrides(hparams, overrides: list[str]) -> None:
    for assignment in overrides:
        try:
            hparams.override(assignment)
        except ValueError as exc:
            shown = assignment if len(assignment) <= 80 else f"{assignment[:60]}…"
            raise UserError(f"--set {shown}: {exc}", hint="names are the fields of agents/config.py") from None
    try:
        hparams.validate()
    except ValueError as exc:
        raise UserError(f"--set: {exc}") from None


def _vectorization(choice: str, walker: bool, n_envs: int, schedule: str) -> str:
    """auto: worker processes for the walker when the loop would otherwise wait for updates ("rounds");
    with "overlap" the walker's envs step here, batched, while the updates run in a thread, which measured
    faster (batch and sync give the same run; docs/PERFORMANCE.md)."""
    if choice != "auto":
        return choice
    if walker and schedule == "overlap":
        return "batch"
    return "async" if walker and n_envs >= 2 else "sync"


def _default(value, fallback):
    return fallback if value is None else value


MAX_ENVS = 1024  # parallel envs, evaluation episodes, threads: each env is a MuJoCo model in memory


def _count(text: str) -> int:
    """A positive whole number of steps, at most MAX_STEPS; accepts 2e6."""
    value = _number(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive whole number, got {text}")
    if value > MAX_STEPS:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_STEPS:.0e} steps, got {text}")
    return value


def _count0(text: str) -> int:
    value = _number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be zero or a positive whole number, got {text}")
    if value > MAX_STEPS:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_STEPS:.0e}, got {text}")
    return value


def _positive(text: str) -> int:
    value = _count(text)
    if value > MAX_ENVS:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_ENVS}, got {text}")
    return value


def _number(text: str) -> int:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if not math.isfinite(value) or value != int(value):
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}")
    return int(value)


# RunOptions field -> the type of the flag it stands for: a recipe's value has the flag's range (_check_recipe)
RECIPE_OPTION_TYPES = {"steps": _count, "n_envs": _positive, "seed": options.seed, "eval_every": _count0,
                       "eval_episodes": _positive, "checkpoint_every": _count, "keep_checkpoints": _count0,
                       "log_every": _count, "ray_actors": _positive}
