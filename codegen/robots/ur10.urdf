<?xml version="1.0"?>
<!-- tfa-kinematics-hash: calib_874283864dfce025 -->
<!--
  Universal Robots UR10, kinematics only (no visual, collision or inertial
  data), derived from the published UR10 DH parameters:

      row i  theta_i  d_i [m]    a_i [m]   alpha_i [rad]
      1      q1       0.1273     0          pi/2
      2      q2       0          -0.612     0
      3      q3       0          -0.5723    0
      4      q4       0.163941   0          pi/2
      5      q5       0.1157     0          -pi/2
      6      q6       0.0922     0          0

  Construction: the pose of tool0 in base_link equals the standard DH
  product T = prod_i Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i) with
  theta_i = q_i (no joint offsets), for every q. Every joint rotates about
  the z axis of its child link (axis 0 0 1) and, since Rz and Tz commute,
  - shoulder_pan_joint origin = Tz(d1);
  - the origin of joint i+1 = Tx(a_i) Rx(alpha_i) Tz(d_{i+1}) (the rest of
    DH row i followed by the translation of row i+1), which in URDF terms
    (R = Rz(yaw) Ry(pitch) Rx(roll)) is
      xyz = (a_i, -sin(alpha_i) d_{i+1}, cos(alpha_i) d_{i+1}),
      rpy = (alpha_i, 0, 0);
    cos(pi/2) d is written as 0 (its float value is ~7e-18);
  - the fixed tool0 joint = Tx(a6) Rx(alpha6) = identity: tool0 is the
    flange frame (DH frame 6).
  Angles are round-trip float literals (1.5707963267948966 = pi/2).

  base_link is DH frame 0, i.e. the frame of the UR controller's base
  coordinates. `base` is kept for compatibility with ROS-Industrial's
  ur_description; there base_link is rotated by pi about z with respect to
  the controller's base frame, here it is not, so base = base_link.

  The first comment records the kinematics hash of these nominal DH rows
  (tfa_runtime::ur::KinematicsInfo::UR10_NOMINAL.hash(), see the README's
  "Calibration"): tfa-run refuses a robot whose factory calibration
  differs unless the mismatch is allowed (allow-calibration-mismatch).

  Limits as UR publishes them for the UR10: +-2 pi for every joint;
  120 deg/s (2.0944 rad/s) for shoulder_pan and shoulder_lift, 180 deg/s
  (3.1416 rad/s) for elbow and the wrists; effort 330, 330, 150, 56, 56,
  56 N m.
-->
<robot name="ur10">
  <link name="base_link"/>
  <link name="shoulder_link"/>
  <link name="upper_arm_link"/>
  <link name="forearm_link"/>
  <link name="wrist_1_link"/>
  <link name="wrist_2_link"/>
  <link name="wrist_3_link"/>
  <link name="tool0"/>
  <link name="base"/>

  <!-- Tz(d1) -->
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.1273" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="2.0944" effort="330"/>
  </joint>

  <!-- Tx(a1 = 0) Rx(alpha1 = pi/2) Tz(d2 = 0) -->
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="2.0944" effort="330"/>
  </joint>

  <!-- Tx(a2 = -0.612) Rx(alpha2 = 0) Tz(d3 = 0) -->
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.612 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.1416" effort="150"/>
  </joint>

  <!-- Tx(a3 = -0.5723) Rx(alpha3 = 0) Tz(d4 = 0.163941) -->
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.5723 0 0.163941" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.1416" effort="56"/>
  </joint>

  <!-- Tx(a4 = 0) Rx(alpha4 = pi/2) Tz(d5 = 0.1157) -->
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 -0.1157 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.1416" effort="56"/>
  </joint>

  <!-- Tx(a5 = 0) Rx(alpha5 = -pi/2) Tz(d6 = 0.0922) -->
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0.0922 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.1416" effort="56"/>
  </joint>

  <!-- Tx(a6 = 0) Rx(alpha6 = 0): the flange frame -->
  <joint name="wrist_3_link-tool0_fixed_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <joint name="base_link-base_fixed_joint" type="fixed">
    <parent link="base_link"/>
    <child link="base"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
</robot>
