"""Joint positions of a task target: the joint map of a joint servo system, else Newton steps.

The one inverse kinematics of the package: ``Servo`` (the target gravity bias),
the runners and check-gains use it.
"""

from typing import Optional, TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from takegaki_control.errors import ConfigError
from takegaki_control.task.joint_coordinate import JointCoordinate
from takegaki_control.task.linear_joint_map import LinearJointMap
from takegaki_control.validation import wrap_angle

if TYPE_CHECKING:  # pragma: no cover - annotations only
    from takegaki_control.task.task_space import TaskSpace

#: Newton iterations of :func:`joint_positions` before it gives up.
IK_ITERATIONS = 200
#: Task-space residual, in the task's units, at which the Newton steps stop.
IK_TOLERANCE = 1e-10
#: Damping of the Newton steps (Levenberg-Marquardt), task units squared.
IK_DAMPING = 1e-6


def joint_space_map(task: 'TaskSpace') -> Optional[np.ndarray]:
    """The constant invertible M of a joint servo system y = M x, or None.

    Only then is the joint position of a task target defined without inverse
    kinematics, which the 'target' and 'reference' gravity biases need.

    Args:
        task: A ``TaskSpace``.

    Returns:
        np.ndarray or None: M, (dof x dof).
    """
    if task.dimension != task.model.dof:
        return None
    if not all(isinstance(c, (JointCoordinate, LinearJointMap)) for c in task.coordinates):
        return None
    matrix = task.jacobian(np.zeros(task.model.dof))
    if abs(np.linalg.det(matrix)) < 1e-12:
        return None
    return matrix


def joint_positions(task: 'TaskSpace', target: ArrayLike, start: Optional[ArrayLike],
                    field: str = 'target', joint_map: Optional[np.ndarray] = None) -> np.ndarray:
    """Joint positions q with f(q) = ``target``.

    For a joint servo system y = M x (``joint_map`` given, or found by
    :func:`joint_space_map`) q = M^-1 y. Otherwise damped Newton steps from
    ``start``; the revolute joints of the result are wrapped into [-pi, pi)
    (the same pose: C and G are 2 pi-periodic).

    Args:
        task: A ``TaskSpace``.
        target: Task-space target y, in the task's units.
        start: Joint positions the Newton steps start from, rad or m.
        field: Name of the target in an error.
        joint_map: M if already known (None: looked up).

    Returns:
        np.ndarray: q, (dof,).

    Raises:
        ConfigError: The Newton steps did not reach the target.
    """
    target = np.asarray(target, dtype=float)
    if joint_map is None:
        joint_map = joint_space_map(task)
    if joint_map is not None:
        return np.linalg.solve(joint_map, target)
    q = np.array(start, dtype=float)
    revolute = np.asarray(task.model.is_revolute, dtype=bool)
    for _ in range(IK_ITERATIONS):
        value, jacobian = task.evaluate(q)
        error = target - value
        if np.linalg.norm(error) < IK_TOLERANCE:
            return np.where(revolute, wrap_angle(q), q)
        damping = IK_DAMPING * np.eye(len(target))
        q = q + jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + damping, error)
    raise ConfigError(field, target.tolist(),
                      'inverse kinematics did not reach it; give configuration (joint positions)')
