"""Record what the reflex kernel sees while the H0918 walker walks: sensors and gait phases per control step.

    .venv/bin/python examples/lang_record_sensors.py [OUT.npz] [SECONDS]

Writes an .npz with one array per sensor key (steps, n_envs=1, ...) plus `phase` (steps, 1, 2), `u`
(the excitations the kernel returned) and the parameter vector used (`params`, `param_names`).  `examples/lang_recorded_sensors.npz` was made this way (1 s of
h0918_rs2 with its Hyfydy starting parameters); `lang_replay_sensors.py` replays it.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import reflexdsl

ROOT = Path(__file__).resolve().parents[1]


def record(seconds: float = 1.0) -> dict[str, np.ndarray]:
    from reflexdsl.envs.walker import Walker

    topo = reflexdsl.load(ROOT / "topologies/h0918_rs2.reflex")
    kernel = reflexdsl.compile(topo)
    params = ROOT / "topologies/h0918_rs2.hyfydy.params.json"
    if params.exists():
        reflexdsl.read_params(params, topo).apply(kernel)
    walker = Walker(kernel)
    walker.reset()
    frames: dict[str, list] = {key: [] for key in walker.sensors}
    frames["phase"], frames["u"] = [], []
    for _ in range(int(round(seconds / kernel.dt))):
        # the walker reads its sensors at the end of a step, for the next one; the phase is updated at the
        # start of a step, just before the kernel runs
        sensors = {key: value.copy() for key, value in walker.sensors.items()}
        alive = walker.control_step()
        for key, value in sensors.items():
            frames[key].append(value)
        frames["phase"].append(walker.phase.copy())
        frames["u"].append(walker.excitation.copy())
        if not alive:
            break
    out = {key: np.array(values) for key, values in frames.items()}
    out["params"], out["param_names"] = kernel.params.copy(), np.array(kernel.param_names)
    return out


def main(argv: list[str]) -> int:
    out = Path(argv[0]) if argv else ROOT / "out/lang_recorded_sensors.npz"
    seconds = float(argv[1]) if len(argv) > 1 else 1.0
    data = record(seconds)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, **data)
    print(f"wrote {out}: {len(data['phase'])} control steps")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
