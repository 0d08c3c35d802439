<!-- H0918v3 (= sconegym H0918v2j) planar 9-DOF, 18-muscle human, written from the figures in
     envs/assets/h0918_figures.json by tools/make_h0918_xml.py. See docs/MODEL.md for every choice. -->
<mujoco model="h0918">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true">
    <lengthrange useexisting="true"/>
  </compiler>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.80665"/>
  <size memory="4M"/>
  <visual>
    <global offwidth="1280" offheight="720"/>
    <quality shadowsize="2048"/>
  </visual>
  <default>
    <geom contype="0" conaffinity="0"/>
    <default class="bone"><geom rgba="0.85 0.8 0.7 1" group="1"/></default>
    <default class="foot_contact">
      <geom contype="1" conaffinity="0" condim="3" friction="0.9 0.005 0.0001"
            solref="0.03 1" solimp="0.2 0.95 0.03 0.5 2" rgba="0.2 0.2 0.2 1"/>
    </default>
    <default class="muscle_site"><site size="0.005" rgba="0.7 0.1 0.1 1" group="3"/></default>
    <default class="muscle_path"><tendon width="0.006" rgba="0.75 0.15 0.15 1"/></default>
    <default class="muscle">
      <muscle ctrlrange="0 1" range="0.75 1.05" timeconst="0.01 0.04" lmin="0.3" lmax="1.7"
              vmax="10.0" fpmax="0.4" fvmax="1.4"/>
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
          friction="0.9 0.005 0.0001" solref="0.03 1" solimp="0.2 0.95 0.03 0.5 2"/>
    <body name="pelvis" pos="0 0 0">
      <joint name="pelvis_tx" type="slide" axis="1 0 0"/>
      <joint name="pelvis_ty" type="slide" axis="0 0 1"/>
      <joint name="pelvis_tilt" type="hinge" axis="0 -1 0"/>
      <inertial pos="-0.0707 -0 0" mass="11.777" diaginertia="0.1028 0.0579 0.0871"/>
      <geom name="pelvis_bone" type="capsule" fromto="-0.12 0 0 0.02 0 0" size="0.07" class="bone"/>
            <site name="hamstrings_r_p0" pos="-0.12596 -0.06944 -0.10257" class="muscle_site"/>
      <site name="glut_max_r_p0" pos="-0.1349 -0.0563 0.0176" class="muscle_site"/>
      <site name="glut_max_r_p1" pos="-0.1376 -0.0914 -0.052" class="muscle_site"/>
      <site name="iliopsoas_r_p0" pos="-0.0647 -0.0289 0.0887" class="muscle_site"/>
      <site name="iliopsoas_r_p1" pos="-0.03 -0.076 -0.01" class="muscle_site"/>
      <site name="rect_fem_r_p0" pos="-0.0295 -0.0968 -0.0311" class="muscle_site"/>
      <site name="hamstrings_l_p0" pos="-0.12596 0.06944 -0.10257" class="muscle_site"/>
      <site name="glut_max_l_p0" pos="-0.1349 0.0563 0.0176" class="muscle_site"/>
      <site name="glut_max_l_p1" pos="-0.1376 0.0914 -0.052" class="muscle_site"/>
      <site name="iliopsoas_l_p0" pos="-0.0647 0.0289 0.0887" class="muscle_site"/>
      <site name="iliopsoas_l_p1" pos="-0.03 0.076 -0.01" class="muscle_site"/>
      <site name="rect_fem_l_p0" pos="-0.0295 0.0968 -0.0311" class="muscle_site"/>
      <body name="torso" pos="-0.1007 -0 0.0815">
        <inertial pos="-0.03 -0 0.32" mass="34.2366" diaginertia="1.4745 1.4314 0.7555"/>
        <geom name="torso_bone" type="capsule" fromto="0 0 0.05 0 0 0.5" size="0.1" class="bone"/>
        <geom name="head" type="sphere" pos="0 0 0.68" size="0.1" class="bone"/>
      </body>
      <body name="femur_r" pos="-0.0707 -0.0835 -0.0661">
        <joint name="hip_flexion_r" type="hinge" axis="0 -1 0" range="-0.9599310886 2.530727415"/>
        <inertial pos="0 -0 -0.17" mass="9.3014" diaginertia="0.1339 0.1412 0.0351"/>
        <geom name="femur_r_bone" type="capsule" fromto="0 0 0 0 -0 -0.396" size="0.04" class="bone"/>
        <site name="bifemsh_r_p0" pos="0.005 -0.0234 -0.2111" class="muscle_site"/>
        <site name="glut_max_r_p2" pos="-0.0426 -0.0293 -0.053" class="muscle_site"/>
        <site name="glut_max_r_p3" pos="-0.0156 -0.0419 -0.1016" class="muscle_site"/>
        <site name="iliopsoas_r_p2" pos="0.033 -0.0038 -0.035" class="muscle_site"/>
        <site name="iliopsoas_r_p3" pos="-0.0188 -0.0104 -0.0597" class="muscle_site"/>
        <site name="rect_fem_r_p1" pos="0.038 -0.004 -0.34" class="muscle_site"/>
        <site name="vasti_r_p0" pos="0.029 -0.031 -0.1924" class="muscle_site"/>
        <site name="vasti_r_p1" pos="0.038 -0.007 -0.34" class="muscle_site"/>
        <site name="gastroc_r_p0" pos="-0.02 0.024 -0.388" class="muscle_site"/>
        <body name="tibia_r" pos="0 -0 -0.396">
          <joint name="knee_angle_r" type="hinge" axis="0 -1 0" range="-2.530727415 0.1745329252"/>
          <inertial pos="0 -0 -0.1867" mass="3.7075" diaginertia="0.0504 0.0511 0.0051"/>
          <geom name="tibia_r_bone" type="capsule" fromto="0 0 0 0 -0 -0.43" size="0.035" class="bone"/>
          <site name="hamstrings_r_p1" pos="-0.028 -0.02943 -0.02" class="muscle_site"/>
          <site name="hamstrings_r_p2" pos="-0.021 -0.0343 -0.04" class="muscle_site"/>
          <site name="bifemsh_r_p1" pos="-0.028 -0.02943 -0.02" class="muscle_site"/>
          <site name="bifemsh_r_p2" pos="-0.021 -0.0343 -0.04" class="muscle_site"/>
          <site name="rect_fem_r_p2" pos="0.038 -0.0018 0.025" class="muscle_site"/>
          <site name="vasti_r_p2" pos="0.038 -0.0018 0.025" class="muscle_site"/>
          <site name="soleus_r_p0" pos="-0.0024 -0.0071 -0.1533" class="muscle_site"/>
          <site name="tib_ant_r_p0" pos="0.0179 -0.0115 -0.1624" class="muscle_site"/>
          <site name="tib_ant_r_p1" pos="0.0329 0.0177 -0.3951" class="muscle_site"/>
          <body name="calcn_r" pos="0 -0 -0.43">
            <joint name="ankle_angle_r" type="hinge" axis="0 -1 0" range="-1.483529864 0.872664626"/>
            <inertial pos="0.05123 -0.00792 -0.01195" mass="1.25" diaginertia="0.0014 0.0041 0.0039"/>
            <geom name="calcn_r_bone" type="capsule" fromto="-0.03377 -0.00292 -0.02695 0.13623 -0.00792 -0.02695" size="0.025" class="bone"/>
            <site name="gastroc_r_p1" pos="-0.04377 -0.00262 -0.01095" class="muscle_site"/>
            <site name="soleus_r_p1" pos="-0.04377 -0.00262 -0.01095" class="muscle_site"/>
            <site name="tib_ant_r_p2" pos="0.06783 0.02258 -0.02415" class="muscle_site"/>
            <geom name="r_heel" type="sphere" size="0.03" pos="-0.03377 -0.00292 -0.02695" class="foot_contact"/>
            <geom name="r_toe" type="sphere" size="0.03" pos="0.13623 -0.00792 -0.02695" class="foot_contact"/>
          </body>
        </body>
      </body>
      <body name="femur_l" pos="-0.0707 0.0835 -0.0661">
        <joint name="hip_flexion_l" type="hinge" axis="0 -1 0" range="-0.9599310886 2.530727415"/>
        <inertial pos="0 -0 -0.17" mass="9.3014" diaginertia="0.1339 0.1412 0.0351"/>
        <geom name="femur_l_bone" type="capsule" fromto="0 0 0 0 -0 -0.396" size="0.04" class="bone"/>
        <site name="bifemsh_l_p0" pos="0.005 0.0234 -0.2111" class="muscle_site"/>
        <site name="glut_max_l_p2" pos="-0.0426 0.0293 -0.053" class="muscle_site"/>
        <site name="glut_max_l_p3" pos="-0.0156 0.0419 -0.1016" class="muscle_site"/>
        <site name="iliopsoas_l_p2" pos="0.033 0.0038 -0.035" class="muscle_site"/>
        <site name="iliopsoas_l_p3" pos="-0.0188 0.0104 -0.0597" class="muscle_site"/>
        <site name="rect_fem_l_p1" pos="0.038 0.004 -0.34" class="muscle_site"/>
        <site name="vasti_l_p0" pos="0.029 0.031 -0.1924" class="muscle_site"/>
        <site name="vasti_l_p1" pos="0.038 0.007 -0.34" class="muscle_site"/>
        <site name="gastroc_l_p0" pos="-0.02 -0.024 -0.388" class="muscle_site"/>
        <body name="tibia_l" pos="0 -0 -0.396">
          <joint name="knee_angle_l" type="hinge" axis="0 -1 0" range="-2.530727415 0.1745329252"/>
          <inertial pos="0 -0 -0.1867" mass="3.7075" diaginertia="0.0504 0.0511 0.0051"/>
          <geom name="tibia_l_bone" type="capsule" fromto="0 0 0 0 -0 -0.43" size="0.035" class="bone"/>
          <site name="hamstrings_l_p1" pos="-0.028 0.02943 -0.02" class="muscle_site"/>
          <site name="hamstrings_l_p2" pos="-0.021 0.0343 -0.04" class="muscle_site"/>
          <site name="bifemsh_l_p1" pos="-0.028 0.02943 -0.02" class="muscle_site"/>
          <site name="bifemsh_l_p2" pos="-0.021 0.0343 -0.04" class="muscle_site"/>
          <site name="rect_fem_l_p2" pos="0.038 0.0018 0.025" class="muscle_site"/>
          <site name="vasti_l_p2" pos="0.038 0.0018 0.025" class="muscle_site"/>
          <site name="soleus_l_p0" pos="-0.0024 0.0071 -0.1533" class="muscle_site"/>
          <site name="tib_ant_l_p0" pos="0.0179 0.0115 -0.1624" class="muscle_site"/>
          <site name="tib_ant_l_p1" pos="0.0329 -0.0177 -0.3951" class="muscle_site"/>
          <body name="calcn_l" pos="0 -0 -0.43">
            <joint name="ankle_angle_l" type="hinge" axis="0 -1 0" range="-1.483529864 0.872664626"/>
            <inertial pos="0.05123 0.00792 -0.01195" mass="1.25" diaginertia="0.0014 0.0041 0.0039"/>
            <geom name="calcn_l_bone" type="capsule" fromto="-0.03377 0.00292 -0.02695 0.13623 0.00792 -0.02695" size="0.025" class="bone"/>
            <site name="gastroc_l_p1" pos="-0.04377 0.00262 -0.01095" class="muscle_site"/>
            <site name="soleus_l_p1" pos="-0.04377 0.00262 -0.01095" class="muscle_site"/>
            <site name="tib_ant_l_p2" pos="0.06783 -0.02258 -0.02415" class="muscle_site"/>
            <geom name="l_heel" type="sphere" size="0.03" pos="-0.03377 0.00292 -0.02695" class="foot_contact"/>
            <geom name="l_toe" type="sphere" size="0.03" pos="0.13623 0.00792 -0.02695" class="foot_contact"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon>
    <spatial name="hamstrings_r" class="muscle_path"><site site="hamstrings_r_p0"/><site site="hamstrings_r_p1"/><site site="hamstrings_r_p2"/></spatial>
    <spatial name="bifemsh_r" class="muscle_path"><site site="bifemsh_r_p0"/><site site="bifemsh_r_p1"/><site site="bifemsh_r_p2"/></spatial>
    <spatial name="glut_max_r" class="muscle_path"><site site="glut_max_r_p0"/><site site="glut_max_r_p1"/><site site="glut_max_r_p2"/><site site="glut_max_r_p3"/></spatial>
    <spatial name="iliopsoas_r" class="muscle_path"><site site="iliopsoas_r_p0"/><site site="iliopsoas_r_p1"/><site site="iliopsoas_r_p2"/><site site="iliopsoas_r_p3"/></spatial>
    <spatial name="rect_fem_r" class="muscle_path"><site site="rect_fem_r_p0"/><site site="rect_fem_r_p1"/><site site="rect_fem_r_p2"/></spatial>
    <spatial name="vasti_r" class="muscle_path"><site site="vasti_r_p0"/><site site="vasti_r_p1"/><site site="vasti_r_p2"/></spatial>
    <spatial name="gastroc_r" class="muscle_path"><site site="gastroc_r_p0"/><site site="gastroc_r_p1"/></spatial>
    <spatial name="soleus_r" class="muscle_path"><site site="soleus_r_p0"/><site site="soleus_r_p1"/></spatial>
    <spatial name="tib_ant_r" class="muscle_path"><site site="tib_ant_r_p0"/><site site="tib_ant_r_p1"/><site site="tib_ant_r_p2"/></spatial>
    <spatial name="hamstrings_l" class="muscle_path"><site site="hamstrings_l_p0"/><site site="hamstrings_l_p1"/><site site="hamstrings_l_p2"/></spatial>
    <spatial name="bifemsh_l" class="muscle_path"><site site="bifemsh_l_p0"/><site site="bifemsh_l_p1"/><site site="bifemsh_l_p2"/></spatial>
    <spatial name="glut_max_l" class="muscle_path"><site site="glut_max_l_p0"/><site site="glut_max_l_p1"/><site site="glut_max_l_p2"/><site site="glut_max_l_p3"/></spatial>
    <spatial name="iliopsoas_l" class="muscle_path"><site site="iliopsoas_l_p0"/><site site="iliopsoas_l_p1"/><site site="iliopsoas_l_p2"/><site site="iliopsoas_l_p3"/></spatial>
    <spatial name="rect_fem_l" class="muscle_path"><site site="rect_fem_l_p0"/><site site="rect_fem_l_p1"/><site site="rect_fem_l_p2"/></spatial>
    <spatial name="vasti_l" class="muscle_path"><site site="vasti_l_p0"/><site site="vasti_l_p1"/><site site="vasti_l_p2"/></spatial>
    <spatial name="gastroc_l" class="muscle_path"><site site="gastroc_l_p0"/><site site="gastroc_l_p1"/></spatial>
    <spatial name="soleus_l" class="muscle_path"><site site="soleus_l_p0"/><site site="soleus_l_p1"/></spatial>
    <spatial name="tib_ant_l" class="muscle_path"><site site="tib_ant_l_p0"/><site site="tib_ant_l_p1"/><site site="tib_ant_l_p2"/></spatial>
  </tendon>
  <actuator>
    <muscle name="hamstrings_r" tendon="hamstrings_r" class="muscle" force="2540.996389" lengthrange="0.3907042929 0.41938601"/>
    <muscle name="bifemsh_r" tendon="bifemsh_r" class="muscle" force="785.540445" lengthrange="0.1758256633 0.2081559287"/>
    <muscle name="glut_max_r" tendon="glut_max_r" class="muscle" force="1803.733331" lengthrange="0.2201843209 0.2638580492"/>
    <muscle name="iliopsoas_r" tendon="iliopsoas_r" class="muscle" force="2118.258714" lengthrange="0.2294724539 0.2604614355"/>
    <muscle name="rect_fem_r" tendon="rect_fem_r" class="muscle" force="1134.767782" lengthrange="0.4001580462 0.4222612647"/>
    <muscle name="vasti_r" tendon="vasti_r" class="muscle" force="4516.04967" lengthrange="0.197345651 0.2270439114"/>
    <muscle name="gastroc_r" tendon="gastroc_r" class="muscle" force="2207.625221" lengthrange="0.4216803501 0.4367524902"/>
    <muscle name="soleus_r" tendon="soleus_r" class="muscle" force="3124.861537" lengthrange="0.2770561935 0.2886786709"/>
    <muscle name="tib_ant_r" tendon="tib_ant_r" class="muscle" force="1556.874998" lengthrange="0.2935072335 0.313710127"/>
    <muscle name="hamstrings_l" tendon="hamstrings_l" class="muscle" force="2540.996389" lengthrange="0.3907042929 0.41938601"/>
    <muscle name="bifemsh_l" tendon="bifemsh_l" class="muscle" force="785.540445" lengthrange="0.1758256633 0.2081559287"/>
    <muscle name="glut_max_l" tendon="glut_max_l" class="muscle" force="1803.733331" lengthrange="0.2201843209 0.2638580492"/>
    <muscle name="iliopsoas_l" tendon="iliopsoas_l" class="muscle" force="2118.258714" lengthrange="0.2294724539 0.2604614355"/>
    <muscle name="rect_fem_l" tendon="rect_fem_l" class="muscle" force="1134.767782" lengthrange="0.4001580462 0.4222612647"/>
    <muscle name="vasti_l" tendon="vasti_l" class="muscle" force="4516.04967" lengthrange="0.197345651 0.2270439114"/>
    <muscle name="gastroc_l" tendon="gastroc_l" class="muscle" force="2207.625221" lengthrange="0.4216803501 0.4367524902"/>
    <muscle name="soleus_l" tendon="soleus_l" class="muscle" force="3124.861537" lengthrange="0.2770561935 0.2886786709"/>
    <muscle name="tib_ant_l" tendon="tib_ant_l" class="muscle" force="1556.874998" lengthrange="0.2935072335 0.313710127"/>
    <general name="limit_lo_hip_flexion_r" joint="hip_flexion_r" class="joint_limit" biasprm="-261.7993878 -500 -0" forcerange="0 1e6"/>
    <general name="limit_hi_hip_flexion_r" joint="hip_flexion_r" class="joint_limit" biasprm="1047.197551 -500 -0" forcerange="-1e6 0"/>
    <general name="limit_lo_knee_angle_r" joint="knee_angle_r" class="joint_limit" biasprm="-240.0009236 -114.592 -2.86479" forcerange="0 1e6"/>
    <general name="limit_hi_knee_angle_r" joint="knee_angle_r" class="joint_limit" biasprm="-10.00003848 -114.592 -2.86479" forcerange="-1e6 0"/>
    <general name="limit_lo_ankle_angle_r" joint="ankle_angle_r" class="joint_limit" biasprm="-523.5987756 -500 -0" forcerange="0 1e6"/>
    <general name="limit_hi_ankle_angle_r" joint="ankle_angle_r" class="joint_limit" biasprm="218.1661565 -500 -0" forcerange="-1e6 0"/>
    <general name="limit_lo_hip_flexion_l" joint="hip_flexion_l" class="joint_limit" biasprm="-261.7993878 -500 -0" forcerange="0 1e6"/>
    <general name="limit_hi_hip_flexion_l" joint="hip_flexion_l" class="joint_limit" biasprm="1047.197551 -500 -0" forcerange="-1e6 0"/>
    <general name="limit_lo_knee_angle_l" joint="knee_angle_l" class="joint_limit" biasprm="-240.0009236 -114.592 -2.86479" forcerange="0 1e6"/>
    <general name="limit_hi_knee_angle_l" joint="knee_angle_l" class="joint_limit" biasprm="-10.00003848 -114.592 -2.86479" forcerange="-1e6 0"/>
    <general name="limit_lo_ankle_angle_l" joint="ankle_angle_l" class="joint_limit" biasprm="-523.5987756 -500 -0" forcerange="0 1e6"/>
    <general name="limit_hi_ankle_angle_l" joint="ankle_angle_l" class="joint_limit" biasprm="218.1661565 -500 -0" forcerange="-1e6 0"/>
  </actuator>
  <sensor>
    <jointlimitfrc name="hardlimit_hip_flexion_r" joint="hip_flexion_r"/>
    <jointlimitfrc name="hardlimit_knee_angle_r" joint="knee_angle_r"/>
    <jointlimitfrc name="hardlimit_ankle_angle_r" joint="ankle_angle_r"/>
    <jointlimitfrc name="hardlimit_hip_flexion_l" joint="hip_flexion_l"/>
    <jointlimitfrc name="hardlimit_knee_angle_l" joint="knee_angle_l"/>
    <jointlimitfrc name="hardlimit_ankle_angle_l" joint="ankle_angle_l"/>
    <subtreecom name="com_pos" body="pelvis"/>
    <subtreelinvel name="com_vel" body="pelvis"/>
  </sensor>
</mujoco>
