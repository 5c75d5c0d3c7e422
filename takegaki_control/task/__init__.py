"""Task coordinates y = f(x) and their Jacobians."""

from takegaki_control.task.cylindrical import Cylindrical
from takegaki_control.task.hand_orientation import HandOrientation
from takegaki_control.task.hand_position import HandPosition
from takegaki_control.task.joint_coordinate import JointCoordinate
from takegaki_control.task.joint_positions import joint_positions, joint_space_map
from takegaki_control.task.linear_joint_map import LinearJointMap
from takegaki_control.task.measured_crank_angle import MeasuredCrankAngle
from takegaki_control.task.task_coordinate import TaskCoordinate
from takegaki_control.task.task_space import preset_components, PRESETS, TaskSpace

__all__ = [
    'Cylindrical', 'HandOrientation', 'HandPosition', 'JointCoordinate', 'LinearJointMap',
    'MeasuredCrankAngle', 'PRESETS', 'TaskCoordinate', 'TaskSpace', 'joint_positions',
    'joint_space_map', 'preset_components',
]
