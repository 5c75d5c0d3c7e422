"""Cartesian hand position components (x, y, z) of the hand reference point."""

from takegaki_control.errors import ConfigError
from takegaki_control.model.chain_kernel import HAND_POSITION
from takegaki_control.model.robot_model import RobotModel
from takegaki_control.task.task_coordinate import TaskCoordinate

AXES = 'xyz'


class HandPosition(TaskCoordinate):
    """Components of the hand reference point's position in the base frame, m.

    Args:
        model: The robot model.
        axes: Which components, a subset of ``'xyz'`` in any order.
    """

    def __init__(self, model: RobotModel, axes: str = 'xyz') -> None:
        """Select the components."""
        if not axes or any(axis not in AXES for axis in axes) or len(set(axes)) != len(axes):
            raise ConfigError('servo_system', axes, "expected distinct axes from 'xyz'")
        super().__init__(model, list(axes))
        self._rows = [AXES.index(axis) for axis in axes]

    def _plan(self, linear_rows):
        return [(HAND_POSITION, row, 0) for row in self._rows]

    def _value(self, kinematics, measured):
        return kinematics.hand_position[self._rows]

    def _jacobian(self, kinematics, measured):
        return kinematics.jacobian()[self._rows]
