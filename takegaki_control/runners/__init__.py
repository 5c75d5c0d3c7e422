"""Ways to run a scenario: its file, in one process, over ROS 2, and back from a bag."""
