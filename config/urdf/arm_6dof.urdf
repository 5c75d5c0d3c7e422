<?xml version="1.0"?>
<!--
  6-DOF experimental arm of Takegaki (1981): Fig. 1-1, Table 7-1, Appendix A.

  Anthropomorphic, 0.95 m long, about 10 kg, DC motors with current-controlled
  amplifiers. Joint axes in the link frames: joints 1, 4, 6 about x; joint 2
  about y; joints 3, 5 about z. Link i runs from joint i to joint i+1 along
  -z of its frame, so with every joint at zero all links hang straight down
  from the base origin. Gravity is -z. Masses and inertias from Table 7-1.

  Chosen here (not in the thesis):
  - l6 = 0.128 m (the hand), so that the links add up to the stated 0.95 m.
    The hand reference point is (0, 0, -l6) beyond joint 6 (frame "hand").
  - centres of mass at mid-link.
  - links 3 and 5: Table 7-1 gives I_z (0.02, 0.01) larger than I_x + I_y,
    which no rigid body has (the figure likely includes the reflected motor
    and gear inertia about the joint axis). I_z is kept; I_x = I_y are raised
    to 0.011 and 0.0055 so the tensor is physical (PyBullet zeroes it
    otherwise). Gravity and kinematics do not depend on inertias.
  - joint limits +-2.6 rad (about +-150 deg) on every joint, velocity limits
    3 rad/s.
  - effort limits 60, 60, 20, 20, 5, 5 N m: about 1.5x the largest static
    gravity torque of each joint group (41.7 N m at the shoulder with the arm
    horizontal, 7.9 N m at the elbow, 1.0 N m at the wrist), rounded up.
  - no joint damping or friction in the URDF: the bridge emulates the
    amplifier, friction and backlash itself, switchable per run.
-->
<robot name="arm_6dof">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.6" upper="2.6" effort="60" velocity="3.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 -0.075" rpy="0 0 0"/>
      <mass value="2.15"/>
      <inertia ixx="0.0051" ixy="0" ixz="0" iyy="0.0032" iyz="0" izz="0.0045"/>
    </inertial>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 -0.15" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="2.6" effort="60" velocity="3.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 -0.09" rpy="0 0 0"/>
      <mass value="1.79"/>
      <inertia ixx="0.017" ixy="0" ixz="0" iyy="0.018" iyz="0" izz="0.0013"/>
    </inertial>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 -0.18" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="20" velocity="3.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0 0 -0.096" rpy="0 0 0"/>
      <mass value="2.12"/>
      <inertia ixx="0.011" ixy="0" ixz="0" iyy="0.011" iyz="0" izz="0.02"/>
    </inertial>
  </link>

  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 -0.192" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.6" upper="2.6" effort="20" velocity="3.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0 0 -0.0725" rpy="0 0 0"/>
      <mass value="1.67"/>
      <inertia ixx="0.0065" ixy="0" ixz="0" iyy="0.0055" iyz="0" izz="0.0015"/>
    </inertial>
  </link>

  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 -0.145" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="5" velocity="3.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="link5">
    <inertial>
      <origin xyz="0 0 -0.0775" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0055" ixy="0" ixz="0" iyy="0.0055" iyz="0" izz="0.01"/>
    </inertial>
  </link>

  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 -0.155" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.6" upper="2.6" effort="5" velocity="3.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="link6">
    <inertial>
      <origin xyz="0 0 -0.064" rpy="0 0 0"/>
      <mass value="1.58"/>
      <inertia ixx="0.0012" ixy="0" ixz="0" iyy="0.0012" iyz="0" izz="0.0015"/>
    </inertial>
  </link>

  <joint name="hand_joint" type="fixed">
    <parent link="link6"/>
    <child link="hand"/>
    <origin xyz="0 0 -0.128" rpy="0 0 0"/>
  </joint>
  <link name="hand">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
</robot>
