"""Joint coordinate y = x_j (J = unit row)."""

import numpy as np

from takegaki_control.errors import ConfigError
from takegaki_control.model.chain_kernel import LINEAR
from takegaki_control.model.robot_model import RobotModel
from takegaki_control.task.task_coordinate import TaskCoordinate


class JointCoordinate(TaskCoordinate):
    """The position of one joint as a task component (joint servo system).

    Args:
        model: The robot model.
        joint_name: Name of a movable joint of the model's chain.
    """

    def __init__(self, model: RobotModel, joint_name: str) -> None:
        """Select the joint by name."""
        if joint_name not in model.joint_names:
            raise ConfigError('servo_system', joint_name,
                              f'not a joint of the chain {list(model.joint_names)}')
        super().__init__(model, [joint_name])
        self.index = model.joint_names.index(joint_name)
        self._row = np.zeros((1, model.dof))
        self._row[0, self.index] = 1.0

    def _plan(self, linear_rows):
        linear_rows.append(self._row[0])
        return [(LINEAR, len(linear_rows) - 1, 0)]

    def _value(self, kinematics, measured):
        return kinematics.q[self.index:self.index + 1].copy()

    def _jacobian(self, kinematics, measured):
        return self._row.copy()
