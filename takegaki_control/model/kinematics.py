"""One forward pass of a serial chain at a joint position, and what derives from it."""

from typing import Optional, TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:  # pragma: no cover - annotations only
    from takegaki_control.model.robot_model import RobotModel


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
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

    Computed once per servo cycle by ``RobotModel.kinematics(q)`` in one
    compiled pass (``chain_kernel.forward_pass``) that also yields the gravity
    torque, the hand Jacobian and the hand axis rates; task coordinates read
    from it, so the chain is traversed once however many quantities a law
    needs. The Hessian and the mass matrix (offline checks) are computed on
    demand.

    Attributes:
        model: The model this pass belongs to.
        q: Joint positions, rad or m.
    """

    __slots__ = ('model', 'q', '_buffer', '_views')

    def __init__(self, model: 'RobotModel', q: np.ndarray, buffer: np.ndarray) -> None:
        """Wrap the buffer of ``chain_kernel.forward_pass``; use ``RobotModel.kinematics``."""
        self.model = model
        self.q = q
        self._buffer = buffer
        self._views: Optional[dict[str, np.ndarray]] = None

    def _view(self, name):
        if self._views is None:
            self._views = {}
        view = self._views.get(name)
        if view is None:
            where, shape = self.model._layout[name]
            view = self._views[name] = self._buffer[where].reshape(shape)
        return view

    @property
    def joint_rotations(self) -> np.ndarray:
        """(dof, 3, 3) joint frame orientations in the base frame."""
        return self._view('rotations')

    @property
    def joint_origins_world(self) -> np.ndarray:
        """(dof, 3) joint frame origins in the base frame, m."""
        return self._view('origins')

    @property
    def joint_axes_world(self) -> np.ndarray:
        """(dof, 3) unit joint axes in the base frame."""
        return self._view('axes')

    @property
    def hand_position(self) -> np.ndarray:
        """(3,) hand reference point in the base frame, m."""
        return self._view('hand_position')

    @property
    def hand_rotation(self) -> np.ndarray:
        """(3, 3) hand frame axes (columns e1, e2, e3) in the base frame."""
        return self._view('hand_rotation')

    def body_coms_world(self) -> np.ndarray:
        """(dof, 3) centre of mass of each chain body in the base frame, m."""
        return self._view('coms')

    def gravity(self) -> np.ndarray:
        """Gravity torque g(x) = (dV/dx)^T, N m (or N for prismatic joints)."""
        return self._buffer[self.model._torque_slice]  # 1-D: no view to cache

    def jacobian(self) -> np.ndarray:
        """Hand Jacobian (6 x dof): rows vx, vy, vz, wx, wy, wz in the base frame."""
        return self._view('jacobian')

    def hand_axis_rates(self) -> np.ndarray:
        """(3, 3, dof): entry [i, c, k] = d(e_i)_c/dq_k = (a_k x e_i)_c (B-5)."""
        return self._view('axis_rates')

    def gravity_hessian(self) -> np.ndarray:
        """d^2V/dx^2 (dof x dof, symmetric), the Hessian of the potential."""
        model = self.model
        axes = self.joint_axes_world
        arms = self._view('arms')
        prismatic = model._prismatic_index
        # d(d_j)/dq_k for k >= j: a_k x d_k (revolute k) or M_k a_k (prismatic k).
        moved = cross_rows(axes, arms)
        moved[prismatic] = model._subtree_mass[prismatic, None] * axes[prismatic]
        gravity_cross_axes = axes @ model._gravity_skew.T
        gravity_cross_axes[prismatic] = 0.0
        upper = np.triu(-gravity_cross_axes @ moved.T)
        return upper + np.triu(upper, 1).T

    def potential(self) -> float:
        """Potential energy V = -sum m_i g . p_ci, J."""
        return float(-self.model.body_masses @ (self.body_coms_world() @ self.model.gravity_world))

    def point_jacobian(self, point_world: ArrayLike,
                       bodies: Optional[int] = None) -> np.ndarray:
        """Linear Jacobian (3 x dof) of a point moving with body ``bodies - 1``.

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

    def mass_matrix(self) -> np.ndarray:
        """Joint-space inertia matrix R(x) (dof x dof), for analysis and checks only."""
        model = self.model
        angular = (self.joint_axes_world * model.is_revolute[:, None]).T
        inertia = np.zeros((model.dof, model.dof))
        for i in range(model.dof):
            linear = self.point_jacobian(self.body_coms_world()[i], bodies=i + 1)
            rotation = self.joint_rotations[i]
            inertia_world = rotation @ model.body_inertia_com_body[i] @ rotation.T
            omega = angular.copy()
            omega[:, i + 1:] = 0.0
            inertia += model.body_masses[i] * linear.T @ linear + omega.T @ inertia_world @ omega
        return inertia
