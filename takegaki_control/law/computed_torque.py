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
through all of them. It also needs x_ref_ddot and a joint-space reference:
the servo system must be a joint one (y = L x with L constant and
invertible, so x_ref = L^-1 y_ref); a task-space reference would need the
inverse kinematics and J_dot, which this baseline does not attempt. None of
the thesis's certificates ((3-40), §3.5, (4-13), (4-20)) applies to it.
"""

import numpy as np

from takegaki_control.law.servo_config import ComputedTorqueConfig
from takegaki_control.model.inverse_dynamics import inverse_dynamics
from takegaki_control.model.kinematics import Kinematics


class ComputedTorqueLaw:
    """The computed-torque law on the joints of a joint servo system y = L x.

    Args:
        config: ``ComputedTorqueConfig`` (Kp, Kv).
        joint_map: (n x n) the constant invertible L of the servo system.
    """

    def __init__(self, config: ComputedTorqueConfig, joint_map: np.ndarray) -> None:
        """Keep the gains and L^-1."""
        self.config = config
        self._inverse_map = np.linalg.inv(joint_map)

    def joint_errors(self, error: np.ndarray, error_rate: np.ndarray,
                     reference_acceleration: np.ndarray) -> tuple:
        """Joint-space x_ref - x, x_ref_dot - x_dot and x_ref_ddot from task-space ones.

        Args:
            error: y - y_ref (periodic components wrapped).
            error_rate: y_dot - y_ref_dot.
            reference_acceleration: y_ref_ddot.
        """
        inverse = self._inverse_map
        return -inverse @ error, -inverse @ error_rate, inverse @ reference_acceleration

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
