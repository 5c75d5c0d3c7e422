<?xml version="1.0"?>
<!--
  The crank of Takegaki (1981) section 7.4(3): a horizontal crank of radius
  0.175 m turning about the vertical axis through its centre, with its own
  potentiometer (joint "crank"). The hand holds the handle at the tip.

  Chosen here: crank arm 0.3 kg, handle 0.1 kg, a light viscous damping of
  0.05 N m s/rad standing for the bearing. Other radii: the bridge builds the
  same description for any radius (sim_bridge.crank_urdf), this file is the
  thesis's 0.175 m.
-->
<robot name="crank">
  <link name="crank_base">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="crank" type="continuous">
    <parent link="crank_base"/>
    <child link="crank_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <dynamics damping="0.05" friction="0.0"/>
  </joint>
  <link name="crank_arm">
    <inertial>
      <origin xyz="0.0875 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0008" iyz="0" izz="0.0008"/>
    </inertial>
  </link>
  <joint name="handle_joint" type="fixed">
    <parent link="crank_arm"/>
    <child link="handle"/>
    <origin xyz="0.175 0 0" rpy="0 0 0"/>
  </joint>
  <link name="handle">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="0.00005" ixy="0" ixz="0" iyy="0.00005" iyz="0" izz="0.00001"/>
    </inertial>
  </link>
</robot>
