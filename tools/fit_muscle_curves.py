"""The muscle-curve fit of docs/MODEL.md: MuJoCo's muscle curve parameters against De Groote et al. 2016.

Grid search over (lmin, lmax, fpmax, fvmax) minimizing the squared error to De Groote 2016's analytic,
Millard-like active force-length (l̃ 0.5–1.6), passive force-length (l̃ 1.0–1.5, weighted ×2) and
force-velocity (v/vmax −1..0.9) curves. The shipped model then rounds fvmax to the OpenSim model's Millard
eccentric multiplier 1.4. Run: python tools/fit_muscle_curves.py
"""

import itertools

import mujoco
import numpy as np

B = [(0.8150671134243542, 1.055033428970575, 0.162384573599574, 0.063303448465465),
     (0.433004984392647, 0.716775413397760, -0.029947116970696, 0.200356847296188),
     (0.1, 1.0, 0.353553390593274, 0.0)]


def active(lm):
    return sum(b1 * np.exp(-0.5 * (lm - b2) ** 2 / (b3 + b4 * lm) ** 2) for b1, b2, b3, b4 in B)


def passive(lm):
    return np.where(lm > 1, (np.exp(4 * (lm - 1) / 0.6) - 1) / (np.exp(4) - 1), 0.0)


def velocity(v):
    x = -8.149 * v - 0.374
    return -0.318 * np.log(x + np.sqrt(x * x + 1)) + 0.886


def mujoco_curves(prm, lengths, passive_lengths, speeds):
    lr = np.array([0.75, 1.05])
    gain = np.array([-mujoco.mju_muscleGain(x, 0.0, lr, 1.0, prm) for x in lengths])
    bias = np.array([-mujoco.mju_muscleBias(x, lr, 1.0, prm) for x in passive_lengths])
    fv = np.array([-mujoco.mju_muscleGain(1.0, v, lr, 1.0, prm) for v in speeds])
    return gain, bias, fv


if __name__ == "__main__":
    lengths, passive_lengths, speeds = np.linspace(0.5, 1.6, 45), np.linspace(1.0, 1.5, 21), np.linspace(-1, 0.9, 40)
    best = None
    for lmin, lmax, fpmax, fvmax in itertools.product([0.3, 0.4, 0.45, 0.5], [1.6, 1.7, 1.8, 1.9, 2.0],
                                                      [0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 1.3], [1.2, 1.4, 1.6, 1.8]):
        prm = np.array([0.75, 1.05, 1.0, 200, lmin, lmax, 1.0, fpmax, fvmax])
        g, b, fv = mujoco_curves(prm, lengths, passive_lengths, speeds)
        err = (np.mean((g - active(lengths)) ** 2) + 2 * np.mean((b - passive(passive_lengths)) ** 2)
               + np.mean((fv - velocity(speeds)) ** 2))
        if best is None or err < best[0]:
            best = (err, lmin, lmax, fpmax, fvmax)
    print("best (error, lmin, lmax, fpmax, fvmax):", best)
