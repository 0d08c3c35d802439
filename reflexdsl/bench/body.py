"""Our walker on a body against raw MuJoCo stepping of its MJCF and, given a MyoAssist checkout, against MyoAssist's
own reflex controller (Song & Geyer 2015; neumovelab/myoassist) on its model and on ours, in one run.

Ours, in this process, each loop `seconds` simulated seconds of 5 ms control steps (5 physics steps of 1 ms):

- raw:     `mj_step(nstep=substeps)` of the body's MJCF, replayed from the states our walker visits (the restore
           timed alone and subtracted), controls held over the step;
- walker:  `Walker.control_step()`: gait phases, reflex kernel, physics, health check, sensors;
- env:     the Gymnasium env in reflex mode, the body's shipped topology and parameter file (the topology's literal
           values where there is none yet, or a file given): the walker loop plus observation and reward every
           env step.

The peer, in a subprocess (tools/myoassist_reflex.py under the peer's python, which imports the checkout at run
time), each run `seconds` simulated seconds of its 10 ms control steps (10 physics steps of 1 ms): its reflex
controller on its own 2D tutorial model with the shipped parameters (as its run_ctrl.py does), on our body's MJCF,
and raw `mj_step` of each replayed the same way.

Every loop resets on a fall, untimed; rates are control steps per second of process CPU time, best of `repeats`
rounds. The control steps differ (5 ms against 10 ms), so each row also gives simulated seconds per second.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from . import env as bench_env
from .env import _env_loop, _raw_loop, _walker_loop
from .machine import describe_machine

GOAL = 20.0  # our env's control steps/s over MyoAssist's (issue 25)
INTERFACE = Path("ctrl_optim") / "ctrl" / "reflex" / "reflex_interface.py"  # what makes a folder a MyoAssist checkout
DRIVER = Path(__file__).resolve().parents[2] / "tools" / "myoassist_reflex.py"
ENV_PEER = "REFLEXDSL_MYOASSIST"  # a checkout, for the tests and the docs' commands
ENV_PYTHON = "REFLEXDSL_MYOASSIST_PYTHON"  # the python that has the checkout's requirements
PEER_HINT = (f"add MyoAssist's reflex controller with --peer PATH: a clone of github.com/neumovelab/myoassist and a "
             f"python with its requirements (PATH/.venv/bin/python, or --peer-python / ${ENV_PYTHON}); "
             f"docs/PERFORMANCE.md says how")

RAW = "raw mj_step, our MJCF (replayed)"
WALKER = "our walker loop (reflex)"
OURS = "our env, reflex mode"
PEER_ITS = "MyoAssist reflex, its model"
PEER_RAW_ITS = "raw mj_step, its model (replayed)"
PEER_OURS = "MyoAssist reflex, our MJCF"
PEER_RAW_OURS = "raw mj_step, our MJCF at 10 ms (replayed)"


class PeerError(RuntimeError):
    """The peer could not be run (the message says why); a bad checkout path is refused before, by the command."""


@dataclass
class Walk:
    """The first episode from the shipped start: how far the pelvis went, for how long, and whether it fell."""

    seconds: float
    distance_m: float
    fell: bool
    speed: float = 0.0  # m/s over that episode

    def __post_init__(self) -> None:
        self.speed = self.distance_m / self.seconds if self.seconds > 0 else 0.0


@dataclass
class Row:
    name: str
    side: str  # "ours" or "MyoAssist"
    model: str  # the MJCF stepped
    control_dt_ms: float
    substeps: int  # physics steps per control step
    control_steps: int
    seconds: float
    rate: float = 0.0  # control steps per second
    realtime: float = 0.0  # simulated seconds per second
    physics_rate: float = 0.0  # physics steps per second
    falls: int | None = None
    mean_contacts: float | None = None
    walk: Walk | None = None
    # microseconds per control step beyond raw mj_step of the same model at the same control step (the controller,
    # sensors, env and bookkeeping: everything but the physics); None for the raw rows
    other_us: float | None = None

    def __post_init__(self) -> None:
        self.rate = self.control_steps / self.seconds if self.seconds > 0 else math.nan
        self.realtime = self.rate * self.control_dt_ms / 1e3
        self.physics_rate = self.rate * self.substeps


@dataclass
class Comparison:
    """`ours` over `theirs` by `unit` (a Row field): the value, and the goal it is held to (None: none)."""

    name: str
    ours: str
    theirs: str
    unit: str  # "rate", "realtime", "physics_rate" (ours over theirs) or "other_us" (theirs over ours: less is faster)
    value: float
    goal: float | None = None

    @property
    def met(self) -> bool | None:
        return None if self.goal is None else self.value >= self.goal


@dataclass
class Peer:
    checkout: str
    commit: str | None
    python: str
    versions: dict
    runs: list[dict]  # the driver's runs as it wrote them (files, configuration, walk)
    unwrapped: bool = False  # stepped myosuite's env without gymnasium's wrappers (--peer-unwrapped)


@dataclass
class BodyBench:
    body: str
    topology: str
    params: str | None  # None: the topology's literal values
    params_note: str  # where the values came from, in words
    clock: str
    seconds: float  # simulated seconds per loop and round
    repeats: int
    machine: dict
    rows: list[Row]
    ratios: list[Comparison]
    peer: Peer | None = None
    peer_hint: str | None = None  # how to add the peer, when it was not given
    load: dict = field(default_factory=dict)  # load average at the start and the end


def peer_problem(path: str) -> tuple[str, int] | None:
    """(message, exit code) when `path` is not a MyoAssist checkout: 1 for no such folder, 2 for another one."""
    folder = Path(path)
    if not folder.exists():
        return f"{path}: no such folder (a clone of github.com/neumovelab/myoassist)", 1
    if not (folder / INTERFACE).is_file():
        return f"{path} is not a MyoAssist checkout: it has no {INTERFACE.as_posix()}", 2
    return None


def peer_python(checkout: str, given: str | None = None) -> str:
    """The python to run the peer with: `given`, else $REFLEXDSL_MYOASSIST_PYTHON, else the checkout's .venv, else
    this one."""
    if given:
        return given
    if os.environ.get(ENV_PYTHON):
        return os.environ[ENV_PYTHON]
    own = Path(checkout) / ".venv" / "bin" / "python"
    return str(own) if own.exists() else sys.executable


def measure_body(body: str, seconds: float = 10.0, repeats: int = 3, peer: str | None = None,
                 python: str | None = None, wall: bool = False, peer_timeout: float | None = None,
                 unwrapped: bool = False, params: str | None = None) -> BodyBench:
    """Ours (raw, walker, env) on `body` and, with `peer` (a checkout), MyoAssist's controller in a subprocess
    (with `unwrapped`, stepping myosuite's env without gymnasium's wrappers). ValueError for a body the env
    refuses; PeerError when the peer's run fails."""
    import mujoco
    import numpy as np

    from reflexdsl.bodyfile import load_body_description
    from reflexdsl.envs import make
    from reflexdsl.resources import TOPOLOGIES

    desc = load_body_description(body)
    if desc.defaults is None:
        raise ValueError(f"body {desc.name} ships no topology to walk it with")
    topology = TOPOLOGIES / desc.defaults.topology
    params, params_note = shipped_params(desc, params)
    clock = time.perf_counter if wall else time.process_time
    load = {"start": _load_average()}
    env = make("reflex", topology=topology, params=params, body=body, duration_s=bench_env.MAX_DURATION_S)
    try:
        walker = env.walker
        dt = walker.control_dt
        n_steps = max(10, int(round(seconds / dt)))
        states, spec, walk, falls = _record(env, n_steps)
        best = {}  # loop name -> its best round (a LoopRow of bench env)
        for _ in range(repeats):
            for row in (_raw_loop(walker, states, spec, clock), _walker_loop(env, n_steps, clock),
                        _env_loop(env, n_steps, np.zeros(0), OURS, clock)):
                if row.name not in best or row.rate > best[row.name].rate:
                    best[row.name] = row
        mjcf = str(walker.h.mjcf_path)
        names = {bench_env.RAW: RAW, bench_env.WALKER: WALKER, OURS: OURS}
        rows = [Row(names[name], "ours", mjcf, dt * 1e3, walker.substeps, loop.control_steps, loop.seconds,
                    falls=falls, mean_contacts=loop.mean_contacts, walk=walk if names[name] == OURS else None)
                for name, loop in best.items()]
    finally:
        env.close()
    result = BodyBench(body=desc.name, topology=str(topology), params=str(params) if params else None,
                       params_note=params_note,
                       clock="wall-clock" if wall else "process CPU", seconds=seconds, repeats=repeats,
                       machine={**describe_machine(), "mujoco": mujoco.__version__}, rows=rows, ratios=[], load=load)
    if peer is None:
        result.peer_hint = PEER_HINT
    else:
        result.peer = run_peer(peer, python, seconds, repeats, mjcf, wall, peer_timeout, unwrapped)
        result.rows += peer_rows(result.peer)
    set_other_time(result.rows)
    result.ratios = comparisons(result.rows)
    load["end"] = _load_average()
    return result


def shipped_params(desc, given: str | None = None):
    """(parameter file or None, how the values were chosen): `given`, else the body's shipped file if it exists,
    else the topology's literal values."""
    from reflexdsl.resources import TOPOLOGIES

    if given is not None:
        return Path(given), "given"
    if not desc.defaults.params:
        return None, "the topology's values (the body ships no parameter file)"
    path = TOPOLOGIES / desc.defaults.params
    if not path.exists():
        return None, f"the topology's values (its parameter file {desc.defaults.params} does not exist yet)"
    return path, "the body's shipped file"


def _record(env, n_steps: int):
    """The states at the start of `n_steps` control steps (bench env's record_states: resetting on a fall, as the
    timed loops do), the first episode's walk and the falls on the way (the timed loops, deterministic, fall where
    this pass does)."""
    walker = env.walker
    pelvis = walker.h.body["pelvis"]
    env.reset(seed=0)  # the start record_states resets to: where the walk's distance counts from
    x0 = float(walker.data.xpos[pelvis, 0])
    seen = {"walk": None, "falls": 0}

    def watch(alive: bool, last: bool) -> None:
        if seen["walk"] is None and (not alive or last):
            seen["walk"] = Walk(walker.time, float(walker.data.xpos[pelvis, 0]) - x0, not alive)
        seen["falls"] += not alive

    states, spec = bench_env.record_states(env, n_steps, watch)
    return states, spec, seen["walk"], seen["falls"]


# ---------------------------------------------------------------------------------------------- the peer
def run_peer(checkout: str, python: str | None, seconds: float, repeats: int, ours_mjcf: str | None,
             wall: bool = False, timeout: float | None = None, unwrapped: bool = False) -> Peer:
    """Run tools/myoassist_reflex.py on `checkout` under the peer's python; its JSON as a Peer. PeerError when the
    driver is missing, times out or fails (with the end of what it printed)."""
    if not DRIVER.is_file():
        raise PeerError(f"the driver {DRIVER} is missing: run from a reflexdsl checkout (tools/ is not installed)")
    python = peer_python(checkout, python)
    timeout = timeout if timeout is not None else 120.0 + 10.0 * seconds * repeats
    with tempfile.TemporaryDirectory(prefix="reflexdsl_peer_") as folder:
        out = Path(folder) / "peer.json"
        argv = [python, str(DRIVER), "--peer", str(checkout), "--seconds", repr(float(seconds)),
                "--repeats", str(repeats), "--out", str(out)]
        if ours_mjcf:
            argv += ["--ours-mjcf", ours_mjcf]
        if wall:
            argv.append("--wall")
        if unwrapped:
            argv.append("--unwrapped")
        try:
            done = subprocess.run(argv, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)
        except FileNotFoundError:
            raise PeerError(f"the peer's python {python} does not exist (--peer-python / ${ENV_PYTHON})") from None
        except subprocess.TimeoutExpired:
            raise PeerError(f"MyoAssist's run did not finish in {timeout:.0f} s") from None
        if done.returncode != 0 or not out.is_file():
            lines = [line for line in (done.stderr or done.stdout).strip().splitlines() if "myoassist_reflex:" in line]
            tail = "\n".join(lines[-3:] or (done.stderr or done.stdout).strip().splitlines()[-3:])
            raise PeerError(f"MyoAssist's run failed (exit {done.returncode}, python {python}):\n{tail}")
        report = json.loads(out.read_text(encoding="utf-8"))
    return Peer(report["peer"], report.get("commit"), report["python"], report["versions"], report["runs"],
                bool(report.get("unwrapped")))


def peer_rows(peer: Peer) -> list[Row]:
    """Two rows per driver run: its controller loop and raw mj_step of the same model."""
    rows = []
    for run in peer.runs:
        if run.get("skipped"):  # the driver could not run it (say, a body whose muscles MyoAssist does not name)
            continue
        ours = run["name"] == "our MJCF"
        walk = Walk(**{k: run["walk"][k] for k in ("seconds", "distance_m", "fell")}) if run.get("walk") else None
        common = dict(side="MyoAssist", model=run["model_file"], control_dt_ms=run["control_dt_ms"],
                      substeps=run["frame_skip"], control_steps=run["control_steps"])
        rows.append(Row(PEER_OURS if ours else PEER_ITS, seconds=run["seconds"], falls=run["falls"],
                        mean_contacts=run["mean_contacts"], walk=walk, **common))
        rows.append(Row(PEER_RAW_OURS if ours else PEER_RAW_ITS, seconds=run["raw_seconds"],
                        mean_contacts=run["mean_contacts"], **common))
    return rows


RAW_OF = {WALKER: RAW, OURS: RAW, PEER_ITS: PEER_RAW_ITS, PEER_OURS: PEER_RAW_OURS}  # loop -> its physics alone


def set_other_time(rows: list[Row]) -> None:
    """Each loop's microseconds per control step beyond its raw row's (same model, same control step)."""
    by_name = {row.name: row for row in rows}
    for name, raw in RAW_OF.items():
        if name in by_name and raw in by_name:
            by_name[name].other_us = 1e6 / by_name[name].rate - 1e6 / by_name[raw].rate


def comparisons(rows: list[Row]) -> list[Comparison]:
    """Our env against each peer row, by control steps/s (held to the goal), by simulated seconds per second and
    by the time besides the physics per control step; the raw physics of the two models by physics steps/s. Only
    pairs whose rows were measured."""
    by_name = {row.name: row for row in rows}
    pairs = [
        ("control steps/s vs MyoAssist on its model", OURS, PEER_ITS, "rate", GOAL),
        ("control steps/s vs MyoAssist on our MJCF", OURS, PEER_OURS, "rate", GOAL),
        ("simulated s/s vs MyoAssist on its model", OURS, PEER_ITS, "realtime", None),
        ("simulated s/s vs MyoAssist on our MJCF", OURS, PEER_OURS, "realtime", None),
        ("time besides physics per control step, MyoAssist on its model / ours", OURS, PEER_ITS, "other_us", None),
        ("time besides physics per control step, MyoAssist on our MJCF / ours", OURS, PEER_OURS, "other_us", None),
        ("physics steps/s, raw mj_step: our MJCF vs its model", RAW, PEER_RAW_ITS, "physics_rate", None),
    ]
    found = []
    for name, ours, theirs, unit, goal in pairs:
        if ours in by_name and theirs in by_name:
            a, b = getattr(by_name[ours], unit), getattr(by_name[theirs], unit)
            if a is None or b is None:  # other_us before set_other_time
                continue
            found.append(Comparison(name, ours, theirs, unit, b / a if unit == "other_us" else a / b, goal))
    return found


def _load_average() -> float | None:
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None
