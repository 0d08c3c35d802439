"""A start file with less authority on a threshold slot, its term's mean stimulation kept.

    python tools/authority_homotopy.py topologies/h0918_rs2.speed1.2.params.json \
        docs/results/inspect_rs2/pathways_speed1.2/pathways.json --factor 0.3 --out start.params.json

A slot on a length term's threshold L0 moves the target by KL·λ·L0·a wherever the term is active. With l̄ the
mean length while it is active (l̄ = L0 + mean / (KL · active share): `reflexdsl inspect --json` gives the mean
contribution over the group's time, zero while a clipped term is inactive), the
gain scaled by c and the threshold moved to l̄ − (l̄ − L0) / c keep the mean contribution KL·(l̄ − L0) and scale
the length sensitivity by c, so KL·L0 (and with it the slot's authority) falls. CMA-ES from the original file
does not take that step by itself (a move of tens of literal stds in L0). Behind docs/NOTES-2026.md
(2026-12-18, third session) and docs/results/authority/.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import reflexdsl


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("params", help="parameter file to start from")
    parser.add_argument("pathways", help="pathways.json of `reflexdsl inspect` on that file")
    parser.add_argument("--slot", default="a2", help="the threshold slot (default a2)")
    parser.add_argument("--factor", type=float, required=True, help="c in (0, 1]: the gain's new share")
    parser.add_argument("--topology", default="topologies/h0918_rs2.reflex")
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    if not 0 < args.factor <= 1:
        sys.exit("--factor must lie in (0, 1]")
    topo = reflexdsl.load(args.topology)
    param_file = reflexdsl.read_params(args.params, topo)
    report = json.loads(Path(args.pathways).read_text())
    slot = next((s for s in report["slots"] if s["slot"] == args.slot), None)
    if slot is None or not slot["param"].endswith(".L0"):
        sys.exit(f"{args.slot}: not a slot on a length threshold in {args.pathways}")
    threshold = slot["param"]
    gain = threshold[:-len("L0")] + "KL"
    term = next(t for t in report["terms"] if t["gain"] == gain and t["kind"] == "length")
    kl, l0 = param_file.values[gain], param_file.values[threshold]
    if not (kl > 0 and term["active_share"] > 0):
        sys.exit(f"{gain}: the term is switched off (gain {kl:g}, active {term['active_share']:.0%}); nothing to keep")
    mean_length = l0 + term["mean"] / (kl * term["active_share"])
    values = dict(param_file.values)
    values[gain] = args.factor * kl
    values[threshold] = mean_length - (mean_length - l0) / args.factor
    extra = dict(param_file.extra)
    extra["provenance"] = {**extra.get("provenance", {}), "authority_homotopy": {
        "from": args.params, "factor": args.factor, "mean_length": mean_length, gain: [kl, values[gain]],
        threshold: [l0, values[threshold]]}}
    reflexdsl.write_params(args.out, topo, values=values, extra=extra)
    print(f"{gain} {kl:.3f} -> {values[gain]:.3f}, {threshold} {l0:.3f} -> {values[threshold]:.3f} "
          f"(mean length {mean_length:.3f}); wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
