"""The simulated arm: PyBullet bridge, servo and (``record:=true``) the MCAP recorder.

    ros2 launch takegaki_control sim_arm.launch.py params_file:=PATH [record:=true]

``params_file`` holds a ``bridge`` and a ``servo`` section (the shipped
``config/params/*.yaml`` do: the arm, its initial positions, the gains and
the bridge's ``duration_s``). The bridge publishes ``/clock``; the servo and
the recorder run on it (``use_sim_time``). When the bridge exits (after
``duration_s`` of sim time, or on an error) the whole launch shuts down,
which stops the servo and finalises the recorder's bag; so does a servo that
exits (refused parameters), which would otherwise leave the bridge waiting.
"""

import time

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

PACKAGE = 'takegaki_control'
#: Default parameter file (config/params/).
PARAMS_FILE = 'cacs_si.yaml'
#: The executables this launch file starts (lib/takegaki_control/).
EXECUTABLES = ('bridge', 'servo', 'recorder')


def generate_launch_description():
    """Bridge + servo (+ recorder), shut down when the bridge or the servo exits."""
    params_file = LaunchConfiguration('params_file')
    use_sim_time = LaunchConfiguration('use_sim_time')
    record = LaunchConfiguration('record')
    # The bridge starts stepping once this many nodes subscribe to /joint_states.
    subscribers = PythonExpression(["2 if '", record, "'.lower() == 'true' else 1"])
    bridge = Node(package=PACKAGE, executable='bridge', name='bridge', output='screen',
                  parameters=[params_file, {'wait_for_subscribers': subscribers}])
    servo = Node(package=PACKAGE, executable='servo', name='servo', output='screen',
                 parameters=[params_file, {'use_sim_time': use_sim_time}])
    recorder = Node(package=PACKAGE, executable='recorder', name='recorder', output='screen',
                    parameters=[{'output_dir': LaunchConfiguration('bag_dir'),
                                 'use_sim_time': use_sim_time}],
                    condition=IfCondition(record))
    default_params = PathJoinSubstitution(
        [FindPackageShare(PACKAGE), 'config', 'params', PARAMS_FILE])
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='ROS parameter file with bridge and servo sections'),
        DeclareLaunchArgument('use_sim_time', default_value='true',
                              description="servo and recorder on the bridge's /clock"),
        DeclareLaunchArgument('record', default_value='false',
                              description='also run the recorder (rosbag2, MCAP)'),
        DeclareLaunchArgument('bag_dir',
                              default_value=time.strftime('takegaki_%Y_%m_%d-%H_%M_%S'),
                              description='bag directory the recorder creates'),
        recorder,
        servo,
        bridge,
        RegisterEventHandler(OnProcessExit(
            target_action=bridge,
            on_exit=[EmitEvent(event=Shutdown(reason='the bridge exited'))])),
        # A servo that exits (refused parameters, a crash) would leave the bridge waiting.
        RegisterEventHandler(OnProcessExit(
            target_action=servo,
            on_exit=[EmitEvent(event=Shutdown(reason='the servo exited'))])),
    ])
