"""Recursive Newton-Euler inverse dynamics of a serial chain, from its full inertial parameters.

tau = R(x) x_ddot + C(x, x_dot) x_dot + g(x) in one pass base to tip and back
(Luh, Walker and Paul 1980), in the base frame, on the frames of one
``Kinematics`` forward pass. This is what a computed-torque law needs and the
thesis's laws do not: every body's mass, centre of mass and full inertia
tensor. Gravity enters as an acceleration -g of the base.
"""

import numpy as np
from numpy.typing import ArrayLike

from takegaki_control.errors import ModelError
from takegaki_control.model.kinematics import Kinematics


def _vector(name, value, size):
    vector = np.asarray(value, dtype=float)
    if vector.shape != (size,):
        raise ModelError(name, vector.shape, f'expected shape ({size},)')
    return vector


def inverse_dynamics(kinematics: Kinematics, q_dot: ArrayLike, q_ddot: ArrayLike,
                     gravity: bool = True) -> np.ndarray:
    """Joint torques that give accelerations ``q_ddot`` at (q, ``q_dot``).

    Args:
        kinematics: Forward pass at q (``RobotModel.kinematics``).
        q_dot: (dof,) joint velocities, rad/s or m/s.
        q_ddot: (dof,) joint accelerations, rad/s^2 or m/s^2.
        gravity: Include g(x); False gives R(x) q_ddot + C(x, q_dot) q_dot.

    Returns:
        np.ndarray: (dof,) torques, N m (N for prismatic joints).
    """
    model = kinematics.model
    n = model.dof
    q_dot = _vector('q_dot', q_dot, n)
    q_ddot = _vector('q_ddot', q_ddot, n)
    axes = kinematics.joint_axes_world
    origins = kinematics.joint_origins_world
    coms = kinematics.body_coms_world()
    rotations = kinematics.joint_rotations
    omega = np.zeros(3)
    alpha = np.zeros(3)
    origin_acceleration = -model.gravity_world if gravity else np.zeros(3)
    previous_origin = np.zeros(3)
    forces = np.zeros((n, 3))
    moments = np.zeros((n, 3))
    for k in range(n):
        axis = axes[k]
        arm = origins[k] - previous_origin
        origin_acceleration = (origin_acceleration + np.cross(alpha, arm)
                               + np.cross(omega, np.cross(omega, arm)))
        if model.is_revolute[k]:
            alpha = alpha + axis * q_ddot[k] + np.cross(omega, axis * q_dot[k])
            omega = omega + axis * q_dot[k]
        else:
            origin_acceleration = (origin_acceleration + 2.0 * np.cross(omega, axis * q_dot[k])
                                   + axis * q_ddot[k])
        previous_origin = origins[k]
        offset = coms[k] - origins[k]
        com_acceleration = (origin_acceleration + np.cross(alpha, offset)
                            + np.cross(omega, np.cross(omega, offset)))
        inertia = rotations[k] @ model.body_inertia_com_body[k] @ rotations[k].T
        forces[k] = model.body_masses[k] * com_acceleration
        moments[k] = inertia @ alpha + np.cross(omega, inertia @ omega)
    torque = np.empty(n)
    force = np.zeros(3)
    moment = np.zeros(3)  # about the origin of the next joint, then of this one
    for k in range(n - 1, -1, -1):
        if k + 1 < n:
            moment = moment + np.cross(origins[k + 1] - origins[k], force)
        force = force + forces[k]
        moment = moment + moments[k] + np.cross(coms[k] - origins[k], forces[k])
        torque[k] = axes[k] @ (moment if model.is_revolute[k] else force)
    return torque
