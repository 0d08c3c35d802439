"""`reflexdsl inspect TOPOLOGY`: which pathways carry stimulation, and which parameters move the gait."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from reflexdsl.errors import UserError
from reflexdsl.fileio import input_file
from reflexdsl.limits import MAX_DURATION_S, finite, shown

from . import options

EXAMPLES = """examples:
  reflexdsl inspect topologies/h0918_rs2.reflex --params topologies/h0918_rs2.speed1.2.params.json --speed 1.2
  reflexdsl inspect ... --speed 1.2 --out out/inspect --json              # table, heat map, JSON
  reflexdsl inspect ... --speed 1.2 --save-inputs out/rs2.inputs.npz      # keep the kernel's inputs
  reflexdsl inspect topologies/h0918_rs2.reflex --inputs out/rs2.inputs.npz   # re-read them, no walking
  reflexdsl inspect ... --speed 1.2 --sensitivity --suggest-residual 4 --out out/sens   # ±10 % on every parameter
  reflexdsl inspect ... --speed 1.2 --sensitivity --only st.vasti.KF,all.soleus.KF --step 0.2
"""

INPUTS_FORMAT = "reflexdsl.kernel-inputs/1"
# a recording of the longest walk (600 s: 120 000 control steps of ~70 sensor values and the phases) is ~70 MB
# of float64 uncompressed; more, compressed or not, is not a recording --save-inputs writes
MAX_INPUTS_BYTES = 256 << 20


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "inspect", help="pathway activity of a walking controller, and parameter sensitivity",
        description="Walk the reflex controller (or read recorded kernel inputs) and report, per pathway term "
                    "with legs pooled, the share of its group's time it is active, its mean and peak "
                    "contribution to the target's stimulation and its share of the target's total; silent "
                    "pathways and silent residual slots are flagged.  --sensitivity instead scales every "
                    "tunable parameter by (1 ± step) and measures survival, return (the paper's reward), speed "
                    "and gait scores.",
        epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("topology", help="a .reflex topology file")
    p.add_argument("--params", help="parameter file (default: the topology's literals)")
    p.add_argument("--speed", type=float, help="target speed, m/s (default: the parameter file's)")
    p.add_argument("--duration", type=float, default=25.0, help="walk length for the activity table, s (default 25)")
    p.add_argument("--inputs", help="read recorded kernel inputs (.npz from --save-inputs) instead of walking")
    p.add_argument("--save-inputs", help="write the kernel's inputs of the walk to this .npz")
    p.add_argument("--out", help="folder for the table (.md), JSON and figure (.png)")
    p.add_argument("--json", action="store_true", help="print JSON instead of the markdown table")
    s = p.add_argument_group("sensitivity")
    s.add_argument("--sensitivity", action="store_true", help="finite differences over the parameters")
    s.add_argument("--only", help="comma-separated parameter names (default: every tunable parameter)")
    s.add_argument("--step", type=float, default=0.1, help="relative change ± (default 0.1, i.e. ±10 %%)")
    s.add_argument("--starts", type=int, help="starts per change (default: sensitivity 4, readiness 12)")
    s.add_argument("--episode", type=float, help="episode length, s (default: sensitivity 10, readiness 25)")
    s.add_argument("--first-seed", type=int, help="seed of the first noisy start (default: sensitivity 1, readiness 300)")
    s.add_argument("--workers", type=int, default=None, help="parallel workers (default: all cores)")
    s.add_argument("--suggest-residual", type=int, metavar="K", help="propose K residual slots (see the docs' rule)")
    r = p.add_argument_group("residual readiness")
    r.add_argument("--readiness", action="store_true",
                   help="survival with the residual slots held off zero: ±offset on each slot, an OU a(t) on all, "
                        "and ±0.5 on each slot to show it changes something")
    r.add_argument("--offset", type=float, default=0.2, help="constant offset per slot (default 0.2)")
    r.add_argument("--ou-std", type=float, default=0.2, help="OU stationary std on all slots (default 0.2)")
    r.add_argument("--white-std", type=float, default=0.15,
                   help="std of the white-noise probes, drawn anew every control step (default 0.15, the shipped "
                        "recipes' exploration)")
    r.add_argument("--noise", type=float, nargs=2, metavar=("POS", "VEL"), default=(0.01, 0.05),
                   help="start noise: position (rad) and velocity (rad/s) std (default 0.01 0.05, as in training)")
    r.add_argument("--probes", default="zero,offset,ou,live",
                   help="which probes: zero (a = 0), offset (±--offset per slot), ou (OU on all slots), "
                        "ou-each (the same OU draw on one slot at a time), ou-but (on all slots but one), "
                        "white, white-each, white-but (iid noise every step, as the trainer explores), "
                        "live (±0.5 per slot); comma-separated (default zero,offset,ou,live)")
    p.set_defaults(func=run)


MIN_WALK_S = 2.0  # the activity table and the probes need a few gait cycles


def _check_args(args) -> None:
    walk_s = options.real(MIN_WALK_S, MAX_DURATION_S, what="a duration in seconds")
    options.check_all(args, {"--speed": options.speed, "--duration": walk_s, "--episode": walk_s,
                             "--starts": options.whole(1, 1000), "--first-seed": options.seed,
                             "--workers": options.whole(1, 1024), "--suggest-residual": options.whole(1, 1000)})
    options.check("--noise", args.noise[0], options.position_noise)
    options.check("--noise", args.noise[1], options.velocity_noise)
    if not (math.isfinite(args.step) and 0 < args.step < 1):
        raise UserError("--step must be in (0, 1), e.g. 0.1 for ±10 %")
    for flag, value in (("--offset", args.offset), ("--ou-std", args.ou_std), ("--white-std", args.white_std)):
        if not (math.isfinite(value) and 0 < value <= 1):
            raise UserError(f"{flag} must be in (0, 1] (a residual action)")
    from reflexdsl.optimize.readiness import PROBE_KINDS

    unknown = set(args.probes.split(",")) - set(PROBE_KINDS)
    if unknown:
        raise UserError(f"--probes: unknown kind(s) {', '.join(sorted(unknown))}", hint=", ".join(PROBE_KINDS))
    if args.readiness and args.sensitivity:
        raise UserError("choose one of --sensitivity and --readiness")
    if args.readiness and args.inputs:
        raise UserError("--inputs replays a recording; --readiness must walk", hint="drop one of them")
    if (args.suggest_residual or args.only) and not args.sensitivity:
        raise UserError("--only and --suggest-residual belong to --sensitivity", hint="add --sensitivity")
    if args.inputs and args.sensitivity:
        raise UserError("--inputs replays a recording; --sensitivity must walk", hint="drop one of them")
    for flag, path, suffix in (("--inputs", args.inputs, ".npz"), ("--save-inputs", args.save_inputs, ".npz")):
        if path and not path.endswith(suffix):
            raise UserError(f"{flag} {path}: kernel inputs are an {suffix} file")
    if args.inputs:
        input_file(args.inputs, "--inputs", MAX_INPUTS_BYTES)  # a FIFO or /dev/zero is refused unread
    if args.save_inputs and not Path(args.save_inputs).resolve().parent.is_dir():
        raise UserError(f"--save-inputs {args.save_inputs}: the folder does not exist")
    options.output_path(args.save_inputs, "--save-inputs")
    options.output_path(args.out, "--out", folder=True)


def run(args) -> int:
    import reflexdsl

    _check_args(args)
    if not Path(args.topology).exists():
        raise UserError(f"{args.topology}: no such topology file", exit_code=1)
    topo = reflexdsl.load(args.topology)
    kernel = reflexdsl.compile(topo, dt=0.005, n_envs=1)
    extra: dict = {}
    if args.params:  # a per-speed file, or a speed family at --speed
        from reflexdsl.lang.tools.paramfile import read_family

        family = read_family(args.params, topo)
        if family.varies:
            if args.speed is None:
                raise UserError(f"--speed is needed: {args.params} is a speed family "
                                f"({', '.join(f'{v:g}' for v in family.speeds)} m/s)")
            lo, hi = family.speed_range
            if not lo <= args.speed <= hi:
                raise UserError(f"--speed {args.speed:g} lies outside the knots of the speed family {args.params} "
                                f"[{lo:g}, {hi:g}] m/s")
        family.apply(kernel, args.speed)
        extra = family.extra_at(args.speed)
    speed = args.speed if args.speed is not None else extra.get("speed")
    if args.sensitivity:
        return _run_sensitivity(args, kernel, speed)
    if args.readiness:
        return _run_readiness(args, kernel, speed)
    if args.inputs:
        inputs, meta = _read_inputs(args.inputs, kernel)
    else:
        if speed is None:
            raise UserError("--speed is needed (the parameter file does not name one)")
        inputs, meta = _walk(kernel, extra, float(speed), args.duration)
        if args.save_inputs:
            _write_inputs(args.save_inputs, kernel, inputs, meta)
    return _report_activity(args, kernel, inputs, meta)


def _walk(kernel, extra: dict, speed: float, duration: float):
    from reflexdsl.envs.batch_walker import BatchWalker
    from reflexdsl.optimize.objective import EpisodeSettings, initial_states, run_episode

    settings = EpisodeSettings(target_speed=speed, duration_s=duration, n_initial_states=1)
    offsets = dict(extra.get("init_offsets", {}))
    init = initial_states(settings, offsets, float(extra.get("pelvis_height_offset", 0.0)))[0]
    episode = run_episode(BatchWalker(kernel), init, settings, keep_inputs=True)
    meta = {"speed_target": speed, "duration_s": duration, "walked_s": episode["time"],
            "survived": episode["survived"], "mean_speed": episode["speed"]}
    return episode["inputs"], meta


def _write_inputs(path: str, kernel, inputs: dict, meta: dict) -> None:
    import io

    import numpy as np

    from reflexdsl.fileio import atomic_write

    buffer = io.BytesIO()
    arrays = {f"sensor.{k}": v for k, v in inputs["sensors"].items()}
    arrays["phases"] = inputs["phases"]
    if inputs["residual"] is not None:
        arrays["residual"] = inputs["residual"]
    header = {"format": INPUTS_FORMAT, "topology_hash": kernel.plan.structure_hash, "dt": kernel.dt,
              "params": dict(zip(kernel.param_names, kernel.params.tolist(), strict=True)), "meta": meta}
    np.savez_compressed(buffer, header=np.array(json.dumps(header)), **arrays)
    atomic_write(Path(path), buffer.getvalue())
    print(f"wrote {path}", file=sys.stderr)


def _read_inputs(path: str, kernel):
    """The kernel inputs recorded in `path` (--save-inputs), every part checked before use: the archive's size
    unpacked, the header's types, the arrays' kinds, shapes and values (that `path` is a regular file of at most
    MAX_INPUTS_BYTES, `_check_args` made sure before any work). UserError (exit 1) naming the problem."""
    import zipfile
    import zlib

    import numpy as np

    def bad(problem: str) -> UserError:
        return UserError(f"{path}: not a kernel-inputs recording ({problem})",
                         hint="write one with `reflexdsl inspect ... --save-inputs FILE.npz`", exit_code=1)

    try:
        with zipfile.ZipFile(path) as archive:  # np.load would unpack a member of any size
            unpacked = sum(info.file_size for info in archive.infolist())
        if unpacked > MAX_INPUTS_BYTES:
            raise bad(f"{unpacked >> 20} MiB unpacked, more than {MAX_INPUTS_BYTES >> 20} MiB")
        with np.load(path, allow_pickle=False) as data:
            if "header" not in data.files:
                raise bad("no header")
            header = json.loads(str(data["header"]))
            if not isinstance(header, dict) or header.get("format") != INPUTS_FORMAT:
                found = header.get("format") if isinstance(header, dict) else type(header).__name__
                raise UserError(f"{path}: not a kernel-inputs recording (format {found!r})", exit_code=1)
            if "phases" not in data.files:
                raise bad("no gait phases")
            arrays = {k: data[k] for k in data.files if k.startswith("sensor.") or k in ("phases", "residual")}
    except UserError:
        raise
    except RecursionError:
        raise bad("its header is nested too deeply") from None
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error, RuntimeError,
            NotImplementedError) as exc:  # JSONDecodeError is a ValueError; zlib.error: a damaged packed member
        raise bad(f"{type(exc).__name__}: {str(exc)[:300]}") from None
    for name, value in arrays.items():
        numeric = value.dtype.kind in "iu" if name == "phases" else value.dtype.kind in "iuf"
        if not numeric or value.ndim not in (1, 2) or not np.isfinite(value).all():
            raise bad(f"{name} must be a 1-D or 2-D array of finite numbers, got {value.dtype} of shape "
                      f"{value.shape}")
    sensors = {k.removeprefix("sensor."): v.astype(float) for k, v in arrays.items() if k.startswith("sensor.")}
    phases, residual = arrays["phases"], arrays.get("residual")
    if header.get("topology_hash") != kernel.plan.structure_hash:
        raise UserError(f"{path} was recorded with another topology", exit_code=1,
                        hint="inspect it with the topology it was recorded with")
    dt = header.get("dt")
    if not (finite(dt) and abs(dt - kernel.dt) <= 1e-12):
        raise UserError(f"{path} was recorded with a control step of {shown(dt)} s, not {kernel.dt} s", exit_code=1)
    params = header.get("params")
    if not isinstance(params, dict) or set(params) != set(kernel.param_names):
        raise UserError(f"{path}: its parameters do not match the topology's", exit_code=1)
    values = [params[n] for n in kernel.param_names]
    if not all(finite(v) for v in values):
        raise bad("its parameter values must be finite numbers")
    meta = header.get("meta", {})
    if not isinstance(meta, dict):
        raise bad(f"its meta must be an object, got {type(meta).__name__}")
    kernel.params = np.array(values, dtype=float)
    steps = phases.shape[0] if phases.ndim == 2 else -1
    if phases.ndim != 2 or phases.shape[1] != len(kernel.legs) or any(v.shape[0] != steps for v in sensors.values()):
        raise UserError(f"{path}: arrays of inconsistent shape", exit_code=1)
    if phases.min(initial=0) < 0 or phases.max(initial=0) > 4:
        raise UserError(f"{path}: gait phases must be integers 0–4", exit_code=1)
    if residual is not None:
        residual = residual.astype(float)
        if residual.shape != (steps, len(kernel.residual_names)):
            raise UserError(f"{path}: residual actions of shape {residual.shape}, expected "
                            f"({steps}, {len(kernel.residual_names)})", exit_code=1)
    meta = {k: v for k, v in meta.items() if isinstance(v, str | int | float | bool) or v is None}
    for key, value in list(meta.items()):  # shown in the report's title: the recorded walk's own numbers
        if key in ("speed_target", "walked_s", "duration_s", "mean_speed") and not finite(value):
            meta.pop(key)
    meta["source"] = path
    return {"sensors": sensors, "phases": phases.astype(int), "residual": residual}, meta


def _report_activity(args, kernel, inputs: dict, meta: dict) -> int:
    from reflexdsl.analysis.pathways import (
        as_json,
        heat_map,
        markdown,
        slot_activity,
        term_activity,
        warnings,
    )
    from reflexdsl.lang.backend.activity import sensor_rows, slot_authority, trace_terms

    plan = kernel.plan
    try:
        rows = sensor_rows(plan, inputs["sensors"])
    except (KeyError, ValueError) as exc:
        raise UserError(f"the recording does not fit the topology: {exc}", exit_code=1) from None
    trace = trace_terms(plan, kernel.params, rows, inputs["phases"], inputs["residual"])
    terms = term_activity(plan, trace)
    authority = slot_authority(plan, kernel.params, rows, inputs["phases"], inputs["residual"], base=trace)
    slots = slot_activity(plan, trace, authority)
    name = Path(args.topology).stem
    title = f"{name}" + (f", {Path(args.params).name}" if args.params else "") + (
        f", {meta['speed_target']} m/s" if meta.get("speed_target") else "")
    if meta.get("walked_s") is not None:
        title += f", {meta['walked_s']:.1f} s walked"
    text_md = markdown(terms, slots, title)
    text_json = as_json(terms, slots, {"topology": args.topology, "params": args.params, **meta})
    if args.out:
        _write_report(args.out, "pathways", text_md, text_json, lambda path: heat_map(terms, path, title))
    print(text_json if args.json else text_md, end="")
    if not slots:
        print("note: the topology has no residual slots", file=sys.stderr)
    if meta.get("survived") is False and meta.get("walked_s") is not None:
        print(f"warning: the walker fell after {meta['walked_s']:.2f} s; the table covers that time only",
              file=sys.stderr)
    for line in warnings(terms, slots):
        print(f"warning: {line}", file=sys.stderr)
    return 0


def _write_report(out: str, stem: str, text_md: str, text_json: str, figure=None) -> None:
    """DIR/STEM.md, DIR/STEM.json and, when `figure(path)` is given, DIR/STEM.png."""
    from reflexdsl.fileio import write_text_atomic

    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    write_text_atomic(folder / f"{stem}.md", text_md)
    write_text_atomic(folder / f"{stem}.json", text_json)
    names = [f"{stem}.md", f"{stem}.json"]
    if figure is not None:
        figure(folder / f"{stem}.png")
        names.append(f"{stem}.png")
    print(f"wrote {out}/{', '.join(names)}", file=sys.stderr)


def _with_progress(total: int, unit: str, work):
    """`work(progress)` with a progress bar on stderr that `progress()` advances by one."""
    from tqdm import tqdm

    bar = tqdm(total=total, unit=unit, dynamic_ncols=True, file=sys.stderr)
    try:
        return work(lambda: bar.update(1))
    finally:
        bar.close()


def _run_sensitivity(args, kernel, speed) -> int:
    import os

    from reflexdsl.optimize.sensitivity import (
        SensitivitySettings,
        effects_figure,
        effects_json,
        effects_markdown,
        sensitivity,
        suggest_slots,
    )

    if speed is None:
        raise UserError("--speed is needed (the parameter file does not name one)")
    names = [n.strip() for n in args.only.split(",") if n.strip()] if args.only else None
    if names is not None:
        table = kernel.plan.table
        resolved = []
        for n in names:
            c = table.canonical(n)
            if c is None:
                hint = table.suggest(n)
                raise UserError(f"--only: unknown parameter {n!r}",
                                hint=hint or "`reflexdsl params TOPOLOGY` lists them")
            resolved.append(c)
        names = resolved
    settings = SensitivitySettings(topology=args.topology, params=args.params, speed=float(speed), step=args.step,
                                   starts=args.starts or 4, duration_s=args.episode or 10.0,
                                   first_seed=0 if args.first_seed is None else args.first_seed - 1)
    workers = args.workers or os.cpu_count() or 1
    total = 1 + 2 * (len(names) if names is not None else len(kernel.param_names))
    nominal, effects = _with_progress(total, "run", lambda progress: sensitivity(settings, names, workers=workers,
                                                                                progress=progress))
    slots = dict(zip(kernel.residual_params, kernel.residual_names, strict=True))
    suggested = suggest_slots(effects, args.suggest_residual) if args.suggest_residual else []
    text_md = effects_markdown(nominal, effects, settings, slots, suggested)
    payload = effects_json(nominal, effects, settings, suggested)
    payload["slots"] = slots
    if args.out:
        title = f"{Path(args.topology).stem} at {speed} m/s, ±{args.step:g}"
        _write_report(args.out, "sensitivity", text_md, json.dumps(payload, indent=1) + "\n",
                      lambda path: effects_figure(effects, path, title, slots))
    print(json.dumps(payload, indent=1) if args.json else text_md, end="" if not args.json else "\n")
    if args.suggest_residual:
        chosen = ", ".join(e.name for e in suggested) or "none"
        print(f"suggested residual slots: {chosen}", file=sys.stderr)
    return 0


def _run_readiness(args, kernel, speed) -> int:
    import os

    from reflexdsl.optimize.readiness import (
        ReadinessSettings,
        probes,
        readiness,
        readiness_json,
        readiness_markdown,
    )

    if speed is None:
        raise UserError("--speed is needed (the parameter file does not name one)")
    if not kernel.residual_names:
        raise UserError(f"{args.topology} has no residual slots to probe",
                        hint="add a `residual` block, or inspect its pathways without --readiness")
    settings = ReadinessSettings(topology=args.topology, params=args.params, speed=float(speed),
                                 starts=args.starts or 12, duration_s=args.episode or 25.0,
                                 first_seed=300 if args.first_seed is None else args.first_seed,
                                 offset=args.offset, ou_std=args.ou_std, white_std=args.white_std,
                                 position_noise=args.noise[0], velocity_noise=args.noise[1],
                                 kinds=tuple(args.probes.split(",")))
    total = len(probes(settings, list(kernel.residual_names))) * settings.starts
    workers = args.workers or os.cpu_count() or 1
    slot_names, results = _with_progress(total, "episode", lambda progress: readiness(settings, workers=workers,
                                                                                       progress=progress))
    text_md = readiness_markdown(settings, slot_names, results)
    payload = readiness_json(settings, slot_names, results)
    if args.out:
        _write_report(args.out, "readiness", text_md, json.dumps(payload, indent=1) + "\n")
    print(json.dumps(payload, indent=1) if args.json else text_md, end="\n" if args.json else "")
    return 0
