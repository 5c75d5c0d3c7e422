"""Computed torque: the inverse-dynamics baseline ("method 2") the thesis argues against.

    u = R(x) (x_ref_ddot + Kv (x_ref_dot - x_dot) + Kp (x_ref - x)) + C(x, x_dot) x_dot + g(x)

in joint space, evaluated as one Newton-Euler pass
(:func:`~takegaki_control.model.inverse_dynamics.inverse_dynamics`). With an
exact model the closed loop is the linear e_ddot + Kv e_dot + Kp e = 0.

What it needs to know about the arm, against the thesis's laws: the thesis's
(3-19), (4-3), (4-15) and (5-4) need only g(x), y = f(x) and J(x) (the
masses and centres of mass through g, the geometry through f and J). This law
needs in addition every body's full inertial parameters (mass, centre of
mass, 3 x 3 inertia tensor) for R(x) and C(x, x_dot), and a model error (an
unknown payload, the drives' rotor inertia and friction) enters the loop
through all of them. It also needs x_ref_ddot in joint space. For a joint
servo system (y = L x, L constant and invertible) x_ref = L^-1 y_ref. For
any other square task space (m = n, no periodic or measured component) the
reference is mapped to the joints each cycle:
x_ref = f^-1(y_ref) by the package's inverse kinematics
(:func:`~takegaki_control.task.joint_positions.joint_positions`, Newton steps
from the last x_ref), x_ref_dot = J(x_ref)^-1 y_ref_dot and
x_ref_ddot = J(x_ref)^-1 (y_ref_ddot - J_dot(x_ref, x_ref_dot) x_ref_dot),
J_dot x_ref_dot by a central difference of J along x_ref_dot. Where the
inverse kinematics fails or J(x_ref) is singular the torque is not finite
and the servo commands its safe torque (``ServoRecord.fault``). None of the
thesis's certificates ((3-40), §3.5, (4-13), (4-20)) applies to this law.
"""

from typing import Optional

import numpy as np

from takegaki_control.errors import ConfigError
from takegaki_control.law.servo_config import ComputedTorqueConfig
from takegaki_control.model.inverse_dynamics import inverse_dynamics
from takegaki_control.model.kinematics import Kinematics
from takegaki_control.task import TaskSpace
from takegaki_control.task.joint_positions import joint_positions
from takegaki_control.validation import wrap_angle

#: Step of the central difference of J along x_ref_dot, s.
JACOBIAN_RATE_STEP_S = 1e-6


class ComputedTorqueLaw:
    """The computed-torque law on the joints, for a joint or a square task servo system.

    Args:
        config: ``ComputedTorqueConfig`` (Kp, Kv).
        task: The servo system.
        joint_map: (n x n) the constant invertible L of a joint servo system, or
            None to map the reference by inverse kinematics.
    """

    def __init__(self, config: ComputedTorqueConfig, task: TaskSpace,
                 joint_map: Optional[np.ndarray]) -> None:
        """Keep the gains and L^-1 (or the task space for the inverse kinematics)."""
        self.config = config
        self.task = task
        self._inverse_map = None if joint_map is None else np.linalg.inv(joint_map)
        self._revolute = np.asarray(task.model.is_revolute, dtype=bool)
        self._last_reference: Optional[np.ndarray] = None

    def reset(self) -> None:
        """Forget the last x_ref (the next inverse kinematics starts from x)."""
        self._last_reference = None

    def joint_errors(self, q: np.ndarray, joint_velocity: np.ndarray, error: np.ndarray,
                     error_rate: np.ndarray, reference_position: np.ndarray,
                     reference_velocity: np.ndarray,
                     reference_acceleration: np.ndarray) -> tuple:
        """Joint-space x_ref - x, x_ref_dot - x_dot and x_ref_ddot.

        Args:
            q: Measured x.
            joint_velocity: x_dot.
            error: y - y_ref (periodic components wrapped).
            error_rate: y_dot - y_ref_dot.
            reference_position, reference_velocity, reference_acceleration:
                y_ref, y_ref_dot, y_ref_ddot.

        Returns:
            tuple: three (n,) arrays; NaN where the reference has no joint image.
        """
        inverse = self._inverse_map
        if inverse is not None:
            return -inverse @ error, -inverse @ error_rate, inverse @ reference_acceleration
        start = q if self._last_reference is None else self._last_reference
        try:
            q_ref = joint_positions(self.task, reference_position, start)
            _, jacobian = self.task.evaluate(q_ref)
            q_ref_dot = np.linalg.solve(jacobian, reference_velocity)
            step = JACOBIAN_RATE_STEP_S * q_ref_dot
            ahead = self.task.evaluate(q_ref + step)[1]
            behind = self.task.evaluate(q_ref - step)[1]
            jacobian_rate_term = (ahead - behind) @ q_ref_dot / (2.0 * JACOBIAN_RATE_STEP_S)
            q_ref_ddot = np.linalg.solve(jacobian, reference_acceleration - jacobian_rate_term)
        except (ConfigError, np.linalg.LinAlgError):
            nan = np.full(len(q), np.nan)
            return nan, nan, nan
        self._last_reference = q_ref
        joint_error = q_ref - q
        joint_error[self._revolute] = wrap_angle(joint_error[self._revolute])
        return joint_error, q_ref_dot - joint_velocity, q_ref_ddot

    def torque(self, kinematics: Kinematics, joint_velocity: np.ndarray,
               joint_error: np.ndarray, joint_error_rate: np.ndarray,
               reference_acceleration: np.ndarray) -> np.ndarray:
        """U = R a + C x_dot + g, with a = x_ref_ddot + Kv (x_ref_dot - x_dot) + Kp (x_ref - x).

        Args:
            kinematics: Forward pass at the measured x.
            joint_velocity: x_dot, rad/s.
            joint_error: x_ref - x, rad.
            joint_error_rate: x_ref_dot - x_dot, rad/s.
            reference_acceleration: x_ref_ddot, rad/s^2.

        Returns:
            np.ndarray: (n,) joint torques, N m (before the effort limits).
        """
        gains = self.config
        command = reference_acceleration + gains.Kv @ joint_error_rate + gains.Kp @ joint_error
        return inverse_dynamics(kinematics, joint_velocity, command)
