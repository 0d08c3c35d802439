"""Time MyoAssist's own reflex controller from a checkout of it: the peer that `reflexdsl bench body --peer` runs.

    PEER_PYTHON tools/myoassist_reflex.py --peer /tmp/myoassist [--seconds 10] [--repeats 3] [--ours-mjcf FILE]
                                          [--wall] [--out result.json]

MyoAssist (github.com/neumovelab/myoassist, Apache-2.0, not on PyPI) ships a Song & Geyer 2015 reflex controller,
`ctrl_optim/ctrl/reflex/reflex_ctrl.py` behind `reflex_interface.myoLeg_reflex`. This script imports that class
from the checkout given (`--peer`) at run time, under a python that has the checkout's requirements (docs/
PERFORMANCE.md, "Our walker against MyoAssist's reflex controller", says which); nothing of MyoAssist is copied
into this repository, and nothing of reflexdsl is imported here.

Runs, each for `--seconds` simulated seconds per round, best of `--repeats` rounds:

- **its model**, as `ctrl_optim/run_ctrl.py` runs it by default: the parameter file
  `results/optim_results/tutorial_example/*_BestLast.txt` with the configuration of the .bat file beside it (the 2D
  22-muscle tutorial model `models/22muscle_2D/myoLeg22_2D_TUTORIAL.xml`, `walk_left` start, no neural delays, exo
  on with its 4-parameter spline, 100 N·m), one `run_reflex_step_Cost()` per 10 ms control step (= 10 physics
  steps of 1 ms: `delayed=False` gives frame_skip 10);
- **our MJCF** (with `--ours-mjcf`, reflexdsl's myolegs22 body, built from the same assist-sim export family): the
  same controller and the file's 77 reflex and start-pose values, exo off (the model has no exo actuators). The
  interface looks up four foot sites, a pelvis site and target and a `terrain` geom by name that our export lacks;
  a copy of the MJCF in a temporary folder gets them (sites, and a box that collides with nothing, at z = -10),
  so the physics is that of our model.

Each round steps `seconds / 0.01` control steps and resets on a fall (the interface's own rule: pelvis below
0.65 m or pitched beyond 60 degrees), untimed. Before the rounds one untimed pass records the state at the start
of every control step and the controls the step set; `raw` replays them with `mj_step(nstep=frame_skip)` (the
restore timed alone and subtracted): the physics alone. The first episode of that pass, from the shipped start,
is the walk: how far the pelvis went and for how long before it fell (or the pass ended).

Process CPU time by default (`--wall` for the wall clock). The result is one JSON document, to `--out` or to
standard output's last line (myosuite prints a banner before it).
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

INTERFACE = os.path.join("ctrl_optim", "ctrl", "reflex", "reflex_interface.py")
SHIPPED_RESULTS = os.path.join("ctrl_optim", "results", "optim_results", "tutorial_example")
REFLEX_AND_POSE = 77  # a 2D parameter vector: 51 reflex values + 26 start-pose values, then the exo's


class PeerError(RuntimeError):
    """What went wrong, in one line, for the bench to show."""


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--peer", required=True, help="a MyoAssist checkout (git clone of neumovelab/myoassist)")
    p.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per round (default 10)")
    p.add_argument("--repeats", type=int, default=3, help="rounds; the best is kept (default 3)")
    p.add_argument("--ours-mjcf", default=None, help="also run on this MJCF (reflexdsl's body), exo off")
    p.add_argument("--unwrapped", action="store_true",
                   help="step myosuite's env itself, not through gymnasium's wrappers (whose attribute forwarding "
                        "warns on every access in the gymnasium 0.29 MyoAssist pins): how much of its time that is")
    p.add_argument("--wall", action="store_true", help="time with the wall clock instead of process CPU time")
    p.add_argument("--out", default=None, help="write the JSON here (default: standard output's last line)")
    args = p.parse_args(argv)
    try:
        result = run(args)
    except PeerError as exc:
        print(f"myoassist_reflex: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001  (MyoAssist failing inside: one line, where, for the bench to show)
        import traceback

        where = traceback.extract_tb(exc.__traceback__)[-1]
        print(f"myoassist_reflex: MyoAssist's run failed: {type(exc).__name__}: {exc} (at {where.filename}:"
              f"{where.lineno}; MYOASSIST_TRACEBACK=1 for the whole traceback)", file=sys.stderr)
        if os.environ.get("MYOASSIST_TRACEBACK"):
            traceback.print_exc()
        return 1
    text = json.dumps(result, indent=2)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(text + "\n")
    else:
        print(json.dumps(result))
    return 0


def run(args) -> dict:
    peer = os.path.abspath(args.peer)
    if not os.path.isfile(os.path.join(peer, INTERFACE)):
        raise PeerError(f"{peer} is not a MyoAssist checkout: it has no {INTERFACE}")
    if args.seconds <= 0 or args.repeats < 1:
        raise PeerError("--seconds must be positive and --repeats at least 1")
    # run_ctrl.py's own path setup: the checkout (ctrl_optim.*, myosuite) and ctrl_optim/ (optim.*)
    sys.path[:0] = [peer, os.path.join(peer, "ctrl_optim")]
    try:
        import numpy as np  # noqa: F401
        from ctrl_optim.ctrl.reflex.reflex_interface import myoLeg_reflex
        from ctrl_optim.optim.optim_utils.config_parser import parse_bat_config
    except Exception as exc:  # a missing requirement of the checkout: say which
        raise PeerError(f"cannot import MyoAssist's reflex controller from {peer}: {type(exc).__name__}: {exc} "
                        f"(run with a python that has its requirements)") from None
    params_path, bat_path = _shipped_files(peer)
    params = _load_params(params_path)
    config = parse_bat_config(bat_path)
    clock = time.perf_counter if args.wall else time.process_time
    runs = []

    def its_model():
        return myoLeg_reflex(
            sim_time=max(20, int(args.seconds) + 1), control_params=params, mode=config["mode"],
            init_pose=config["init_pose"], slope_deg=config["slope_deg"], delayed=config["delayed"],
            exo_bool=config["exo_bool"], fixed_exo=config["fixed_exo"], n_points=config["n_points"],
            use_4param_spline=config["use_4param_spline"], max_torque=config["max_torque"], model=config["model"])

    runs.append(_measure("its model", _quiet(its_model, args.unwrapped), args.seconds, args.repeats, clock, dict(
        model_file=_model_file(peer, config), params_file=os.path.relpath(params_path, peer),
        config_file=os.path.relpath(bat_path, peer), exo=bool(config["exo_bool"]), delayed=bool(config["delayed"]))))
    if args.ours_mjcf:
        if not os.path.isfile(args.ours_mjcf):
            raise PeerError(f"{args.ours_mjcf}: no such MJCF")
        with tempfile.TemporaryDirectory(prefix="myoassist_ours_") as folder:
            def our_model():
                return myoLeg_reflex(
                    sim_time=max(20, int(args.seconds) + 1), control_params=params[:REFLEX_AND_POSE],
                    mode=config["mode"], init_pose=config["init_pose"], slope_deg=0, delayed=config["delayed"],
                    exo_bool=False, model="custom", model_path=_adapt(args.ours_mjcf, folder))

            try:
                env = _quiet(our_model, args.unwrapped)
            except Exception as exc:  # noqa: BLE001  (a model the interface cannot drive: say why, run the rest)
                runs.append({"name": "our MJCF", "model_file": os.path.abspath(args.ours_mjcf),
                             "skipped": "MyoAssist's interface cannot drive it (it looks up its own names: keyframe "
                                        f"{config['init_pose']}, actuators such as glutmax_r, bodies talus_r, torso, "
                                        f"head, sensors r_foot ...): {type(exc).__name__}: {exc}"[:400]})
            else:
                runs.append(_measure("our MJCF", env, args.seconds, args.repeats, clock, dict(
                    model_file=os.path.abspath(args.ours_mjcf), params_file=os.path.relpath(params_path, peer)
                    + f" (its first {REFLEX_AND_POSE} values)", config_file=os.path.relpath(bat_path, peer),
                    exo=False, delayed=bool(config["delayed"]))))
    return {"peer": peer, "commit": _commit(peer), "python": sys.executable, "versions": _versions(),
            "clock": "wall-clock" if args.wall else "process CPU", "seconds": args.seconds, "repeats": args.repeats,
            "unwrapped": args.unwrapped,
            "runs": runs}


# ---------------------------------------------------------------------------------------------- what it runs
def _shipped_files(peer: str) -> tuple[str, str]:
    folder = os.path.join(peer, SHIPPED_RESULTS)
    params = sorted(glob.glob(os.path.join(folder, "*_BestLast.txt")))
    configs = sorted(glob.glob(os.path.join(folder, "*.bat")) + glob.glob(os.path.join(folder, "*.sh")))
    if not params or not configs:
        raise PeerError(f"{folder}: no shipped *_BestLast.txt and .bat/.sh beside it (run_ctrl.py's default)")
    return params[0], configs[0]


def _load_params(path: str):
    import numpy as np

    try:
        values = np.loadtxt(path)
    except ValueError as exc:
        raise PeerError(f"{path}: not a parameter vector ({exc})") from None
    if values.ndim != 1 or len(values) < REFLEX_AND_POSE:
        raise PeerError(f"{path}: {values.size} values, a 2D controller needs at least {REFLEX_AND_POSE}")
    return values


def _model_file(peer: str, config: dict) -> str:
    from ctrl_optim.optim.optim_utils.resolve_path import resolve_model_path

    return os.path.relpath(resolve_model_path(config["model"], config["mode"], None), peer)


def _adapt(mjcf: str, folder: str) -> str:
    """A copy of `mjcf` with what MyoAssist's interface and its myosuite env look up by name: the four foot-bottom
    sites (`adjust_model_height`), a `pelvis` site and a `pelvis_target` (myoLegStandRandom's reach target), and a
    `terrain` geom (hidden at reset) that collides with nothing. Mesh files are made absolute."""
    import mujoco

    spec = mujoco.MjSpec.from_file(mjcf)
    base = os.path.join(os.path.dirname(os.path.abspath(mjcf)), spec.meshdir or "")
    for mesh in spec.meshes:
        if mesh.file and not os.path.isabs(mesh.file):
            mesh.file = os.path.normpath(os.path.join(base, mesh.file))
    spec.meshdir = ""
    # the sites' positions in the calcaneus frame, as in MyoAssist's 2D models (the same OpenSim frames)
    for side, sign in (("r", -1.0), ("l", 1.0)):
        calcn = spec.body(f"calcn_{side}")
        if calcn is None:
            raise PeerError(f"{mjcf}: no body calcn_{side} to put the foot sites on")
        calcn.add_site(name=f"{side}_heel_btm", pos=[0.01, -0.008, sign * 0.01], size=[0.01, 0, 0])
        calcn.add_site(name=f"{side}_toe_btm", pos=[0.17, -0.003, sign * 0.01], size=[0.01, 0, 0])
    pelvis = spec.body("pelvis")
    if pelvis is None:
        raise PeerError(f"{mjcf}: no body pelvis to put the pelvis site on")
    pelvis.add_site(name="pelvis", size=[0.02, 0, 0])
    spec.worldbody.add_site(name="pelvis_target", size=[0.02, 0, 0], pos=[0, 0, 0.92])
    spec.worldbody.add_geom(name="terrain", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.1, 0.1, 0.1], pos=[0, 0, -10],
                            contype=0, conaffinity=0)
    spec.compile()
    path = os.path.join(folder, "ours_for_myoassist.xml")
    with open(path, "w", encoding="utf-8") as f:
        f.write(spec.to_xml())
    return path


# ---------------------------------------------------------------------------------------------- timing
def _quiet(make, unwrapped: bool = False):
    """make(), its prints (the interface prints on a parameter-count mismatch) kept off standard output; with
    `unwrapped`, the interface then steps the myosuite env without gymnasium's wrappers around it."""
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        env = make()
    if unwrapped:
        env.env = env.env.unwrapped
    return env


def _measure(name: str, env, seconds: float, repeats: int, clock, about: dict) -> dict:
    import mujoco

    sim = env.env.unwrapped.sim
    m, d = sim.model.ptr, sim.data.ptr
    control_dt, frame_skip = float(env.dt), int(env.frame_skip)
    n_steps = max(1, int(round(seconds / control_dt)))
    states, controls, walk, contacts = _record(env, m, d, n_steps)
    best_loop = best_raw = None
    for _ in range(repeats):
        elapsed, falls = _loop(env, n_steps, clock)
        if best_loop is None or elapsed < best_loop[0]:
            best_loop = (elapsed, falls)
        raw = _replay(m, states, controls, frame_skip, clock)
        best_raw = raw if best_raw is None else min(best_raw, raw)
    elapsed, falls = best_loop
    return {"name": name, **about, "control_dt_ms": control_dt * 1e3, "timestep_ms": float(m.opt.timestep) * 1e3,
            "frame_skip": frame_skip, "control_steps": n_steps, "seconds": elapsed, "falls": falls,
            "mean_contacts": contacts, "raw_seconds": best_raw, "walk": walk,
            "warmstart": not m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_WARMSTART)}


def _pelvis_x(env) -> float:
    return float(env.env.unwrapped.sim.data.body("pelvis").xpos[0])


def _record(env, m, d, n_steps: int):
    """Untimed: the integration state at the start of each control step and the controls it set; the first
    episode's walk; the mean contact count."""
    import mujoco
    import numpy as np

    spec, ctrl_spec = mujoco.mjtState.mjSTATE_INTEGRATION, mujoco.mjtState.mjSTATE_CTRL
    states = np.zeros((n_steps, mujoco.mj_stateSize(m, spec)))
    controls = np.zeros((n_steps, mujoco.mj_stateSize(m, ctrl_spec)))
    env.reset()
    x0, t0, walk, contacts = _pelvis_x(env), float(d.time), None, 0
    for k in range(n_steps):
        mujoco.mj_getState(m, d, states[k], spec)
        _, _, done = env.run_reflex_step_Cost()
        mujoco.mj_getState(m, d, controls[k], ctrl_spec)
        contacts += d.ncon
        if (done or k == n_steps - 1) and walk is None:
            walk = {"seconds": float(d.time) - t0, "distance_m": _pelvis_x(env) - x0, "fell": bool(done)}
        if done:
            env.reset()
    return states, controls, walk, contacts / n_steps


def _loop(env, n_steps: int, clock) -> tuple[float, int]:
    env.reset()
    step = env.run_reflex_step_Cost
    elapsed, done_steps, falls = 0.0, 0, 0
    while done_steps < n_steps:
        ended = False
        t0 = clock()
        while not ended and done_steps < n_steps:
            ended = step()[2]
            done_steps += 1
        elapsed += clock() - t0
        if ended:
            falls += 1
            env.reset()
    return elapsed, falls


def _replay(m, states, controls, frame_skip: int, clock) -> float:
    import mujoco

    d = mujoco.MjData(m)
    spec, ctrl_spec = mujoco.mjtState.mjSTATE_INTEGRATION, mujoco.mjtState.mjSTATE_CTRL
    t0 = clock()
    for s, c in zip(states, controls, strict=True):
        mujoco.mj_setState(m, d, s, spec)
        mujoco.mj_setState(m, d, c, ctrl_spec)
    restore = clock() - t0
    t0 = clock()
    for s, c in zip(states, controls, strict=True):
        mujoco.mj_setState(m, d, s, spec)
        mujoco.mj_setState(m, d, c, ctrl_spec)
        mujoco.mj_step(m, d, nstep=frame_skip)
    return clock() - t0 - restore


# ---------------------------------------------------------------------------------------------- provenance
def _commit(peer: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", peer, "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return (out.stdout.strip() or None) if out.returncode == 0 else None


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    found = {"python": platform.python_version()}
    for name in ("numpy", "mujoco", "scipy", "gymnasium", "dm_control"):
        try:
            found[name] = version(name)
        except PackageNotFoundError:
            pass
    return found


if __name__ == "__main__":
    sys.exit(main())
