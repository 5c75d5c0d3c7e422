# Sourced by the project's scripts: keep DDS on loopback and find the venv install.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export AMENT_PREFIX_PATH="$PWD/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export PATH="$PWD/.venv/bin:$PATH"
export MPLBACKEND=Agg
