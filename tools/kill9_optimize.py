"""The fault-tolerance measurement of `reflexdsl optimize` in docs/RELIABILITY.md: kill -9 at random moments, then
`--resume`; the resumed runs' final parameter files compared with an uninterrupted run's (same seed).

    python tools/kill9_optimize.py --trials 5 --seed 1 --work /tmp/kill9_optimize

The tiny run: 8 generations of 4 candidates, one worker, 1.5 s episodes, one initial state, then the 25 s check
of the best candidates. One uninterrupted run gives the reference file and the time line (when the first and the
last checkpoint appeared); each trial starts the run, kills it with SIGKILL after a random delay (even trials:
anywhere in the run; odd trials: inside the generations), then reports the generation the log had reached and the
checkpoint's (the generations lost), whether the parameter file and the checkpoint load or are refused with a
message, leftover temporary files, and whether `--resume` reaches generation 8 with a final file equal to the
reference (every field but the wall time). Three more trials: killed while a temporary file of the first and of
the fourth generation's checkpoint write exists (polled), and killed 0.3 s into the final check. Runs one process at a time. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import random
import shutil
import subprocess
import sys
import time
from pathlib import Path

import reflexdsl
from reflexdsl.errors import UserError
from reflexdsl.optimize import checkpoint as ckpt

REFLEXDSL = str(Path(sys.executable).with_name("reflexdsl"))
ROOT = Path(__file__).resolve().parents[1]
TOPOLOGY = ROOT / "topologies" / "h0918_rs2.reflex"
GENERATIONS = 8
RUN = ["optimize", str(TOPOLOGY), "--speed", "1.2", "--init", str(ROOT / "topologies" / "h0918_rs2.speed1.2.params.json"),
       "--generations", str(GENERATIONS), "--popsize", "4", "--workers", "1", "--episode", "1.5",
       "--initial-states", "1", "--seed", "1", "--no-progress"]


def paths(run: Path) -> tuple[Path, Path, Path]:
    return run / "x.params.json", run / "x.ckpt.npz", run / "x.log.csv"


def logged_generation(log: Path) -> int:
    try:
        lines = log.read_text().strip().splitlines()
    except OSError:
        return 0
    return int(lines[-1].split(",")[0]) if len(lines) > 1 else 0


def comparable(params: Path) -> dict:
    """The parameter file without its wall time (which differs between any two runs)."""
    data = json.loads(params.read_text())
    data["extra"]["optimization"].pop("wall_time_s", None)
    return data


def inspect(run: Path) -> dict:
    out, checkpoint, log = paths(run)
    topo = reflexdsl.loads(TOPOLOGY.read_text(), filename=str(TOPOLOGY))
    result: dict = {"logged_generation": logged_generation(log)}
    for name, path, load in (("params", out, lambda p: reflexdsl.read_params(p, topo)),
                             ("checkpoint", checkpoint, ckpt.read)):
        if not path.exists():
            result[name] = "absent"
            continue
        try:
            loaded = load(path)
            result[name] = "loads"
            if name == "checkpoint":
                result["checkpoint_generation"] = loaded[0]["generation"]
            else:
                result["params_generation"] = loaded.extra["optimization"]["generations"]
                result["params_validated"] = loaded.extra["optimization"].get("validated") is not None
        except UserError as exc:
            result[name] = f"refused: {str(exc)[:200]}"
        except Exception as exc:  # noqa: BLE001 - what the measurement looks for
            result[name] = f"TRACEBACK {type(exc).__name__}: {exc}"[:300]
    result["temporaries"] = sorted(p.name for p in run.glob(".*.tmp"))
    return result


def start(run: Path, resume: bool = False) -> subprocess.Popen:
    return subprocess.Popen([REFLEXDSL, *RUN, "--out", str(paths(run)[0]), *(["--resume"] if resume else [])],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def full_run(run: Path) -> dict:
    """An uninterrupted run, polled for its time line."""
    shutil.rmtree(run, ignore_errors=True)
    run.mkdir(parents=True)
    checkpoint = paths(run)[1]
    child = start(run)
    t0 = time.monotonic()
    first = last = None
    seen = None
    while child.poll() is None:
        try:
            mtime = checkpoint.stat().st_mtime_ns
        except OSError:
            mtime = None
        if mtime is not None and mtime != seen:
            seen, last = mtime, time.monotonic() - t0
            first = last if first is None else first
        time.sleep(0.005)
    child.communicate()
    return {"rc": child.returncode, "run_s": round(time.monotonic() - t0, 2), "first_checkpoint_s": first,
            "last_checkpoint_s": last}


def trial(run: Path, reference: dict, delay: float | None = None, write_after: int | None = None,
          in_check: bool = False) -> dict:
    """Kill after `delay` s; or (write_after) once the log shows that generation, inside the next checkpoint write
    (polled for its temporary file); or (in_check) 0.3 s into the final 25 s check, after the last generation."""
    shutil.rmtree(run, ignore_errors=True)
    run.mkdir(parents=True)
    child = start(run)
    t0 = time.monotonic()
    if delay is not None:
        while time.monotonic() - t0 < delay and child.poll() is None:
            time.sleep(0.005)
    elif in_check:
        while child.poll() is None and logged_generation(paths(run)[2]) < GENERATIONS:
            time.sleep(0.005)
        time.sleep(0.3)
    else:  # kill while the checkpoint is being written: poll for its temporary file
        while child.poll() is None and time.monotonic() - t0 < 120:
            if logged_generation(paths(run)[2]) >= write_after and any(run.glob(".x.ckpt.npz.*.tmp")):
                break
            time.sleep(0.0002)
    finished = child.poll() is not None
    child.kill()
    child.communicate()
    result = {"kill_s": round(time.monotonic() - t0, 2), "finished_before_kill": finished, **inspect(run)}
    result["lost_generations"] = result["logged_generation"] - result.get("checkpoint_generation", 0)
    resumed = start(run, resume=True)
    stdout, stderr = resumed.communicate(timeout=300)
    result["resume_rc"] = resumed.returncode
    result["resume_message"] = " / ".join(stderr.strip().splitlines())[:200] if resumed.returncode else ""
    result["resume_removed_temporaries"] = stderr.count("left by an interrupted write")
    result["resume_traceback"] = "Traceback" in stderr
    if resumed.returncode == 1 and "no checkpoint" in stderr:  # nothing to resume: a new run on the same --out
        again = start(run)
        _, stderr = again.communicate(timeout=300)
        result["new_run_rc"] = again.returncode
        result["new_run_traceback"] = "Traceback" in stderr
    after = inspect(run)
    result["after"] = {k: after[k] for k in ("checkpoint_generation", "params_generation", "params_validated",
                                             "temporaries") if k in after}
    out = paths(run)[0]
    result["final_equals_uninterrupted"] = out.exists() and comparable(out) == reference
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--work", default="/tmp/kill9_optimize")
    args = parser.parse_args()
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    rng = random.Random(args.seed)
    t0 = time.monotonic()
    timeline = full_run(work / "full")
    reference = comparable(paths(work / "full")[0])
    second = full_run(work / "full_again")
    same_seed = comparable(paths(work / "full_again")[0]) == reference
    run_s = timeline["run_s"]
    lo, hi = timeline["first_checkpoint_s"] or 0.0, timeline["last_checkpoint_s"] or run_s
    trials = []
    for i in range(args.trials):
        delay = rng.uniform(0.05, 1.0) * run_s if i % 2 == 0 else rng.uniform(0.8 * lo, hi)
        trials.append({"when": "anywhere" if i % 2 == 0 else "in the generations",
                       **trial(work / f"kill{i}", reference, delay)})
    for after in (1, 4):
        trials.append({"when": f"during the generation-{after} checkpoint write",
                       **trial(work / f"kill_during_write{after}", reference, write_after=after)})
    trials.append({"when": "in the final 25 s check", **trial(work / "kill_in_check", reference, in_check=True)})
    report = {"uninterrupted": timeline, "second_uninterrupted": {**second, "same_file": same_seed},
              "trials": trials, "wall_s": round(time.monotonic() - t0, 1)}
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
