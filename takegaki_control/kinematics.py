"""One forward pass of a serial chain at a joint position, and what derives from it."""

import numpy as np


def cross_rows(a, b):
    """Row-wise cross product of (n, 3) ``a`` with (n, 3) or (3,) ``b``.

    numpy's ``np.cross`` costs several microseconds of set-up per call; this
    is the same product for the small arrays of a servo cycle.
    """
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


class Kinematics:
    """Frames, axes and centres of mass of a ``RobotModel`` at one ``q``.

    Computed once per servo cycle by ``RobotModel.kinematics(q)``; gravity,
    its Hessian, the hand Jacobian and every task coordinate read from it, so
    the chain is traversed once however many quantities a law needs. Derived
    quantities are computed on first use and cached.

    Attributes:
        model: The model this pass belongs to.
        q: Joint positions, rad or m.
        joint_frames: (dof, 4, 4) pose of each joint frame (after its motion)
            in the base frame.
        joint_axes_world: (dof, 3) unit joint axes in the base frame.
        joint_origins_world: (dof, 3) joint frame origins in the base frame, m.
        hand_position: (3,) hand reference point in the base frame, m.
        hand_rotation: (3, 3) hand frame axes (columns e1, e2, e3) in the base frame.
    """

    __slots__ = ('model', 'q', 'joint_frames', 'joint_axes_world', 'joint_origins_world',
                 'hand_position', 'hand_rotation', '_com', '_moment_arms', '_jacobian',
                 '_gravity')

    def __init__(self, model, q, joint_frames, hand_frame):
        """Wrap a forward pass; use ``RobotModel.kinematics``."""
        self.model = model
        self.q = q
        self.joint_frames = joint_frames
        rotations = joint_frames[:, :3, :3]
        self.joint_axes_world = np.einsum('nij,nj->ni', rotations, model._axis)
        self.joint_origins_world = joint_frames[:, :3, 3]
        self.hand_position = hand_frame[:3, 3]
        self.hand_rotation = hand_frame[:3, :3]
        self._com = None
        self._moment_arms = None
        self._jacobian = None
        self._gravity = None

    def body_coms_world(self):
        """(dof, 3) centre of mass of each chain body in the base frame, m."""
        if self._com is None:
            self._com = (np.einsum('nij,nj->ni', self.joint_frames[:, :3, :3],
                                   self.model.body_com_body)
                         + self.joint_origins_world)
        return self._com

    def _subtree_moment_arms(self):
        # d_j = sum_{i>=j} m_i (p_ci - o_j): first moment of everything joint j carries.
        if self._moment_arms is None:
            model = self.model
            first_moments = model.body_masses[:, None] * self.body_coms_world()
            subtree = np.cumsum(first_moments[::-1], axis=0)[::-1]
            self._moment_arms = subtree - model._subtree_mass[:, None] * self.joint_origins_world
        return self._moment_arms

    def gravity(self):
        """Gravity torque g(x) = (dV/dx)^T, N m (or N for prismatic joints)."""
        if self._gravity is None:
            model = self.model
            axes = self.joint_axes_world
            # dV/dq_j = -g . (a_j x d_j) = -d_j . (g x a_j)
            gravity_cross_axes = axes @ model._gravity_skew.T
            torque = -np.einsum('ni,ni->n', self._subtree_moment_arms(), gravity_cross_axes)
            for j in model._prismatic_index:
                torque[j] = -model._subtree_mass[j] * (axes[j] @ model.gravity_world)
            self._gravity = torque
        return self._gravity

    def gravity_hessian(self):
        """d^2V/dx^2 (dof x dof, symmetric), the Hessian of the potential."""
        model = self.model
        axes = self.joint_axes_world
        arms = self._subtree_moment_arms()
        # d(d_j)/dq_k for k >= j: a_k x d_k (revolute k) or M_k a_k (prismatic k).
        moved = cross_rows(axes, arms)
        moved[model._prismatic_index] = (model._subtree_mass[model._prismatic_index, None]
                                         * axes[model._prismatic_index])
        gravity_cross_axes = axes @ model._gravity_skew.T
        gravity_cross_axes[model._prismatic_index] = 0.0
        upper = np.triu(-gravity_cross_axes @ moved.T)
        return upper + np.triu(upper, 1).T

    def potential(self):
        """Potential energy V = -sum m_i g . p_ci, J."""
        return float(-self.model.body_masses @ (self.body_coms_world() @ self.model.gravity_world))

    def point_jacobian(self, point_world, bodies=None):
        """Linear Jacobian (3 x dof) of a point moving with the last body ``bodies - 1``.

        Args:
            point_world: The point in the base frame, m.
            bodies: Number of chain bodies that move the point (default all).
        """
        model = self.model
        count = model.dof if bodies is None else bodies
        axes = self.joint_axes_world[:count]
        linear = np.zeros((3, model.dof))
        linear[:, :count] = cross_rows(axes, point_world - self.joint_origins_world[:count]).T
        for j in model._prismatic_index:
            if j < count:
                linear[:, j] = axes[j]
        return linear

    def jacobian(self):
        """Hand Jacobian (6 x dof): rows vx, vy, vz, wx, wy, wz in the base frame."""
        if self._jacobian is None:
            model = self.model
            jacobian = np.empty((6, model.dof))
            jacobian[:3] = self.point_jacobian(self.hand_position)
            jacobian[3:] = (self.joint_axes_world * model.is_revolute[:, None]).T
            self._jacobian = jacobian
        return self._jacobian

    def mass_matrix(self):
        """Joint-space inertia matrix R(x) (dof x dof), for analysis and checks only."""
        model = self.model
        coms = self.body_coms_world()
        angular = (self.joint_axes_world * model.is_revolute[:, None]).T
        inertia = np.zeros((model.dof, model.dof))
        for i in range(model.dof):
            linear = self.point_jacobian(coms[i], bodies=i + 1)
            rotation = self.joint_frames[i, :3, :3]
            inertia_world = rotation @ model.body_inertia_com_body[i] @ rotation.T
            omega = angular.copy()
            omega[:, i + 1:] = 0.0
            inertia += model.body_masses[i] * linear.T @ linear + omega.T @ inertia_world @ omega
        return inertia
