"""Run the compiled kernel on recorded sensors, check it against the reference interpreter, and summarise
what the four residual slots would do.

    .venv/bin/python examples/lang_replay_sensors.py

The recording (examples/lang_recorded_sensors.npz, from lang_record_sensors.py) holds 1 s of the H0918
walker under h0918_rs2: per control step the sensors, the gait phases and the excitations the walker's
kernel produced.  Replaying them through a fresh kernel must give the same excitations.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import reflexdsl

ROOT = Path(__file__).resolve().parents[1]
PHASES = ("EarlyStance", "LateStance", "Liftoff", "Swing", "Landing")


def main() -> int:
    data = np.load(ROOT / "examples/lang_recorded_sensors.npz")
    topo = reflexdsl.load(ROOT / "topologies/h0918_rs2.reflex")
    kernel = reflexdsl.compile(topo)
    oracle = reflexdsl.ReferenceInterpreter(topo)
    assert tuple(data["param_names"]) == kernel.param_names, "the recording is for another topology"
    kernel.params = data["params"]  # the values the recording was made with
    oracle.params = kernel.params.copy()
    keys = [k for k in data.files if k not in ("phase", "u", "params", "param_names")]
    steps = len(data["phase"])
    u = np.zeros((steps, len(kernel.muscles)))
    worst = 0.0
    for t in range(steps):
        sensors = {k: data[k][t] for k in keys}
        u[t] = kernel.step(sensors, data["phase"][t])[0]
        worst = max(worst, float(np.abs(u[t] - oracle.step(sensors, data["phase"][t])[0]).max()))
    print(f"replayed {steps} control steps ({steps * kernel.dt:.2f} s) of {topo.name}")
    print(f"kernel vs reference interpreter: max |Δu| = {worst:.2e}")
    print(f"kernel vs the recorded excitations: max |Δu| = {np.abs(u - data['u']).max():.2e}")
    soleus = kernel.muscles.index("soleus_r")
    for p in range(5):
        mask = data["phase"][:, 0, 0] == p
        if mask.any():
            print(f"  soleus_r mean excitation in {PHASES[p]:<12} {u[mask, soleus].mean():.3f}  ({mask.sum()} steps)")
    # what would full-scale residual actions on each slot change?  (p = p0 (1 + λ a), a = ±1)
    print(f"residual slots (λ = {kernel.residual_scale}):")
    for k, (slot, param) in enumerate(zip(kernel.residual_names, kernel.residual_params, strict=True)):
        effect = []
        for a in (-1.0, 1.0):
            kernel.reset()  # the replay starts with an empty history, as the recording did
            action = np.zeros((1, len(kernel.residual_names)))
            action[0, k] = a
            # copy: the kernel reuses its output buffer on the next step
            v = np.array([kernel.step({key: data[key][t] for key in keys}, data["phase"][t], action)[0].copy()
                          for t in range(steps)])
            effect.append(np.abs(v - u).mean())
        print(f"  {slot} {param:<20} mean |Δu| at a = -1: {effect[0]:.4f}, at a = +1: {effect[1]:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
