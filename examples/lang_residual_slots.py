"""Residual slots: the paper's four from the file, another set chosen at compile time, and p = p0·(1 + λa).

    .venv/bin/python examples/lang_residual_slots.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import reflexdsl

ROOT = Path(__file__).resolve().parents[1]


def sensors(n_envs: int, rng) -> dict[str, np.ndarray]:
    return {"length": rng.uniform(0.8, 1.3, (n_envs, 18)), "velocity": rng.normal(0, 0.5, (n_envs, 18)),
            "force": rng.uniform(0.0, 1.0, (n_envs, 18)), "trunk_pitch": rng.normal(-0.1, 0.05, n_envs),
            "trunk_pitch_rate": rng.normal(0, 0.3, n_envs), "dof_pos": np.zeros((n_envs, 6)),
            "dof_vel": np.zeros((n_envs, 6))}


def main() -> int:
    topo = reflexdsl.load(ROOT / "topologies/h0918_rs2.reflex")
    paper = reflexdsl.compile(topo, n_envs=4)
    print("file's slots:", dict(zip(paper.residual_names, paper.residual_params, strict=True)))
    print("nominal p0:", paper.residual_nominal, "λ =", paper.residual_scale)

    # another choice, without editing the file (SCONE labels, readable or canonical names all work)
    other = reflexdsl.compile(topo, n_envs=4, residual=["S11111.gastroc.KF", "st.glut_max<-trunk.KP"])
    print("override:", dict(zip(other.residual_names, other.residual_params, strict=True)))

    rng = np.random.default_rng(0)
    s = sensors(4, rng)
    phase = np.array([[0, 3], [1, 4], [3, 0], [4, 1]])  # right/left leg phases per env
    nominal = paper.step(s, phase).copy()
    paper.reset()
    zero = paper.step(s, phase, np.zeros((4, 4))).copy()
    assert np.array_equal(nominal, zero), "a = 0 recovers the nominal controller exactly"

    # a3 = +1 raises the soleus force gain by 50 % in every phase (group `all`)
    soleus = paper.muscles.index("soleus_r")
    for a3 in (-1.0, 0.0, 1.0):
        paper.reset()
        action = np.zeros((4, 4))
        action[:, 2] = a3
        u = paper.step(s, phase, action)
        print(f"a3 = {a3:+.0f}: KF = {paper.residual_nominal[2] * (1 + 0.5 * a3):.2f}, soleus_r excitation per env "
              f"{np.round(u[:, soleus], 3)}")

    # a slot on a fixed value or a missing parameter is refused, with a hint
    try:
        reflexdsl.compile(topo, residual=["st.glut_max<-trunk.P0", "sw.soleus.KF"])
    except reflexdsl.ReflexError as err:
        print(err)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
