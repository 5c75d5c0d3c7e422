"""The ROS 2 layer: servo and recorder nodes, the node runtime and the parameters they declare."""
