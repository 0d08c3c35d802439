"""CMA-ES over a topology's parameters (the `cma` library), with checkpoints, resume and a final 25 s check.

CMA works in normalized coordinates z = (x − x0) / std, so one sigma means "one literal std" for every
parameter; bounds come from the topology's literals. Parameters whose std is 0 are held fixed.
"""

from __future__ import annotations

import dataclasses
import signal
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from reflexdsl.errors import UserError
from reflexdsl.fileio import write_text_atomic

from . import checkpoint as ckpt
from .backends import make_backend
from .objective import PELVIS_HEIGHT, EpisodeSettings, Evaluator, SearchSpace

CHECKPOINT_FORMAT = ckpt.FORMAT


@dataclass
class OptimizeConfig:
    topology: str
    out: str
    speed: float = 1.2
    generations: int = 300
    popsize: int | None = None  # None: CMA's default 4 + 3 ln(n)
    workers: int = 2
    backend: str = "local"
    ray_address: str | None = None
    sigma: float = 1.0  # initial CMA step size, in units of each parameter's literal std
    seed: int = 1
    duration_s: float = 10.0
    n_initial_states: int = 3
    init_params: str | None = None  # start from this parameter file instead of the topology's literals
    resume: bool = False
    validate_s: float = 25.0  # the final check of the best candidates
    limits: dict[str, tuple[float, float]] = field(default_factory=dict)  # canonical name -> narrowed search range
    settings: EpisodeSettings = field(default_factory=EpisodeSettings)

    @property
    def checkpoint_path(self) -> Path:
        return Path(self.out).with_suffix("").with_suffix(".ckpt.npz")

    @property
    def log_path(self) -> Path:
        return Path(self.out).with_suffix("").with_suffix(".log.csv")


def _load_start(config: OptimizeConfig):
    import reflexdsl

    path = Path(config.topology)
    if not path.exists():
        raise UserError(f"{path}: no such topology file", exit_code=1)
    text = path.read_text()
    topo = reflexdsl.loads(text, filename=str(path))
    kernel = reflexdsl.compile(topo, dt=0.005, n_envs=1)
    offsets: dict[str, float] = {}
    height = 0.0
    family = config.settings.family
    if family is not None:
        return (text, topo, kernel, _family_space(config, topo, kernel))
    if config.init_params:
        param_file = reflexdsl.read_params(config.init_params, topo)
        param_file.apply(kernel)
        offsets = dict(param_file.extra.get("init_offsets", {}))
        height = float(param_file.extra.get(PELVIS_HEIGHT, 0.0))
    space = SearchSpace.from_kernel(kernel, offsets, height)
    config.limits = _apply_limits(config.limits, kernel, space)
    return text, topo, kernel, space


def _family_space(config: OptimizeConfig, topo, kernel) -> SearchSpace:
    """The family's search space: one parameter set per knot, each starting at the --init family (or per-speed
    file, a family of one speed) at that knot's speed, or at the topology's literals."""
    from reflexdsl.lang.tools.paramfile import read_family

    fam = config.settings.family
    if config.limits:
        raise UserError("--limit is not supported with --family", hint="narrow the bounds in the topology")
    base = SearchSpace.from_kernel(kernel)
    starts = []
    start = read_family(config.init_params, topo) if config.init_params else None
    for speed in fam.knots:
        if start is None:
            starts.append(base.x0.copy())
            continue
        kernel.params = start.vector(speed)
        at = start.start(speed)
        starts.append(SearchSpace.from_kernel(kernel, at["init_offsets"], at["pelvis_height_offset"]).x0)
    return SearchSpace.for_family(base, fam.knots, starts, fam.free)


def _apply_limits(limits: dict[str, tuple[float, float]], kernel,
                  space: SearchSpace) -> dict[str, tuple[float, float]]:
    """Narrow the search range of named parameters (`--limit NAME=LO:HI`) in `space`, inside the topology's own
    bounds, and return the limits by canonical name. A start value outside its narrowed range is moved to the
    nearest end, so the run starts from an admissible point."""
    table = kernel.plan.table
    resolved: dict[str, tuple[float, float]] = {}
    for name, (lo, hi) in limits.items():
        canonical = table.canonical(name)
        if canonical is None:
            hint = table.suggest(name)
            raise UserError(f"--limit: unknown parameter {name!r}",
                            hint=hint or "`reflexdsl params TOPOLOGY` lists them")
        i = space.names.index(canonical)
        if not (space.lower[i] <= lo < hi <= space.upper[i]):
            raise UserError(f"--limit {canonical}={lo:g}:{hi:g} is not a range inside the topology's bounds "
                            f"[{space.lower[i]:g}, {space.upper[i]:g}]", hint="LO < HI, both within the bounds")
        space.lower[i], space.upper[i] = lo, hi
        space.x0[i] = min(max(space.x0[i], lo), hi)
        resolved[canonical] = (float(lo), float(hi))
    return resolved


def optimize(config: OptimizeConfig, progress=True) -> dict:
    import cma
    from tqdm import tqdm

    if config.generations < 1:
        raise UserError("--generations must be at least 1")
    if config.popsize is not None and config.popsize < 4:
        raise UserError("--popsize must be at least 4")
    if config.workers < 1:
        raise UserError("--workers must be at least 1")
    if not (0 < config.speed < 3):
        raise UserError(f"--speed {config.speed} m/s is outside (0, 3)")
    settings = config.settings
    settings.target_speed = config.speed
    settings.duration_s = config.duration_s
    settings.n_initial_states = config.n_initial_states
    text, topo, kernel, space = _load_start(config)
    free = space.std > 0
    # a held parameter (std 0) sits at z = 0 (CMA's fixed_variables); cma wants lower < upper even there
    z_lower = np.where(free, (space.lower - space.x0) / np.where(free, space.std, 1.0), -1.0)
    z_upper = np.where(free, (space.upper - space.x0) / np.where(free, space.std, 1.0), 1.0)

    legacy = ckpt.legacy_path(config.checkpoint_path)
    if legacy.exists():
        raise UserError(f"{legacy} is an optimizer checkpoint in the old pickle format, which is never loaded "
                        "(unpickling a file can run arbitrary code)",
                        hint=f"delete it and start over; the best parameters so far are in {config.out}",
                        exit_code=1)
    if not config.resume and config.checkpoint_path.exists():
        raise UserError(f"{config.checkpoint_path} exists from an earlier run",
                        hint="add --resume to continue it, or delete it to start over")
    options = {"bounds": [z_lower.tolist(), z_upper.tolist()], "seed": config.seed, "verbose": -9,
               "fixed_variables": {int(i): 0.0 for i in np.flatnonzero(~free)} or None}
    if config.popsize:
        options["popsize"] = config.popsize
    es = cma.CMAEvolutionStrategy(np.zeros(len(space.names)), config.sigma, options)
    state = {"format": CHECKPOINT_FORMAT, "es": es, "generation": 0, "best_x": space.x0.copy(),
             "best": None, "history": [], "wall_s": 0.0, "space_names": space.names,
             "space_x0": space.x0, "space_std": space.std, "config": _config_dict(config), "asks": [], "told": []}
    if config.resume:
        state = _read_checkpoint(config, space, state)
    backend = make_backend(config.backend, text, str(config.topology), settings, space.names, config.workers,
                           config.ray_address)

    def to_x(z):
        return np.clip(space.x0 + space.std * np.asarray(z), space.lower, space.upper)

    interrupted = False
    previous_handler = signal.getsignal(signal.SIGTERM)

    def on_term(signum, frame):  # a `kill` saves like Ctrl-C does
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_term)
    bar = tqdm(total=config.generations, initial=state["generation"], disable=not progress, unit="gen",
               dynamic_ncols=True)
    try:
        while state["generation"] < config.generations:
            t0 = time.perf_counter()
            zs = es.ask()
            xs = [to_x(z) for z in zs]
            results = backend.map(xs, state["generation"])
            costs = [r["cost"] for r in results]
            es.tell(zs, costs)
            state["asks"].append(np.array(zs, dtype=np.float64))
            state["told"].append(np.array(costs, dtype=np.float64))
            wall = time.perf_counter() - t0
            state["wall_s"] += wall
            state["generation"] += 1
            k = int(np.argmin(costs))
            if state["best"] is None or costs[k] < state["best"]["cost"]:
                state["best"] = results[k]
                state["best_x"] = xs[k]
            sim = sum(r["sim_time"] for r in results)
            row = {"generation": state["generation"], "best": float(costs[k]), "median": float(np.median(costs)),
                   "best_so_far": float(state["best"]["cost"]), "speed_of_best": results[k]["speed"],
                   "survivors": int(sum(r["survived"] == r["episodes"] for r in results)),
                   "perturbed_survived": int(sum(r["survived_perturbed"] for r in results)),
                   "perturbed_episodes": int(sum(r["episodes"] - r["n_plain"] for r in results)),
                   "sigma": float(es.sigma), "sim_per_wall": sim / wall, "wall_s": wall}
            state["history"].append(row)
            _write_log(config.log_path, state["history"])
            _write_checkpoint(config, state)
            _write_result(config, topo, kernel, space, state, validated=None)
            bar.set_postfix(best=f"{row['best']:.2f}", median=f"{row['median']:.2f}",
                            speed=f"{row['speed_of_best']:.2f}", survive=f"{row['survivors']}/{len(costs)}",
                            sim_x=f"{row['sim_per_wall']:.0f}")
            bar.update(1)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
        signal.signal(signal.SIGTERM, previous_handler)
        backend.close()
    if interrupted:
        _write_checkpoint(config, state)
        _write_result(config, topo, kernel, space, state, validated=None)
        raise KeyboardInterrupt
    validated = _validate(config, text, space, state, es)
    _write_result(config, topo, kernel, space, state, validated=validated)
    return {"state": state, "validated": validated, "out": config.out}


def _validate(config: OptimizeConfig, text: str, space: SearchSpace, state: dict, es) -> dict:
    """Re-test the best-so-far and the CMA mean on `validate_s`-long episodes; keep the better one."""
    settings = dataclasses.replace(config.settings, duration_s=config.validate_s)
    evaluator = Evaluator(text, str(config.topology), settings, space.names)
    mean = es.mean if len(es.mean) == len(space.x0) else es.gp.pheno(es.mean)  # held parameters put back
    candidates = {"best_sample": state["best_x"],
                  "cma_mean": np.clip(space.x0 + space.std * np.asarray(mean), space.lower, space.upper)}
    scored = dict(zip(candidates, evaluator.evaluate_many(list(candidates.values())), strict=True))
    choice = min(scored, key=lambda n: scored[n]["cost"])
    state["best_x"] = candidates[choice]
    state["validated"] = {"choice": choice, **{n: r for n, r in scored.items()}}
    return state["validated"]


def _config_dict(config: OptimizeConfig) -> dict:
    out = asdict(config)
    out.pop("settings")
    return out


def _write_checkpoint(config: OptimizeConfig, state: dict) -> None:
    ckpt.write(config.checkpoint_path, state)


def _read_checkpoint(config: OptimizeConfig, space: SearchSpace, fresh: dict) -> dict:
    """The run state of the checkpoint beside --out, its CMA-ES replayed into `fresh["es"]` (see checkpoint.py)."""
    path = config.checkpoint_path
    if not path.exists():
        raise UserError(f"--resume: no checkpoint at {path}", hint="run once without --resume", exit_code=1)
    meta, arrays = ckpt.read(path)
    if meta["space_names"] != space.names:
        raise UserError(f"{path} belongs to another topology or search space", exit_code=1)
    stored_limits = {k: tuple(v) for k, v in (meta["config"].get("limits") or {}).items()}
    if stored_limits != config.limits:
        raise UserError(f"{path} was written with --limit {_limits_text(stored_limits)}, not "
                        f"{_limits_text(config.limits)}", hint="resume with the options of the first run", exit_code=2)
    if not (np.allclose(arrays["space_x0"], space.x0) and np.allclose(arrays["space_std"], space.std)):
        raise UserError(f"{path} started from other initial values", hint="resume with the same --init", exit_code=1)
    for key in ("seed", "sigma", "popsize"):
        if meta["config"].get(key) != getattr(config, key):
            raise UserError(f"{path} was written with {key} {meta['config'].get(key)!r}, not {getattr(config, key)!r}",
                            hint="resume with the options of the first run", exit_code=2)
    es = fresh["es"]
    ckpt.replay(path, es, arrays["asks"], arrays["costs"])
    return {**fresh, "generation": meta["generation"], "best_x": arrays["best_x"], "best": meta["best"],
            "history": meta["history"], "wall_s": meta["wall_s"], "space_x0": arrays["space_x0"],
            "space_std": arrays["space_std"], "asks": list(arrays["asks"]), "told": list(arrays["costs"])}


def _limits_text(limits: dict[str, tuple[float, float]]) -> str:
    return " ".join(f"{k}={lo:g}:{hi:g}" for k, (lo, hi) in limits.items()) or "(none)"


def _write_log(path: Path, history: list[dict]) -> None:
    keys = list(history[0])
    lines = [",".join(keys)] + [",".join(f"{row[k]:.6g}" if isinstance(row[k], float) else str(row[k])
                                         for k in keys) for row in history]
    write_text_atomic(path, "\n".join(lines) + "\n")


def _write_result(config, topo, kernel, space: SearchSpace, state: dict, validated) -> None:
    import reflexdsl

    best = state["best"] or {}
    if space.knots:
        _write_family_result(config, topo, space, state, validated, best)
        return
    params, offsets, height = space.split(state["best_x"])
    extra = {
        "speed": config.speed,
        "init_offsets": {c: offsets[c] for c in space.offset_coordinates},
        PELVIS_HEIGHT: height,
        "optimization": _optimization_record(config, state, validated, best, limits=True),
    }
    reflexdsl.write_params(config.out, topo, values=dict(zip(kernel.param_names, params, strict=True)), extra=extra)


def _optimization_record(config, state: dict, validated, best: dict, limits: bool = False) -> dict:
    """The run as the output's `extra.optimization` records it (`limits`: with the --limit ranges, which a family
    run has none of)."""
    record = {
        "method": "CMA-ES (cma library)", "generations": state["generation"],
        "popsize": int(state["es"].popsize), "sigma0": config.sigma, "seed": config.seed,
        "episode_s": config.duration_s, "initial_states": config.n_initial_states,
        "episode_settings": config.settings.as_dict(),
        "wall_time_s": round(state["wall_s"], 1), "best_cost": best.get("cost"),
        "cost_terms": best.get("terms"), "objective_weights": config.settings.weights.as_dict(),
        "start": config.init_params or "topology literals", "backend": config.backend,
    }
    if limits:
        record["limits"] = {k: list(v) for k, v in config.limits.items()}
    return {**record, "workers": config.workers, "validated": validated}


def _write_family_result(config, topo, space: SearchSpace, state: dict, validated, best: dict) -> None:
    from reflexdsl.lang.tools.paramfile import write_family

    family = config.settings.family
    write_family(config.out, topo, space.family(state["best_x"]).knots,
                 {"optimization": _optimization_record(config, state, validated, best)},
                 transition_rate=family.transition_rate, deceleration_rate=family.deceleration_rate)
