"""Carry a tuned parameter file to the same controller on another body, rescaling the length terms.

    python tools/carry_to_body.py SOURCE.reflex SOURCE.params.json TARGET.reflex OUT.params.json \
        --rename glut_max=glutmax,rect_fem=rectfem,tib_ant=tibant

Names are carried by the rename map; a length reflex reads a normalised fiber length whose operating range
differs between bodies (myolegs22's soleus sweeps 0.28-0.62 where H0918's sweeps 0.64-1.27 over the same joint
ranges), so each length term's rest L0 keeps its relative place in the sensed muscle's range, and its gain KL
(and a velocity gain KV) is scaled by the ratio of the ranges, so the same joint excursion gives the same
stimulation. The ranges: min/max over 300 poses of the right leg (hip -0.3..0.6, knee -1.2..0, ankle -0.4..0.3
rad) on each body's own initial state. Values are clipped into the target topology's bounds. The result is a
start for `reflexdsl optimize --init`, recorded in its extra.provenance.
"""

from __future__ import annotations

import argparse
import re

import mujoco
import numpy as np

import reflexdsl
from reflexdsl.envs.model import body_of


def ranges(body) -> dict[str, tuple[float, float]]:
    d = mujoco.MjData(body.model)
    q0, qd0, _act, key = body.initial_state()
    rng = np.random.default_rng(0)
    lengths = np.zeros(body.n_muscles)
    v, f = lengths.copy(), lengths.copy()
    rows = []
    for _ in range(300):
        q = q0.copy()
        for name, lo, hi in (("hip_flexion_r", -0.3, 0.6), ("knee_angle_r", -1.2, 0.0), ("ankle_angle_r", -0.4, 0.3)):
            q[body.coordinates.index(name)] = rng.uniform(lo, hi)
        mujoco.mj_resetData(body.model, d)
        body.place(body.model, d, q, qd0 * 0, key)
        mujoco.mj_forward(body.model, d)
        body.muscle_sensors(d, lengths, v, f)
        rows.append(lengths.copy())
    rows = np.array(rows)
    return {m.rsplit("_", 1)[0]: (float(rows[:, i].min()), float(rows[:, i].max()))
            for i, m in enumerate(body.muscle_names) if m.endswith("_" + body.legs[0])}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("source_topology")
    p.add_argument("source_params")
    p.add_argument("target_topology")
    p.add_argument("out")
    p.add_argument("--rename", default="", help="OLD=NEW muscle names, comma-separated")
    a = p.parse_args()
    rename = dict(pair.split("=") for pair in a.rename.split(",") if pair)
    src_topo, dst_topo = reflexdsl.load(a.source_topology), reflexdsl.load(a.target_topology)
    src_kernel, dst_kernel = reflexdsl.compile(src_topo), reflexdsl.compile(dst_topo)
    src_file = reflexdsl.read_params(a.source_params, src_topo)
    src_file.apply(src_kernel)
    src_range, dst_range = ranges(body_of(src_kernel)), ranges(body_of(dst_kernel))
    values = dict(zip(dst_kernel.param_names, (float(x) for x in dst_kernel.params), strict=True))
    bounds = dict(zip(dst_kernel.param_names, zip(dst_kernel.param_lower, dst_kernel.param_upper, strict=True),
                      strict=True))
    carried, rescaled = [], []
    for name, value in zip(src_kernel.param_names, src_kernel.params, strict=True):
        new = name
        for old, replacement in rename.items():
            new = re.sub(rf"\b{old}\b", replacement, new)
        if new not in values:
            continue
        value = float(value)
        term = new.rsplit(".", 1)[-1]
        target = new.split(".")[1] if "." in new else ""
        sensed = target.split("<-")[-1]  # a length term reads its source muscle (itself when it has none)
        source_sensed = next((old for old, repl in rename.items() if repl == sensed), sensed)
        if term in ("L0", "KL", "KV") and sensed in dst_range and source_sensed in src_range:
            (lo, hi), (lo2, hi2) = src_range[source_sensed], dst_range[sensed]
            if term == "L0":
                value = lo2 + (value - lo) / (hi - lo) * (hi2 - lo2)
            else:
                value = value * (hi - lo) / (hi2 - lo2)
            rescaled.append(new)
        low, high = bounds[new]
        values[new] = float(np.clip(value, low, high))
        carried.append(new)
    reflexdsl.write_params(a.out, dst_topo, values=values, extra={
        "init_offsets": {}, "pelvis_height_offset": 0.0,
        "provenance": {"carried_from": a.source_params, "tool": "tools/carry_to_body.py", "rename": rename,
                       "carried": len(carried), "rescaled_length_terms": rescaled, "ranges_source": src_range,
                       "ranges_target": dst_range}})
    print(f"carried {len(carried)} of {len(values)} values, {len(rescaled)} length terms rescaled -> {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
