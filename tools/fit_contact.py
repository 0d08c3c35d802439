"""The contact-softness fit of docs/MODEL.md: MuJoCo soft contact vs the H0918v3 Hertz law, for one sphere.

A free 74.53 kg sphere (r = 0.03 m) lands at 0.3 m/s on the ground plane; prints the resting penetration, the
largest penetration and the peak force (body weights) for MuJoCo solref/solimp candidates and for the Hertz /
Hunt–Crossley law F = k δ^1.5 (1 + 1.5 c δ̇), k = 408 248 N/m^1.5, c = 1 s/m (h0918_figures.json).
Run: python tools/fit_contact.py
"""

import mujoco
import numpy as np

MASS, RADIUS, SPEED, G = 74.53, 0.03, 0.3, 9.80665


def mujoco_drop(solref: str, solimp: str) -> tuple[float, float, float]:
    xml = f"""<mujoco><option timestep="0.001" integrator="implicitfast"/><worldbody>
      <geom type="plane" size="0 0 1" solref="{solref}" solimp="{solimp}"/>
      <body pos="0 0 {RADIUS}"><freejoint/><inertial pos="0 0 0" mass="{MASS}" diaginertia="1 1 1"/>
      <geom type="sphere" size="{RADIUS}" solref="{solref}" solimp="{solimp}"/></body></worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    d.qvel[2] = -SPEED
    heights, forces, wrench = [], [], np.zeros(6)
    for _ in range(1500):
        mujoco.mj_step(m, d)
        heights.append(d.qpos[2])
        total = 0.0
        for i in range(d.ncon):
            mujoco.mj_contactForce(m, d, i, wrench)
            total += wrench[0]
        forces.append(total)
    heights = np.array(heights)
    return RADIUS - heights[-1], RADIUS - heights.min(), max(forces) / (MASS * G)


def hertz_drop(k: float = 408248.0, c: float = 1.0, dt: float = 1e-5) -> tuple[float, float, float]:
    x, v, xs, fs = 0.0, SPEED, [], []
    for _ in range(int(1.5 / dt)):
        f = max(k * x ** 1.5 * (1 + 1.5 * c * v), 0.0) if x > 0 else 0.0
        v += (G - f / MASS) * dt
        x += v * dt
        xs.append(x)
        fs.append(f)
    return xs[-1], max(xs), max(fs) / (MASS * G)


if __name__ == "__main__":
    rest, deepest, peak = hertz_drop()
    print(f"Hertz:            rest {rest:.4f} m  max {deepest:.4f} m  peak {peak:.2f} BW")
    for solref, solimp in [("0.02 1", "0.9 0.95 0.001 0.5 2"), ("0.02 1", "0.2 0.95 0.03 0.5 2"),
                           ("0.03 1", "0.2 0.95 0.03 0.5 2"), ("0.035 1", "0.2 0.95 0.025 0.5 2")]:
        print(f"{solref:8s} {solimp:22s} rest %.4f m  max %.4f m  peak %.2f BW" % mujoco_drop(solref, solimp))
