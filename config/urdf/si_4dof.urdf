<?xml version="1.0"?>
<!--
  Simulation model "S.I" of Takegaki (1981), Fig. 6-1 and Table 6-1.

  Link 1 turns about the vertical axis (azimuth theta1); links 2-4 pitch about
  parallel horizontal axes. With every joint at zero the arm hangs straight
  down from the base origin, so theta2..theta4 (absolute link angles from the
  downward vertical) are theta2 = q2, theta3 = q2 + q3, theta4 = q2 + q3 + q4
  and the potential is V = -sum g_i cos(theta_i).

  Pitch axes are about -y so that a positive angle swings the link towards +x.
  Each link frame has z along the link, as Table 6-1 states its inertias.
  Centres of mass at mid-link (S_i = l_i / 2).

  Chosen here (not in the thesis):
  - link 1 Ixx = Iyy = 0.025 kg m^2: only I_z = 0.04 is given; link 1 turns
    only about z, so Ixx and Iyy never enter the dynamics, but PyBullet
    zeroes a tensor that violates the triangle inequality (needs >= 0.02).
  - continuous joints: the thesis simulation has no joint limits.
  - effort limits 200 N m: an ideal simulation, never binding in the thesis
    scenarios (peak static gravity torque is 30.6 N m at joint 2).
  - no joint damping or friction: the thesis integrates the rigid-body
    equations only.
  The hand reference point is the tip of link 4 (frame "hand").
-->
<robot name="si_4dof">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>

  <joint name="joint1" type="continuous">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="200.0" velocity="10.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.025" ixy="0" ixz="0" iyy="0.025" iyz="0" izz="0.04"/>
    </inertial>
  </link>

  <joint name="joint2" type="continuous">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit effort="200.0" velocity="10.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 -0.3" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.06" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.008"/>
    </inertial>
  </link>

  <joint name="joint3" type="continuous">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 -0.6" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit effort="200.0" velocity="10.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.0025"/>
    </inertial>
  </link>

  <joint name="joint4" type="continuous">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 -0.5" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit effort="200.0" velocity="10.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0 0 -0.15" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.001"/>
    </inertial>
  </link>

  <joint name="hand_joint" type="fixed">
    <parent link="link4"/>
    <child link="hand"/>
    <origin xyz="0 0 -0.3" rpy="0 0 0"/>
  </joint>
  <link name="hand">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
</robot>
