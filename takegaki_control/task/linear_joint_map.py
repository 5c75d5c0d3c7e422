"""A fixed linear map of the joint positions, y = M x."""

from typing import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

from takegaki_control.errors import ConfigError
from takegaki_control.model.chain_kernel import LINEAR
from takegaki_control.model.robot_model import RobotModel
from takegaki_control.task.task_coordinate import TaskCoordinate


class LinearJointMap(TaskCoordinate):
    """Task components that are fixed linear combinations of joint positions.

    The S.I model's absolute link angles are such a map of its relative joint
    angles: theta_k = q_2 + ... + q_k for the pitch links.

    Args:
        model: The robot model.
        names: Component names, one per row of ``matrix``.
        matrix: (len(names) x dof) map M.
    """

    def __init__(self, model: RobotModel, names: Sequence[str], matrix: ArrayLike) -> None:
        """Store the map after checking its shape."""
        matrix = np.array(matrix, dtype=float, ndmin=2)
        if matrix.shape != (len(names), model.dof) or not np.all(np.isfinite(matrix)):
            raise ConfigError('servo_system.matrix', matrix.tolist(),
                              f'expected a finite ({len(names)} x {model.dof}) matrix')
        super().__init__(model, names)
        self.matrix = matrix

    @classmethod
    def from_weights(cls, model: RobotModel, name: str,
                     weights: Mapping[str, float]) -> 'LinearJointMap':
        """One component from ``{joint_name: weight}`` (other joints weigh 0)."""
        if not isinstance(weights, dict):
            raise ConfigError(f'servo_system.{name}.weights', weights,
                              'expected a mapping of joint name to weight')
        row = np.zeros(model.dof)
        for joint_name, weight in weights.items():
            if isinstance(weight, bool) or not isinstance(weight, (int, float)):
                raise ConfigError(f'servo_system.{name}.weights.{joint_name}', weight,
                                  'expected a number')
            if joint_name not in model.joint_names:
                raise ConfigError(f'servo_system.{name}.weights', joint_name,
                                  f'not a joint of the chain {list(model.joint_names)}')
            row[model.joint_names.index(joint_name)] = float(weight)
        return cls(model, [name], row[None, :])

    def _plan(self, linear_rows):
        plan = []
        for row in self.matrix:
            linear_rows.append(row)
            plan.append((LINEAR, len(linear_rows) - 1, 0))
        return plan

    def _value(self, kinematics, measured):
        return self.matrix @ kinematics.q

    def _jacobian(self, kinematics, measured):
        return self.matrix.copy()
