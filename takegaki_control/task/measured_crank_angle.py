"""Crank angle measured by the crank's own potentiometer, with the (B-7) Jacobian row."""

import math

import numpy as np

from takegaki_control.errors import ConfigError, InputError
from takegaki_control.model.robot_model import RobotModel
from takegaki_control.task.task_coordinate import TaskCoordinate


class MeasuredCrankAngle(TaskCoordinate):
    """Crank angle phi read from a sensor; its Jacobian from the hand Jacobian.

    Turning a crank, the hand is constrained to a circle, so the thesis feeds
    back the crank's measured angle instead of computing phi from the arm.
    Its row is dphi/dx = (1/r)(-sin phi, cos phi, 0) . J_p (B-7; the thesis
    measures phi from the y axis, which flips the row into its printed form).
    The controller needs neither the crank centre nor, absorbing r into W,
    the true radius: the experiment used r = 1 m for a 0.175 m crank.

    Args:
        model: The robot model.
        name: Component name, also the key of the reading in ``measured``.
        radius_m: Radius used by the controller, m (default 1 m as the thesis).
        zero_angle_rad: Base-frame direction of the sensor's zero, rad from +x.
    """

    def __init__(self, model: RobotModel, name: str = 'crank', radius_m: float = 1.0,
                 zero_angle_rad: float = 0.0) -> None:
        """Set the sensor name and controller radius."""
        if not (math.isfinite(radius_m) and radius_m > 0.0):
            raise ConfigError('crank_radius_m', radius_m, 'must be finite and > 0')
        if not math.isfinite(zero_angle_rad):
            raise ConfigError('crank_zero_angle_rad', zero_angle_rad, 'must be finite')
        super().__init__(model, [name])
        self.radius_m = float(radius_m)
        self.zero_angle_rad = float(zero_angle_rad)

    def _reading(self, measured):
        name = self.names[0]
        if measured is None or name not in measured:
            raise InputError(f'measured.{name}', None,
                             'the crank coordinate needs the crank potentiometer reading')
        reading = float(measured[name])
        if not math.isfinite(reading):
            raise InputError(f'measured.{name}', reading, 'must be finite')
        return reading

    def _value(self, kinematics, measured):
        return np.array([self._reading(measured)])

    def _jacobian(self, kinematics, measured):
        angle = self._reading(measured) + self.zero_angle_rad
        linear = kinematics.jacobian()[:3]
        row = (-math.sin(angle) * linear[0] + math.cos(angle) * linear[1]) / self.radius_m  # (B-7)
        return row[None, :]
