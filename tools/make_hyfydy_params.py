"""Write topologies/h0918_rs2.hyfydy.params.json: SCONE's Hyfydy-optimized RS2 values (H0918GaitRS2Hfd4.par).

The figures are the "optimized" column of SCONE's H0918GaitRS2Hfd4.par (docs/MODEL.md, "The RS2 controller and its optimized values") (SCONE labels, SCONE's DofReflex sign;
the language's trunk PD is the paper's sign, so KP, KV become kp = −KP, kd = −KV). They are a starting point for
`reflexdsl optimize --init`, not a walking solution in MuJoCo.
"""

import reflexdsl

VALUES = {  # SCONE label: optimized value
    "stance_load_threshold": 0.281687,
    "S11111.tib_ant.KL": 0.6486, "S11111.tib_ant.L0": 0.5388, "S11111.tib_ant.KF": 0.486,
    "S11111.soleus.KL": 0.7085, "S11111.soleus.L0": 0.8522, "S11111.soleus.KF": 0.8759,
    "S11111.gastroc.KL": 0.4595, "S11111.gastroc.L0": 0.729, "S11111.gastroc.KF": 0.8216,
    "S11111.tib_ant-soleus.KL": -0.05329, "S11111.tib_ant-soleus.KF": -0.9207,
    "S11111.tib_ant-gastroc.KL": -0.01808, "S11111.tib_ant-gastroc.KF": -0.7015,
    "S11111.soleus-tib_ant.KF": -0.6838, "S11111.gastroc-tib_ant.KF": -0.6671,
    "S00011.vasti.KL": 1.742, "S00011.vasti.L0": 0.6162, "S00011.vasti.KF": 0.8214,
    "S00011.iliopsoas.KL": 2.19, "S00011.iliopsoas.L0": 0.9023,
    "S00011.rect_fem.KL": 0.1653, "S00011.rect_fem.L0": 0.45,
    "S00011.hamstrings.KL": 0.7438, "S00011.hamstrings.L0": 0.7391,
    "S00011.bifemsh.KF": 0.1623, "S00011.glut_max.KL": 0.4894, "S00011.glut_max.L0": 1.067,
    "S11100.iliopsoas.KL": 0.9875, "S11100.iliopsoas.L0": 0.6801,
    "S11100.rect_fem.KL": 0.5243, "S11100.rect_fem.L0": 1.335,
    "S11100.iliopsoas-hamstrings.KL": -2.843, "S11100.iliopsoas-hamstrings.L0": 0.6794,
    "S11100.hamstrings.KL": 0.2477, "S11100.hamstrings.L0": 1.191,
    "S11100.bifemsh.KF": 0.2376, "S11100.glut_max.KL": 0.913, "S11100.glut_max.L0": 0.843,
}
DOF_REFLEX = {  # SCONE DofReflex (KP, KV) -> our pd(kp = −KP, kd = −KV)
    ("st", "hamstrings"): (1.221, 0.2255), ("st", "glut_max"): (0.9619, None), ("st", "rect_fem"): (-1.112, -0.02364),
    ("sw", "iliopsoas"): (1.715, 0.2851),
}
INIT_OFFSETS = {"pelvis_tilt": -0.02392, "hip_flexion_r": 0.001502, "knee_angle_r": 0.02695,
                "ankle_angle_r": -0.008939, "hip_flexion_l": 0.04942, "knee_angle_l": -0.007103,
                "ankle_angle_l": -0.05302}


def main(out="topologies/h0918_rs2.hyfydy.params.json"):
    topo = reflexdsl.load("topologies/h0918_rs2.reflex")
    kernel = reflexdsl.compile(topo)
    values = dict(zip(kernel.param_names, kernel.params, strict=True))
    for label, value in VALUES.items():
        values[kernel.param_names[kernel.param_index(label)]] = value
    for (group, target), (kp, kv) in DOF_REFLEX.items():
        values[f"{group}.{target}<-trunk.KP"] = -kp
        if kv is not None:
            values[f"{group}.{target}<-trunk.KD"] = -kv
    reflexdsl.write_params(out, topo, values=values, extra={
        "source": "SCONE H0918GaitRS2Hfd4.par (Hyfydy, H0918v3; scone-core scenarios/Examples3/init), see docs/MODEL.md",
        "init_offsets": INIT_OFFSETS, "pelvis_height_offset": 0.0})
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
