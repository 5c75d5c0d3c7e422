"""The robot model (thesis ch. 2): URDF reader, chain kernel, kinematics, gravity, Jacobians."""
