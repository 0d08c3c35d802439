#!/bin/bash
# Residual-ready RS2 at 1.0 m/s, second round: 3 plain 10-s starts + every slot at ±0.2 + 4 OU(0.2) episodes,
# perturbed episodes 15 s (the OU falls came after 10 s), fixed perturbations, slot-activity and GRF-peak terms.
# run from the repository root, with the rob10b start copied to runs/r2/ (docs/results/inspect_rs2/candidate_rob10b_speed1.0/)
exec reflexdsl optimize topologies/h0918_rs2.reflex --speed 1.0 \
  --init runs/r2/rob10b.params.json --out runs/r2/r10c.params.json \
  --generations 70 --workers 2 --sigma 0.5 --episode 10 --initial-states 3 \
  --every-slot --slot-offset 0.2 --perturbed-states 4 --slot-ou-std 0.2 --fixed-perturbations --perturbed-episode 15 \
  --weights '{"slot_activity": 10, "grf": 30, "grf_limit_bw": 1.3, "joint_limit": 0.5}' --no-progress "$@"
