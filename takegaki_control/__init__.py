"""takegaki_control: task-space feedback control with gravity compensation.

Takegaki and Arimoto (1981). The core here imports without rclpy: robot
model, task coordinates, control laws, references, adaptation and analysis.
The ROS 2 nodes are thin adapters in ``*_node`` modules.
"""

from takegaki_control.errors import (ConfigError, ConfigTypeError, InputError, ModelError,
                                     TakegakiError)
from takegaki_control.kinematics import Kinematics
from takegaki_control.robot_model import RobotModel
from takegaki_control.task import (Cylindrical, HandOrientation, HandPosition, JointCoordinate,
                                   LinearJointMap, MeasuredCrankAngle, preset_components,
                                   TaskCoordinate, TaskSpace)

__all__ = [
    'ConfigError', 'ConfigTypeError', 'Cylindrical', 'HandOrientation', 'HandPosition',
    'InputError', 'JointCoordinate', 'Kinematics', 'LinearJointMap', 'MeasuredCrankAngle',
    'ModelError', 'RobotModel', 'TakegakiError', 'TaskCoordinate', 'TaskSpace',
    'preset_components',
]
