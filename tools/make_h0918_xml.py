"""Write envs/assets/h0918.xml from the H0918v3 figures (envs/assets/h0918_figures.json).

Run by hand after changing a figure or a model setting: `python tools/make_h0918_xml.py`. The XML is committed; this script is
how it was made. Nothing is copied from any model file: bodies, joints, muscles and contact spheres are
written from the tabulated figures, converted to MuJoCo's z-up frame.

Frames: the figures use x forward, y up, z right. MuJoCo is z-up, so a figure vector (x, y, z) becomes
(x, -z, y) here (a proper rotation); hinge axes about figure +z become axis (0, -1, 0), which keeps every
sign convention of the figures (pelvis_tilt + = backward tilt, hip + = flexion, knee − = flexion, ankle + = dorsiflexion).
Each body frame sits on its parent joint, so points are converted from the COM frame of the figures with
point_frame = point_com − joint_in_child_com.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

# --- fixed model settings (chosen once; optimized controllers depend on them, see docs/MODEL.md) ---
TIMESTEP = 0.001
# MuJoCo muscle curve parameters fitted to De Groote et al. 2016's analytic Millard-like curves
# (tests/envs/test_model.py checks them against published curve values).
LMIN, LMAX, FPMAX, FVMAX = 0.3, 1.7, 0.4, 1.4
VMAX = 10.0  # l_opt / s
TAU_ACT, TAU_DEACT = 0.01, 0.04
# soft joint limits of the figures (§2): N·m/rad and N·m·s/rad; hip/ankle use the file-wide 500
SOFT_LIMITS = {  # coordinate stem: (lower_deg, upper_deg, stiffness, damping)
    "hip_flexion": (-30.0, 120.0, 500.0, 0.0),
    "knee_angle": (-120.0, -5.0, 114.592, 2.86479),
    "ankle_angle": (-60.0, 25.0, 500.0, 0.0),
}
# hard ranges (MuJoCo joint limits) a little outside the soft ones; the knee keeps the figures' +10° DOF range
HARD_RANGES = {"hip_flexion": (-55.0, 145.0), "knee_angle": (-145.0, 10.0), "ankle_angle": (-85.0, 50.0)}
FRICTION = 0.9
CONTACT_SOLREF = "0.03 1"  # fitted to the H0918v3 Hertz law, see docs/MODEL.md
CONTACT_SOLIMP = "0.2 0.95 0.03 0.5 2"

MUSCLES = ("hamstrings", "bifemsh", "glut_max", "iliopsoas", "rect_fem", "vasti", "gastroc", "soleus", "tib_ant")


def mj(v):
    """Figure vector (x forward, y up, z right) -> MuJoCo (x forward, y left, z up)."""
    x, y, z = v
    return (x, -z, y)


def fmt(v):
    return " ".join(f"{c:.10g}" for c in v)


def main(json_path: str, out_path: str) -> None:
    ref = json.loads(Path(json_path).read_text())
    bodies = {b["name"]: b for b in ref["bodies"]}

    def child_joint(name):  # joint position in the child's COM frame (figures)
        if name == "pelvis":
            return tuple(-c for c in bodies["pelvis"]["com_offset"])
        return tuple(bodies[name]["joint"]["pos_in_child_com"])

    def to_frame(name, pos_com):
        j = child_joint(name)
        return mj(tuple(p - q for p, q in zip(pos_com, j, strict=True)))

    def body_pos(name):
        b = bodies[name]
        parent = b["joint"]["parent"]
        pj = child_joint(parent)
        return mj(tuple(p - q for p, q in zip(b["joint"]["pos_in_parent_com"], pj, strict=True)))

    def inertial(name):
        b = bodies[name]
        ixx, iyy, izz = b["inertia_com"]
        com = to_frame(name, (0.0, 0.0, 0.0))
        return (f'<inertial pos="{fmt(com)}" mass="{b["mass"]}" diaginertia="{ixx:g} {izz:g} {iyy:g}"/>')

    muscles = {name: dict(m, path=ref["muscle_paths"][name]) for name, m in ref["muscles"].items()}
    spheres = ref["contact_spheres"]

    sites: dict[str, list[str]] = {name: [] for name in bodies}
    tendons, actuators = [], []
    for side in ("r", "l"):
        for stem in MUSCLES:
            m = muscles[f"{stem}_{side}"]
            names = []
            for k, point in enumerate(m["path"]):
                site = f"{stem}_{side}_p{k}"
                sites[point["body"]].append(f'<site name="{site}" pos="{fmt(to_frame(point["body"], point["pos_com"]))}" '
                                            f'class="muscle_site"/>')
                names.append(site)
            tendons.append(f'    <spatial name="{stem}_{side}" class="muscle_path">'
                           + "".join(f'<site site="{s}"/>' for s in names) + "</spatial>")
            cos_a = math.cos(m["pennation_angle"])
            lopt_t = m["optimal_fiber_length"] * cos_a  # l_opt projected on the tendon (constant pennation)
            ls = m["tendon_slack_length"]
            lr = (ls + 0.75 * lopt_t, ls + 1.05 * lopt_t)
            force = m["max_isometric_force"] * cos_a
            actuators.append(
                f'    <muscle name="{stem}_{side}" tendon="{stem}_{side}" class="muscle" force="{force:.10g}" '
                f'lengthrange="{lr[0]:.10g} {lr[1]:.10g}"/>')

    for s in spheres:
        sites[s["body"]].append(f'<geom name="{s["name"]}" type="sphere" size="{s["radius"]}" '
                                f'pos="{fmt(to_frame(s["body"], s["pos_com"]))}" class="foot_contact"/>')

    def limit_actuators(side):
        out = []
        for stem, (lo, hi, k, d) in SOFT_LIMITS.items():
            joint = f"{stem}_{side}"
            lo_r, hi_r = math.radians(lo), math.radians(hi)
            # force = k·(limit − q) − d·q̇, kept one-sided by forcerange: a spring that only pushes back
            out.append(f'    <general name="limit_lo_{joint}" joint="{joint}" class="joint_limit" '
                       f'biasprm="{k * lo_r:.10g} {-k:.10g} {-d:.10g}" forcerange="0 1e6"/>')
            out.append(f'    <general name="limit_hi_{joint}" joint="{joint}" class="joint_limit" '
                       f'biasprm="{k * hi_r:.10g} {-k:.10g} {-d:.10g}" forcerange="-1e6 0"/>')
        return out

    def hinge(stem, side):
        lo, hi = HARD_RANGES[stem]
        return (f'<joint name="{stem}_{side}" type="hinge" axis="0 -1 0" '
                f'range="{math.radians(lo):.10g} {math.radians(hi):.10g}"/>')

    def leg(side, indent):
        sp = " " * indent
        fem, tib, cal = f"femur_{side}", f"tibia_{side}", f"calcn_{side}"
        knee = to_frame(fem, bodies[tib]["joint"]["pos_in_parent_com"])
        ankle = to_frame(tib, bodies[cal]["joint"]["pos_in_parent_com"])
        heel = to_frame(cal, spheres[0]["pos_com"] if side == "r" else spheres[2]["pos_com"])
        toe = to_frame(cal, spheres[1]["pos_com"] if side == "r" else spheres[3]["pos_com"])
        lines = [
            f'{sp}<body name="{fem}" pos="{fmt(body_pos(fem))}">',
            f'{sp}  {hinge("hip_flexion", side)}',
            f'{sp}  {inertial(fem)}',
            f'{sp}  <geom name="{fem}_bone" type="capsule" fromto="0 0 0 {fmt(knee)}" size="0.04" class="bone"/>',
            *[f"{sp}  {s}" for s in sites[fem]],
            f'{sp}  <body name="{tib}" pos="{fmt(body_pos(tib))}">',
            f'{sp}    {hinge("knee_angle", side)}',
            f'{sp}    {inertial(tib)}',
            f'{sp}    <geom name="{tib}_bone" type="capsule" fromto="0 0 0 {fmt(ankle)}" size="0.035" class="bone"/>',
            *[f"{sp}    {s}" for s in sites[tib]],
            f'{sp}    <body name="{cal}" pos="{fmt(body_pos(cal))}">',
            f'{sp}      {hinge("ankle_angle", side)}',
            f'{sp}      {inertial(cal)}',
            f'{sp}      <geom name="{cal}_bone" type="capsule" fromto="{fmt(heel)} {fmt(toe)}" size="0.025" class="bone"/>',
            *[f"{sp}      {s}" for s in sites[cal]],
            f"{sp}    </body>",
            f"{sp}  </body>",
            f"{sp}</body>",
        ]
        return lines

    torso_pos = body_pos("torso")
    xml = f"""<!-- H0918v3 (= sconegym H0918v2j) planar 9-DOF, 18-muscle human, written from the figures in
     envs/assets/h0918_figures.json by tools/make_h0918_xml.py. See docs/MODEL.md for every choice. -->
<mujoco model="h0918">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true">
    <lengthrange useexisting="true"/>
  </compiler>
  <option timestep="{TIMESTEP}" integrator="implicitfast" gravity="0 0 -9.80665"/>
  <size memory="4M"/>
  <visual>
    <global offwidth="1280" offheight="720"/>
    <quality shadowsize="2048"/>
  </visual>
  <default>
    <geom contype="0" conaffinity="0"/>
    <default class="bone"><geom rgba="0.85 0.8 0.7 1" group="1"/></default>
    <default class="foot_contact">
      <geom contype="1" conaffinity="0" condim="3" friction="{FRICTION} 0.005 0.0001"
            solref="{CONTACT_SOLREF}" solimp="{CONTACT_SOLIMP}" rgba="0.2 0.2 0.2 1"/>
    </default>
    <default class="muscle_site"><site size="0.005" rgba="0.7 0.1 0.1 1" group="3"/></default>
    <default class="muscle_path"><tendon width="0.006" rgba="0.75 0.15 0.15 1"/></default>
    <default class="muscle">
      <muscle ctrlrange="0 1" range="0.75 1.05" timeconst="{TAU_ACT} {TAU_DEACT}" lmin="{LMIN}" lmax="{LMAX}"
              vmax="{VMAX}" fpmax="{FPMAX}" fvmax="{FVMAX}"/>
    </default>
    <default class="joint_limit">
      <general gaintype="fixed" gainprm="0" biastype="affine" ctrlrange="0 1" group="4"/>
    </default>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.32 0.34 0.38" rgb2="0.42 0.44 0.48" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.05"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.65 0.8" rgb2="0.95 0.95 1" width="256" height="256"/>
  </asset>
  <worldbody>
    <light name="sun" directional="true" pos="0 -2 4" dir="0.2 0.6 -1" castshadow="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="0" conaffinity="1"
          friction="{FRICTION} 0.005 0.0001" solref="{CONTACT_SOLREF}" solimp="{CONTACT_SOLIMP}"/>
    <body name="pelvis" pos="0 0 0">
      <joint name="pelvis_tx" type="slide" axis="1 0 0"/>
      <joint name="pelvis_ty" type="slide" axis="0 0 1"/>
      <joint name="pelvis_tilt" type="hinge" axis="0 -1 0"/>
      {inertial("pelvis")}
      <geom name="pelvis_bone" type="capsule" fromto="-0.12 0 0 0.02 0 0" size="0.07" class="bone"/>
      {chr(10).join("      " + s for s in sites["pelvis"])}
      <body name="torso" pos="{fmt(torso_pos)}">
        {inertial("torso")}
        <geom name="torso_bone" type="capsule" fromto="0 0 0.05 0 0 0.5" size="0.1" class="bone"/>
        <geom name="head" type="sphere" pos="0 0 0.68" size="0.1" class="bone"/>
      </body>
{chr(10).join(leg("r", 6))}
{chr(10).join(leg("l", 6))}
    </body>
  </worldbody>
  <tendon>
{chr(10).join(tendons)}
  </tendon>
  <actuator>
{chr(10).join(actuators)}
{chr(10).join(limit_actuators("r") + limit_actuators("l"))}
  </actuator>
  <sensor>
{chr(10).join(f'    <jointlimitfrc name="hardlimit_{s}_{side}" joint="{s}_{side}"/>' for side in "rl" for s in SOFT_LIMITS)}
    <subtreecom name="com_pos" body="pelvis"/>
    <subtreelinvel name="com_vel" body="pelvis"/>
  </sensor>
</mujoco>
"""
    Path(out_path).write_text(xml)
    print(f"wrote {out_path}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "envs/assets/h0918_figures.json",
         sys.argv[2] if len(sys.argv) > 2 else "envs/assets/h0918.xml")
