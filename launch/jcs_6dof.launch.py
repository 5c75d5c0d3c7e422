"""6-DOF arm, joint coordinate servo (3-19) on the six joint angles: bridge + servo (+ recorder).

    ros2 launch takegaki_control jcs_6dof.launch.py [record:=true] [bag_dir:=DIR]

The shipped ``config/params/jcs_6dof.yaml`` (bridge and servo sections) with
sim_arm.launch.py: the launch ends when the bridge's run does.
"""

from launch import LaunchDescription
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import PathJoinSubstitution
from launch_ros.substitutions import FindPackageShare

PACKAGE = 'takegaki_control'
#: The parameter file (config/params/).
PARAMS_FILE = 'jcs_6dof.yaml'
#: The launch file included (launch/).
INCLUDES = ('sim_arm.launch.py',)


def generate_launch_description():
    """sim_arm.launch.py with params_file set to jcs_6dof.yaml."""
    share = FindPackageShare(PACKAGE)
    return LaunchDescription([IncludeLaunchDescription(
        PythonLaunchDescriptionSource(PathJoinSubstitution([share, 'launch', INCLUDES[0]])),
        launch_arguments={
            'params_file': PathJoinSubstitution([share, 'config', 'params', PARAMS_FILE]),
        }.items())])
