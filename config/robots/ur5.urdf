<?xml version="1.0"?>
<!--
  Universal Robots UR5, kinematics only (links and joints; no meshes, no inertias), with the
  manufacturer's standard DH parameters (DESIGN.md §3), the same numbers as
  SerialModel::ur5() and config/robots/ur5.toml:
    a     = (0, -0.425, -0.39225, 0, 0, 0) m
    alpha = (90, 0, 0, 90, -90, 0) deg
    d     = (0.089159, 0, 0, 0.10915, 0.09465, 0.0823) m
  Joint limits as there: +-360 deg (+-2*pi rad), 3.14 rad/s. Acceleration limits are not part
  of URDF 1.0: the loader takes them from its caller (15 rad/s^2 in ur5.toml). The effort values
  (N m) are informational and not used.

  Import with crates/kinematics/src/urdf.rs: base link `base_link`, tip link `tool0`.

  How the frames relate to DH. Standard DH writes the chain as
      A1 ... A6,  A_i = Rz(theta_i) . Tz(d_i) . Tx(a_i) . Rx(alpha_i),
  and joint i turns about z of DH frame i-1. Regrouped as
      Rz(theta_1) . [Tz(d1) Tx(a1) Rx(alpha1)] . Rz(theta_2) . [...] ... Rz(theta_6) . [Tz(d6) Tx(a6) Rx(alpha6)]
  every bracket is a fixed URDF <origin> (xyz = "a_i 0 d_i", rpy = "alpha_i 0 0": URDF applies
  the translation, then the rotation) and every Rz is a revolute joint about its frame's z axis.
  So:
    - base_link  = DH frame 0 (the robot base frame of SerialModel::ur5()).
    - The link after joint i (shoulder_link, upper_arm_link, forearm_link, wrist_1_link,
      wrist_2_link, wrist_3_link) has the frame of DH frame i-1 turned by theta_i about its z
      axis: same origin as DH frame i-1, z along joint i's axis. Joint i+1's origin is the
      bracket of link i, so that joint's frame is DH frame i.
    - tool0      = DH frame 6 (the flange), reached by a fixed joint carrying the last bracket
      (d6 = 0.0823 m along z; a6 = alpha6 = 0).
  Joint 1's origin is the identity: shoulder_link shares base_link's origin, not the usual
  shoulder height (d1 is in joint 2's origin). With q = theta (no joint offsets) the chain
  base_link -> tool0 is SerialModel::ur5() exactly; tests/urdf.rs checks it.
  Angles are written with 17 significant digits so that they read back as the f64 values of
  pi/2 and 2*pi.
-->
<robot name="ur5">
  <link name="base_link"/>
  <link name="shoulder_link"/>
  <link name="upper_arm_link"/>
  <link name="forearm_link"/>
  <link name="wrist_1_link"/>
  <link name="wrist_2_link"/>
  <link name="wrist_3_link"/>
  <link name="tool0"/>

  <!-- theta_1 about z of DH frame 0. -->
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853071795862" upper="6.2831853071795862" effort="150" velocity="3.14"/>
  </joint>

  <!-- Link 1: d1 = 0.089159, a1 = 0, alpha1 = 90 deg; then theta_2. -->
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0.089159" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853071795862" upper="6.2831853071795862" effort="150" velocity="3.14"/>
  </joint>

  <!-- Link 2: a2 = -0.425; then theta_3. -->
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853071795862" upper="6.2831853071795862" effort="150" velocity="3.14"/>
  </joint>

  <!-- Link 3: a3 = -0.39225; then theta_4. -->
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.39225 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853071795862" upper="6.2831853071795862" effort="28" velocity="3.14"/>
  </joint>

  <!-- Link 4: d4 = 0.10915, alpha4 = 90 deg; then theta_5. -->
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0 0.10915" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853071795862" upper="6.2831853071795862" effort="28" velocity="3.14"/>
  </joint>

  <!-- Link 5: d5 = 0.09465, alpha5 = -90 deg; then theta_6. -->
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.09465" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853071795862" upper="6.2831853071795862" effort="28" velocity="3.14"/>
  </joint>

  <!-- Link 6: d6 = 0.0823 to the flange, DH frame 6. -->
  <joint name="wrist_3_link-tool0_fixed_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="tool0"/>
    <origin xyz="0 0 0.0823" rpy="0 0 0"/>
  </joint>
</robot>
