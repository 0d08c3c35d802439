"""Record a walking initial state from a body's own walk: the state at a right heel strike once the gait settled.

    python tools/record_gait_state.py TOPOLOGY PARAMS --speed 1.2 --strike 4 --key NAME --out STATE.json

The walker walks from the body's current start; at the `--strike`-th time the right leg enters EarlyStance the
coordinates' positions and velocities and the muscles' activations are written (by name) under `--key`, with
where they came from. A body description names the file as `initial_state.state_file` (SCONE's
InitStateH0918Gait10ActA is a state of the same kind, taken from a gait). A start in mid-gait has no start
transient from a static pose, the transient in which noisy starts fall.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from reflexdsl.envs.env import compile_controller, initial_state_from_extra
from reflexdsl.envs.gait_phase import GaitPhase
from reflexdsl.envs.walker import Walker


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("topology")
    p.add_argument("params")
    p.add_argument("--speed", type=float, default=1.2)
    p.add_argument("--strike", type=int, default=4)
    p.add_argument("--after", type=float, default=0.1, help="seconds after the heel strike (past its impact)")
    p.add_argument("--key", required=True)
    p.add_argument("--out", required=True)
    a = p.parse_args()
    kernel, extra = compile_controller(a.topology, a.params)
    walker = Walker(kernel)
    walker.reset(initial_state_from_extra(extra), a.speed)
    h, strikes, previous = walker.h, 0, int(walker.phase[0, 0])
    while walker.control_step():
        phase = int(walker.phase[0, 0])
        if phase == GaitPhase.EARLY_STANCE and previous != GaitPhase.EARLY_STANCE:
            strikes += 1
            if strikes == a.strike:
                break
        previous = phase
    else:
        raise SystemExit(f"the walk ended ({walker.stop_reason()}) before right heel strike {a.strike}")
    strike_time = walker.time
    while walker.time < strike_time + a.after - 1e-9:
        if not walker.control_step():
            raise SystemExit(f"the walk ended ({walker.stop_reason()}) {a.after} s after the heel strike")
    d = walker.data
    state = {"values": {c: float(d.qpos[i]) for c, i in zip(h.coordinates, h.qpos_index, strict=True)},
             "velocities": {c: float(d.qvel[i]) for c, i in zip(h.coordinates, h.qvel_index, strict=True)},
             "activations": {m: float(v) for m, v in zip(h.muscle_names, d.act[:h.n_muscles], strict=True)},
             "recorded": {"topology": a.topology, "params": a.params, "speed_m_s": a.speed,
                          "right_heel_strike": a.strike, "strike_time_s": strike_time, "time_s": walker.time,
                          "tool": "tools/record_gait_state.py"}}
    out = Path(a.out)
    states = json.loads(out.read_text()) if out.exists() else {}
    states[a.key] = state
    out.write_text(json.dumps(states, indent=1) + "\n")
    print(f"{h.name}: right heel strike {a.strike} at t = {strike_time:.3f} s, state at {walker.time:.3f} s -> "
          f"{out} [{a.key}]")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
