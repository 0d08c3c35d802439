"""The fault-tolerance measurement of docs/RELIABILITY.md: kill -9 of `reflexdsl train` at random moments, then
`--resume`; and two runs with one seed compared.

    python tools/kill9_train.py --trials 5 --seed 1 --work /tmp/kill9

Each trial starts the tiny residual run (3000 steps, a checkpoint every 500, 2 envs, a few small update rounds
so that the networks change), kills it with SIGKILL after a random delay, then reports: the newest checkpoint
and the step the run had logged (train.csv, every 100 steps) — the steps lost —, leftover temporary files,
whether every remaining checkpoint loads (checksum and policy checks), and whether `--resume` reaches 3000.
One more trial kills while a checkpoint's temporary file exists (polled). Prints one JSON object.
"""

from __future__ import annotations

import argparse
import csv
import json
import random
import shutil
import subprocess
import sys
import time
from pathlib import Path

import torch

from reflexdsl.agents.checkpoint import CheckpointError, list_checkpoints, load_checkpoint
from reflexdsl.agents.policy import check_policy_payload

REFLEXDSL = str(Path(sys.executable).with_name("reflexdsl"))
TOPOLOGY = str(Path(__file__).resolve().parents[1] / "topologies" / "h0918_rs2.reflex")
RUN = ["train", "--mode", "residual", "--topology", TOPOLOGY, "--steps", "3000", "--checkpoint-every", "500",
       "--envs", "2", "--eval-every", "1000", "--eval-episodes", "1", "--log-every", "100", "--no-tensorboard",
       "--keep-checkpoints", "0", "--seed", "0", "--set", "mpo.steps_before_batches=1000",
       "--set", "mpo.steps_between_batches=250", "--set", "mpo.batch_iterations=2", "--set", "mpo.batch_size=64",
       "--set", "mpo.hidden_sizes=64,64", "--set", "mpo.replay_size=10000"]


def logged_step(run: Path) -> int:
    try:
        with (run / "train.csv").open() as handle:
            rows = list(csv.DictReader(handle))
    except OSError:
        return 0
    return int(float(rows[-1]["step"])) if rows else 0


def inspect(run: Path) -> dict:
    found = list_checkpoints(run)
    loads, refused = 0, []
    for _, path in found:
        try:
            check_policy_payload(load_checkpoint(path), path)
            loads += 1
        except CheckpointError as exc:
            refused.append(str(exc)[:200])
    temporaries = [str(p.relative_to(run)) for p in run.rglob("*.tmp")]
    return {"checkpoints": [s for s, _ in found], "load": loads, "refused": refused, "temporaries": temporaries}


def trial(run: Path, delay: float | None) -> dict:
    shutil.rmtree(run, ignore_errors=True)
    child = subprocess.Popen([REFLEXDSL, *RUN, "--out", str(run)], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    start = time.monotonic()
    if delay is not None:
        while time.monotonic() - start < delay and child.poll() is None:
            time.sleep(0.01)
    else:  # kill while a checkpoint (or best.ckpt) is being written: poll for its temporary file
        while child.poll() is None and time.monotonic() - start < 300:
            if any(run.glob("checkpoints/.*.tmp")):
                break
            time.sleep(0.0005)
    finished = child.poll() is not None
    child.kill()
    child.wait()
    killed_at = time.monotonic() - start
    result = {"delay_s": round(killed_at, 2), "finished_before_kill": finished, "logged_step": logged_step(run),
              **inspect(run)}
    newest = max(result["checkpoints"], default=0)
    result["lost_steps"] = max(0, result["logged_step"] - newest)
    if not result["checkpoints"]:
        result["resume"] = "no checkpoint yet: a new run is needed"
        return result
    done = subprocess.run([REFLEXDSL, "train", "--steps", "3000", "--resume", "--out", str(run)],
                          capture_output=True, text=True, timeout=600)
    result["resume_rc"] = done.returncode
    result["resume_removed_temporaries"] = done.stderr.count("left by an interrupted write")
    result["resume_traceback"] = "Traceback" in done.stderr
    result["after_resume"] = inspect(run)
    return result


def identical(work: Path) -> dict:
    finals = []
    for name in ("same_a", "same_b"):
        run = work / name
        shutil.rmtree(run, ignore_errors=True)
        subprocess.run([REFLEXDSL, *RUN, "--out", str(run)], check=True, capture_output=True, timeout=600)
        step, path = list_checkpoints(run)[-1]
        finals.append((load_checkpoint(path), (run / "eval.csv").read_text()))
    (a, eval_a), (b, eval_b) = finals
    tensors = [(k, a["agent"][net][k], b["agent"][net][k]) for net in ("actor", "critic") for k in a["agent"][net]]
    return {"same_weights": all(torch.equal(x, y) for _, x, y in tensors), "same_counters": a["counters"] == b["counters"],
            "same_eval_csv": eval_a == eval_b, "updates": a["counters"]["updates"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--work", default="/tmp/kill9")
    parser.add_argument("--only-write", action="store_true", help="only the kill during a checkpoint write")
    args = parser.parse_args()
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    rng = random.Random(args.seed)
    t0 = time.monotonic()
    duration = 0.0 if args.only_write else trial(work / "full", delay=1e9)["delay_s"]  # how long a run takes
    trials = [trial(work / f"kill{i}", delay=rng.uniform(0.2, 1.0) * duration) for i in range(args.trials)]
    trials.append(trial(work / "kill_during_write", delay=None))
    if args.only_write:
        trials = trials[-1:]
    report = {"full_run_s": duration, "trials": trials, "identical": None if args.only_write else identical(work),
              "wall_s": round(time.monotonic() - t0, 1)}
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
