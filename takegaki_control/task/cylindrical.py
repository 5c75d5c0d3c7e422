"""Cylindrical coordinates (r, phi, z) of the hand about a vertical axis."""

import math
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike

from takegaki_control.errors import ConfigError
from takegaki_control.model.robot_model import RobotModel
from takegaki_control.task.task_coordinate import TaskCoordinate

COMPONENTS = ('r', 'phi', 'z')
MIN_RADIUS_M = 1e-9


class Cylindrical(TaskCoordinate):
    """Hand position in cylindrical coordinates about a vertical axis.

    With d = p_hand - centre: r = |d_xy|, phi = atan2(d_y, d_x) (from +x
    towards +y), z = d_z. Rows: dr = (d_x J_x + d_y J_y)/r,
    dphi = (d_x J_y - d_y J_x)/r^2, dz = J_z. On the axis itself (r = 0) the
    angle is undefined; r is floored at ``MIN_RADIUS_M`` so the rows stay
    finite, and any gain on phi there acts on an arbitrary direction. phi is
    periodic: atan2 jumps by 2 pi behind the axis, and the servo takes the phi
    error modulo 2 pi, so a reference may turn any number of times.

    Args:
        model: The robot model.
        names: Components, a subset of ``('r', 'phi', 'z')``.
        centre_world: A point of the axis in the base frame, m.
    """

    def __init__(self, model: RobotModel, names: Sequence[str],
                 centre_world: ArrayLike = (0.0, 0.0, 0.0)) -> None:
        """Select components and the axis."""
        for name in names:
            if name not in COMPONENTS:
                raise ConfigError('servo_system', name, f'cylindrical components are {COMPONENTS}')
        centre = np.asarray(centre_world, dtype=float)
        if centre.shape != (3,) or not np.all(np.isfinite(centre)):
            raise ConfigError('cylinder_centre', centre_world, 'expected 3 finite numbers')
        super().__init__(model, names, [name == 'phi' for name in names])
        self.centre_world = centre

    def _polar(self, kinematics):
        offset = kinematics.hand_position - self.centre_world
        radius = max(math.hypot(offset[0], offset[1]), MIN_RADIUS_M)
        return offset, radius

    def _value(self, kinematics, measured):
        return self._evaluate(kinematics, measured)[0]

    def _jacobian(self, kinematics, measured):
        return self._evaluate(kinematics, measured)[1]

    def _evaluate(self, kinematics, measured):
        offset, radius = self._polar(kinematics)
        linear = kinematics.jacobian()[:3]
        value = np.empty(self.dimension)
        rows = np.empty((self.dimension, linear.shape[1]))
        for i, name in enumerate(self.names):
            if name == 'r':
                value[i] = radius
                rows[i] = (offset[0] * linear[0] + offset[1] * linear[1]) / radius
            elif name == 'phi':
                value[i] = math.atan2(offset[1], offset[0])
                rows[i] = (offset[0] * linear[1] - offset[1] * linear[0]) / radius ** 2
            else:
                value[i] = offset[2]
                rows[i] = linear[2]
        return value, rows
