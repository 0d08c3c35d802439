"""Ship a trained policy as a bundle (docs/NAMING.md, agents/bundle.py), or make a policy folder one.

    python tools/ship_policy.py policies/residual_h0918_rs2_speed1.2 --params topologies/h0918_rs2.speed1.2.params.json \\
        --checkpoint runs/R4/checkpoints/step_000000060000.ckpt --config runs/R4/config.json --eval runs/R4/eval.csv
    python tools/ship_policy.py policies/NAME --params FILE      # an existing folder holding policy.ckpt
    python tools/ship_policy.py policies/dep_h0918_rs2_speed1.2 --checkpoint RUN/best_policy.ckpt \
        --config RUN/config.json --eval RUN/eval.csv              # a policy on the muscles: no --params

It copies the checkpoint, recipe and evaluations in (when given), copies the nominal parameter file in as
nominal.params.json, writes bundle.json (the copy's sha256, the topology's structure hash and residual slots), and
points the recipe's env.params (config.json and every *_config.json) and the stored env of every checkpoint of the
folder at the copy (`policies/NAME/nominal.params.json`; the weights, counters and everything else are unchanged),
so that `reflexdsl train --config policies/NAME/config.json` retrains on the same values. A policy on the muscles
(E2E-RL `direct`, DEP-RL `dep`) runs no reflex controller: it takes no --params, and its manifest records the
topology's gait thresholds instead. Write summary.json yourself: what was measured, with the commands.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("folder", help="the bundle folder, policies/<method>_<topology>_speed<v>[_<variant>]")
    p.add_argument("--params", help="the nominal parameter file a residual policy was trained on (none for a "
                                    "direct or dep policy)")
    p.add_argument("--topology", help="its topology (default: the one the recipe or the checkpoint names)")
    p.add_argument("--checkpoint", help="the chosen checkpoint, copied in as policy.ckpt")
    p.add_argument("--config", help="the run's config.json, copied in")
    p.add_argument("--eval", help="the run's eval.csv, copied in")
    args = p.parse_args(argv)

    from reflexdsl.agents.bundle import MUSCLE_MODES, write_bundle
    from reflexdsl.agents.checkpoint import load_checkpoint, save_checkpoint
    from reflexdsl.fileio import write_text_atomic

    folder = Path(args.folder)
    folder.mkdir(parents=True, exist_ok=True)
    for given, name in ((args.checkpoint, "policy.ckpt"), (args.config, "config.json"), (args.eval, "eval.csv")):
        if given:
            shutil.copyfile(given, folder / name)
    topology = args.topology
    if topology is None:  # the run's own: its recipe's env, else its checkpoint's
        recipe = folder / "config.json"
        if recipe.is_file():
            topology = json.loads(recipe.read_text()).get("env", {}).get("topology")
        if topology is None and (folder / "policy.ckpt").is_file():
            topology = load_checkpoint(folder / "policy.ckpt")["env"].get("topology")
        topology = topology or "topologies/h0918_rs2.reflex"
    mode = load_checkpoint(folder / "policy.ckpt")["env"]["mode"]
    if (args.params is None) != (mode in MUSCLE_MODES):
        p.error(f"a {mode} policy " + ("runs on no parameter file: leave out --params" if mode in MUSCLE_MODES
                                       else "needs --params, the nominal it was trained on"))
    bundle = write_bundle(folder, args.params, topology, mode=mode)
    # the recipe and the checkpoints name the bundle's files, as the repository names them (a run records the
    # paths it was given, perhaps absolute ones of the machine that trained it)
    env = {"topology": bundle.topology,
           "params": None if bundle.nominal_path is None else bundle.nominal_path.as_posix()}
    for recipe in sorted(folder.glob("*config.json")):
        doc = json.loads(recipe.read_text())
        changed = {k: v for k, v in env.items() if doc.get("env", {}).get(k) != v}
        if changed:
            doc["env"].update(changed)
            write_text_atomic(recipe, json.dumps(doc, indent=2) + "\n")
            print(f"{recipe}: " + ", ".join(f"env.{k} -> {v}" for k, v in changed.items()))
    for ckpt in sorted(folder.glob("*.ckpt")):
        payload = load_checkpoint(ckpt)
        changed = {k: v for k, v in env.items() if payload["env"].get(k) != v}
        if changed:
            payload["env"].update(changed)
            save_checkpoint(ckpt, payload)
            print(f"{ckpt}: " + ", ".join(f"env.{k} -> {v}" for k, v in changed.items()))
    what = (f"slots {', '.join(bundle.residual_slots)}" if bundle.mode not in MUSCLE_MODES
            else "gait thresholds recorded")
    on = f" on {env['params']}" if env["params"] else f" (a {bundle.mode} policy, on the muscles)"
    print(f"{folder}: bundle of {bundle.checkpoint}{on} ({bundle.topology}, structure "
          f"{bundle.topology_hash[:12]}…, {what})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
