"""Serial-chain robot model: gravity, its Hessian, hand pose and Jacobian.

The model needs no inertia matrix inverse and no Jacobian inverse: the
thesis's laws use only g(x), y = f(x) and J. Everything here is computed from
one forward pass over the chain (``RobotModel.kinematics``), shared by every
quantity a servo cycle needs.
"""

from typing import Optional

import numpy as np
from numpy.typing import ArrayLike

from takegaki_control.errors import ModelError
from takegaki_control.model.chain_kernel import (forward_pass, kinetic_energies, kinetic_energy,
                                                 output_layout, pack_chain, pack_extra)
from takegaki_control.model.inverse_dynamics import inverse_dynamics
from takegaki_control.model.kinematics import Kinematics
from takegaki_control.model.urdf import MOVABLE_TYPES, parse_urdf, UrdfRobot

DEFAULT_GRAVITY_WORLD = (0.0, 0.0, -9.8)


def _skew(vector):
    x, y, z = vector
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def _transform(rotation, position):
    matrix = np.eye(4)
    matrix[:3, :3] = rotation
    matrix[:3, 3] = position
    return matrix


def _joint_origin(joint):
    return _transform(joint.origin_rotation, joint.origin_position)


class RobotModel:
    """Rigid-body model of one serial chain of a URDF.

    Fixed joints are folded into the bodies they join. Links hanging off the
    chain (side branches, or links beyond the tip) count as rigid parts of the
    chain body they are attached to, with any movable joint on them held at
    zero. Bodies before the first movable joint do not move and are ignored.

    Attributes:
        joint_names: Movable joints of the chain, base to tip.
        base_link: Frame of every world quantity ("world" = base frame).
        tip_link: Frame of the hand reference point.
        gravity_world: Gravity acceleration in the base frame, m/s^2.
        lower_limits, upper_limits: Position limits (rad or m), +-inf if none.
        effort_limits: Effort limits (N m or N), inf where none.
        velocity_limits: Velocity limits (rad/s or m/s), inf where none.
        is_revolute: Per joint, True for revolute/continuous.
    """

    def __init__(self, robot: UrdfRobot, base_link: Optional[str] = None,
                 tip_link: Optional[str] = None,
                 gravity_world: ArrayLike = DEFAULT_GRAVITY_WORLD) -> None:
        """Build from a parsed ``UrdfRobot``; prefer ``RobotModel.from_urdf``."""
        base_link = base_link or robot.root_link
        if base_link not in robot.links:
            raise ModelError('base_link', base_link, 'names no link of this robot')
        tip_link = tip_link or self._only_leaf(robot, base_link)
        if tip_link not in robot.links:
            raise ModelError('tip_link', tip_link, 'names no link of this robot')
        gravity = np.asarray(gravity_world, dtype=float)
        if gravity.shape != (3,) or not np.all(np.isfinite(gravity)):
            raise ModelError('gravity_world', gravity_world, 'expected 3 finite numbers')
        self.base_link = base_link
        self.tip_link = tip_link
        self.gravity_world = gravity
        path = self._path(robot, base_link, tip_link)
        movable = [joint for joint in path if joint.kind in MOVABLE_TYPES]
        if not movable:
            raise ModelError('tip_link', tip_link,
                             f'no movable joint between {base_link} and {tip_link}')
        self.joint_names = tuple(joint.name for joint in movable)
        self._build_chain(robot, path, movable)

    @classmethod
    def from_urdf(cls, path_or_xml: str, base_link: Optional[str] = None,
                  tip_link: Optional[str] = None,
                  gravity_world: ArrayLike = DEFAULT_GRAVITY_WORLD) -> 'RobotModel':
        """Build the model of the chain from ``base_link`` to ``tip_link``.

        Args:
            path_or_xml: URDF file path or XML text (``robot_description``).
            base_link: Base frame; default the URDF's root link.
            tip_link: Hand frame; default the only leaf link below the base.
            gravity_world: Gravity in the base frame, m/s^2; default 9.8 down
                (the thesis's g).

        Returns:
            RobotModel: the model.

        Raises:
            ModelError: The description has no such chain.
        """
        return cls(parse_urdf(path_or_xml), base_link, tip_link, gravity_world)

    @staticmethod
    def _only_leaf(robot, base_link):
        leaves, stack = [], [base_link]
        while stack:
            link = stack.pop()
            children = robot.child_joints(link)
            if not children:
                leaves.append(link)
            stack.extend(joint.child for joint in children)
        if len(leaves) != 1:
            raise ModelError('tip_link', None,
                             f'the tree below {base_link} has leaves {sorted(leaves)}; '
                             'name the tip link')
        return leaves[0]

    @staticmethod
    def _path(robot, base_link, tip_link):
        path, link = [], tip_link
        while link != base_link:
            joint = robot.parent_joint(link)
            if joint is None:
                raise ModelError('tip_link', tip_link, f'is not below base link {base_link}')
            path.append(joint)
            link = joint.parent
        return path[::-1]

    def _build_chain(self, robot, path, movable):
        n = len(movable)
        on_path = {joint.name for joint in path}
        movable_names = set(self.joint_names)
        # Fixed transform from the previous body frame (or base) to each joint frame.
        fixed = []
        current = np.eye(4)
        for joint in path:
            current = current @ _joint_origin(joint)
            if joint.name in movable_names:
                fixed.append(current)
                current = np.eye(4)
        tip = current
        self._fixed_rotation = np.array([f[:3, :3] for f in fixed])
        self._fixed_position = np.array([f[:3, 3] for f in fixed])
        self._axis = np.array([joint.axis for joint in movable])
        self.is_revolute = np.array([joint.kind != 'prismatic' for joint in movable])
        self._prismatic_index = np.flatnonzero(~self.is_revolute)
        self._revolute = self.is_revolute.astype(float)
        self._tip = tip
        self._gravity_skew = _skew(self.gravity_world)

        # Rigid bodies: each movable joint's child and all that hangs on it.
        masses = np.zeros(n)
        first_moments = np.zeros((n, 3))
        inertias_origin = np.zeros((n, 3, 3))
        for index, joint in enumerate(movable):
            stack = [(joint.child, np.eye(4))]
            while stack:
                link_name, pose = stack.pop()
                link = robot.links[link_name]
                com = pose[:3, :3] @ link.com_link + pose[:3, 3]
                masses[index] += link.mass_kg
                first_moments[index] += link.mass_kg * com
                inertias_origin[index] += (
                    pose[:3, :3] @ link.inertia_com_link @ pose[:3, :3].T
                    + link.mass_kg * (com @ com * np.eye(3) - np.outer(com, com)))
                for child in robot.child_joints(link_name):
                    if child.name in on_path and child.kind in MOVABLE_TYPES:
                        continue
                    stack.append((child.child, pose @ _joint_origin(child)))
        self.body_masses = masses
        self.body_com_body = np.divide(first_moments, masses[:, None],
                                       out=np.zeros_like(first_moments),
                                       where=masses[:, None] > 0.0)
        com = self.body_com_body
        self.body_inertia_com_body = inertias_origin - masses[:, None, None] * (
            np.einsum('ni,ni->n', com, com)[:, None, None] * np.eye(3)
            - np.einsum('ni,nj->nij', com, com))
        self._subtree_mass = np.ascontiguousarray(np.cumsum(masses[::-1])[::-1])
        self._body_inertia = np.ascontiguousarray(self.body_inertia_com_body)

        self._chain = pack_chain(self._fixed_rotation, self._fixed_position, self._axis,
                                 self._revolute, masses, self.body_com_body, self._subtree_mass)
        self._extra = pack_extra(self._tip, self.gravity_world)
        self._layout, self._layout_size = output_layout(n)
        self._torque_slice = self._layout['torque'][0]

        self.lower_limits = np.array([j.lower for j in movable])
        self.upper_limits = np.array([j.upper for j in movable])
        self.effort_limits = np.array([j.effort for j in movable])
        self.velocity_limits = np.array([j.velocity for j in movable])
        self.joint_damping = np.array([j.damping for j in movable])
        self.joint_friction = np.array([j.friction for j in movable])

    @property
    def dof(self) -> int:
        """Number of movable joints of the chain."""
        return len(self.joint_names)

    @property
    def reach_m(self) -> float:
        """Upper bound on the hand's distance from the base origin, m.

        The sum of the fixed offsets along the chain and of each prismatic
        joint's largest travel (triangle inequality; inf for an unlimited one).
        """
        travel = np.maximum(np.abs(self.lower_limits), np.abs(self.upper_limits))
        return float(np.linalg.norm(self._fixed_position, axis=1).sum()
                     + np.linalg.norm(self._tip[:3, 3]) + travel[~self.is_revolute].sum())

    def kinematics(self, q: ArrayLike) -> Kinematics:
        """Forward pass at joint positions ``q``; every other quantity derives from it.

        Args:
            q: Joint positions (rad or m), shape (dof,).

        Returns:
            Kinematics: frames, axes, centres of mass and hand pose at ``q``.
        """
        q = np.ascontiguousarray(q, dtype=float)
        if q.shape != (self.dof,):
            raise ModelError('q', q.shape, f'expected shape ({self.dof},)')
        return Kinematics(self, q, forward_pass(q, self._chain, self._extra))

    def gravity(self, q: ArrayLike) -> np.ndarray:
        """Gravity torque g(x) = (dV/dx)^T at ``q``, the torque that holds the arm still."""
        return self.kinematics(q).gravity()

    def gravity_hessian(self, q: ArrayLike) -> np.ndarray:
        """Hessian of the potential, d^2V/dx^2 at ``q`` (dof x dof, symmetric)."""
        return self.kinematics(q).gravity_hessian()

    def potential(self, q: ArrayLike) -> float:
        """Potential energy V(q) = -sum m_i g . p_ci, J (zero at the base origin)."""
        return self.kinematics(q).potential()

    def hand_pose(self, q: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Hand position (3,) in m and rotation (3, 3) in the base frame at ``q``."""
        kinematics = self.kinematics(q)
        return kinematics.hand_position, kinematics.hand_rotation

    def jacobian(self, q: ArrayLike) -> np.ndarray:
        """Hand Jacobian (6 x dof): linear rows, then angular rows, base-aligned."""
        return self.kinematics(q).jacobian()

    def mass_matrix(self, q: ArrayLike) -> np.ndarray:
        """Joint-space inertia matrix R(x) (for analysis only, never in a law)."""
        return self.kinematics(q).mass_matrix()

    def kinetic_energy(self, q: np.ndarray, q_dot: np.ndarray) -> float:
        """Kinetic energy 1/2 x_dot^T R(x) x_dot at (``q``, ``q_dot``), J, in one compiled call.

        Args:
            q: (dof,) float64 joint positions, rad or m (unchecked).
            q_dot: (dof,) float64 joint velocities, rad/s or m/s (unchecked).
        """
        return kinetic_energy(q, q_dot, self._chain, self._extra, self._body_inertia)

    def kinetic_energies(self, q_rows: ArrayLike, q_dot_rows: ArrayLike) -> np.ndarray:
        """:meth:`kinetic_energy` of each row of a run, J, in one compiled call.

        Each value equals :meth:`kinetic_energy` of its row bit for bit.

        Args:
            q_rows: (N, dof) joint positions, rad or m.
            q_dot_rows: (N, dof) joint velocities, rad/s or m/s.

        Returns:
            np.ndarray: (N,) kinetic energies, J.
        """
        q_rows = np.ascontiguousarray(q_rows, dtype=float)
        q_dot_rows = np.ascontiguousarray(q_dot_rows, dtype=float)
        if q_rows.ndim != 2 or q_rows.shape[1] != self.dof or q_dot_rows.shape != q_rows.shape:
            raise ModelError('q_rows', (q_rows.shape, q_dot_rows.shape),
                             f'expected two arrays of shape (N, {self.dof})')
        out = np.empty(len(q_rows))
        kinetic_energies(q_rows, q_dot_rows, self._chain, self._extra, self._body_inertia, out)
        return out

    def inverse_dynamics(self, q: ArrayLike, q_dot: ArrayLike, q_ddot: ArrayLike,
                         gravity: bool = True) -> np.ndarray:
        """R(x) q_ddot + C(x, q_dot) q_dot (+ g(x)) by Newton-Euler (computed torque only).

        Uses every body's full inertial parameters, which the thesis's laws never need.
        """
        return inverse_dynamics(self.kinematics(q), q_dot, q_ddot, gravity)

    def __repr__(self) -> str:
        """Summarise the chain."""
        return (f'RobotModel({self.base_link} -> {self.tip_link}, '
                f'joints={list(self.joint_names)}, mass={self.body_masses.sum():.3f} kg, '
                f'g={self.gravity_world.tolist()})')
