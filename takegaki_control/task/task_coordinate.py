"""Abstract base of every task coordinate y = f(x) with its Jacobian J = df/dx."""

from abc import ABC, abstractmethod
from typing import Mapping, Optional, Sequence, Union

import numpy as np
from numpy.typing import ArrayLike

from takegaki_control.model.chain_kernel import PYTHON
from takegaki_control.model.kinematics import Kinematics
from takegaki_control.model.robot_model import RobotModel


class TaskCoordinate(ABC):
    """One or more task components computed from a forward pass.

    Subclasses implement ``_value`` and ``_jacobian`` from a ``Kinematics``;
    the public ``value`` and ``jacobian`` also take joint positions directly.
    A coordinate whose value comes from a sensor (the crank potentiometer)
    reads it from ``measured``, a mapping of sensor name to reading.

    Attributes:
        model: The ``RobotModel`` the coordinate is computed on.
        names: Names of the components, one per row.
        periodic: Per component, whether it is an angle defined modulo 2 pi
            (the servo then takes its error on the circle, in (-pi, pi]).
    """

    def __init__(self, model: RobotModel, names: Sequence[str],
                 periodic: Optional[Sequence[bool]] = None) -> None:
        """Set the model, the component names and which components are periodic."""
        self.model = model
        self.names = tuple(names)
        self.periodic = tuple(periodic) if periodic is not None else (False,) * len(self.names)

    @property
    def dimension(self) -> int:
        """Number of components."""
        return len(self.names)

    def _kinematics(self, q_or_kinematics):
        if isinstance(q_or_kinematics, Kinematics):
            return q_or_kinematics
        return self.model.kinematics(np.asarray(q_or_kinematics, dtype=float))

    def value(self, q: Union[ArrayLike, Kinematics],
              measured: Optional[Mapping[str, float]] = None) -> np.ndarray:
        """Task value y (dimension,) at joint positions or a forward pass ``q``."""
        return self._value(self._kinematics(q), measured)

    def jacobian(self, q: Union[ArrayLike, Kinematics],
                 measured: Optional[Mapping[str, float]] = None) -> np.ndarray:
        """Jacobian dy/dx (dimension x dof) at ``q`` (positions or forward pass)."""
        return self._jacobian(self._kinematics(q), measured)

    def _plan(self, linear_rows):
        """Rows of this coordinate for the compiled gather (``chain_kernel.gather_task``).

        Coordinates that read straight from the forward pass return
        ``(kind, a, b)`` per row (appending linear rows to ``linear_rows``);
        the default, PYTHON, makes the task space call ``_value``/``_jacobian``.
        """
        return [(PYTHON, 0, 0)] * self.dimension

    def _evaluate(self, kinematics, measured):
        """Value and Jacobian together; override where they share work."""
        return self._value(kinematics, measured), self._jacobian(kinematics, measured)

    @abstractmethod
    def _value(self, kinematics, measured):
        """Return y from a forward pass."""

    @abstractmethod
    def _jacobian(self, kinematics, measured):
        """Return dy/dx from a forward pass."""

    def __repr__(self) -> str:
        """Show the class and component names."""
        return f'{type(self).__name__}({", ".join(self.names)})'
