"""Hand orientation components: base-frame components of the hand frame's axes."""

import re
from typing import Sequence

import numpy as np

from takegaki_control.errors import ConfigError
from takegaki_control.model.chain_kernel import HAND_AXIS
from takegaki_control.model.robot_model import RobotModel
from takegaki_control.task.task_coordinate import TaskCoordinate

COMPONENT_PATTERN = re.compile(r'^e([123])([xyz])$')


class HandOrientation(TaskCoordinate):
    """Components (e_i)_c of the hand frame's unit axes (Appendix B).

    The thesis controls ((e2)x, (e2)y, (e3)x): keeping e2 vertical keeps a cup
    level, and (e3)x is the "yaw" it leaves free. The Jacobian row of (e_i)_c
    is the c component of (a_k x e_i) for each revolute joint axis a_k (B-5);
    prismatic joints do not turn the hand.

    Args:
        model: The robot model.
        names: Component names like ``'e2x'``, ``'e3x'``.
    """

    def __init__(self, model: RobotModel, names: Sequence[str]) -> None:
        """Parse the component names."""
        picks = []
        for name in names:
            match = COMPONENT_PATTERN.match(name)
            if match is None:
                raise ConfigError('servo_system', name,
                                  'hand orientation components are e1x ... e3z')
            picks.append((int(match.group(1)) - 1, 'xyz'.index(match.group(2))))
        super().__init__(model, names)
        self._axis_index = np.array([axis for axis, _ in picks])
        self._component = np.array([component for _, component in picks])

    def _plan(self, linear_rows):
        return [(HAND_AXIS, int(axis), int(component))
                for axis, component in zip(self._axis_index, self._component)]

    def _value(self, kinematics, measured):
        return kinematics.hand_rotation[self._component, self._axis_index]

    def _jacobian(self, kinematics, measured):
        return kinematics.hand_axis_rates()[self._axis_index, self._component]  # (B-5)
