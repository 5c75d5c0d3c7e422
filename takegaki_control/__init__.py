"""takegaki_control: task-space feedback control with gravity compensation.

Takegaki and Arimoto (1981). The core here imports without rclpy: robot
model, task coordinates, control laws, references and adaptation (the plant
lives in ``sim_bridge``, analysis in ``takegaki_control.analysis``). The
ROS 2 nodes are thin adapters in ``*_node`` modules.
"""

from takegaki_control.errors import (ConfigError, ConfigTypeError, FieldError, InputError,
                                     ModelError, TakegakiError)
from takegaki_control.law.adaptation import AdaptiveCompensator
from takegaki_control.law.computed_torque import ComputedTorqueLaw
from takegaki_control.law.integral_action import IntegralAction
from takegaki_control.law.servo import Servo, ServoRecord
from takegaki_control.law.servo_config import (AdaptiveConfig, ComputedTorqueConfig, Gains,
                                               IntegralConfig, ReferenceConfig, ServoConfig)
from takegaki_control.law.velocity_estimator import VelocityEstimator
from takegaki_control.model.kinematics import Kinematics
from takegaki_control.model.robot_model import RobotModel
from takegaki_control.references import (CircleReference, CrankCarrotReference, CubicReference,
                                         LinearReference, make_reference, RampReference, Reference,
                                         REFERENCE_KINDS, ReferenceSample, StepReference)
from takegaki_control.task import (Cylindrical, HandOrientation, HandPosition, JointCoordinate,
                                   LinearJointMap, MeasuredCrankAngle, preset_components,
                                   TaskCoordinate, TaskSpace)

__all__ = [
    'AdaptiveCompensator', 'AdaptiveConfig', 'CircleReference', 'ComputedTorqueConfig',
    'ComputedTorqueLaw', 'ConfigError', 'ConfigTypeError', 'CrankCarrotReference',
    'CubicReference', 'Cylindrical', 'FieldError', 'Gains', 'HandOrientation', 'HandPosition',
    'InputError', 'IntegralAction',
    'IntegralConfig', 'JointCoordinate', 'Kinematics', 'LinearJointMap', 'LinearReference',
    'make_reference', 'MeasuredCrankAngle', 'ModelError', 'preset_components', 'RampReference',
    'Reference', 'REFERENCE_KINDS', 'ReferenceConfig', 'ReferenceSample', 'RobotModel', 'Servo',
    'ServoConfig', 'ServoRecord', 'StepReference', 'TakegakiError', 'TaskCoordinate',
    'TaskSpace', 'VelocityEstimator',
]
