"""PyBullet rigid-body plant of a torque-controlled serial arm.

The plant is the true arm: it knows nothing of amplifiers, friction or
sensors (see :mod:`sim_bridge.emulated_arm`). It is faithful by default
(SPEC §5): inertias from the URDF, every default velocity motor disabled,
link damping 0, the URDF's joint damping ignored.

Physics step policy. PyBullet integrates with a fixed step dt
(semi-implicit Euler). A caller holding a command over a servo period P
that is not a multiple of its largest acceptable step h uses
``n = ceil(P / h)`` substeps of ``P / n`` (:func:`substep_plan`; e.g. 9.8 ms
with h = 1 ms gives 10 × 0.98 ms) and sets that step with
:meth:`Plant.set_time_step` (a no-op when unchanged). :attr:`Plant.time_s`
is exact bookkeeping of the steps taken, not a float accumulator.

Several plants may live in one process: each owns its physics client, and
every PyBullet call names it.
"""

import math
import os
import tempfile

import numpy as np
import pybullet

from sim_bridge.urdf_check import check_urdf
from takegaki_control.errors import ConfigError, ConfigTypeError, InputError, ModelError
from takegaki_control.validation import boolean, integer, real

_MOVABLE = (pybullet.JOINT_REVOLUTE, pybullet.JOINT_PRISMATIC)
#: The identity rotation as a PyBullet quaternion (x, y, z, w).
IDENTITY_QUATERNION = (0.0, 0.0, 0.0, 1.0)


def substep_plan(period_s, max_step_s):
    """Split a period into equal physics substeps no longer than ``max_step_s``.

    Args:
        period_s: Length of the period, s, > 0.
        max_step_s: Largest acceptable physics step, s, > 0.

    Returns:
        tuple: (count, step_s) with count = ceil(period / max_step) (a
        relative slack of 1e-9 keeps 0.05 / 0.001 at 50) and
        step_s = period_s / count.

    Raises:
        InputError: A non-finite or non-positive argument.
    """
    for name, value in (('period_s', period_s), ('max_step_s', max_step_s)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
            raise InputError(name, value, 'expected a finite time > 0 in s')
    count = max(1, math.ceil(period_s / max_step_s * (1.0 - 1e-9)))
    return count, period_s / count


def load_urdf_text(urdf_xml, client_id, **kwargs):
    """Load a URDF given as text into a physics client; return the body id.

    The text is checked first (:func:`~sim_bridge.urdf_check.check_urdf`).
    PyBullet loads only from files, so the text goes through a temporary
    file that is removed again. Meshes referenced by relative paths are not
    supported.

    Raises:
        ModelError: The URDF is one PyBullet would crash on or alter, naming
            the element at fault.
    """
    check_urdf(urdf_xml)
    return _load_checked_text(urdf_xml, client_id, **kwargs)


def _load_checked_text(urdf_xml, client_id, **kwargs):
    handle, path = tempfile.mkstemp(suffix='.urdf', prefix='sim_bridge_')
    try:
        with os.fdopen(handle, 'w') as stream:
            stream.write(urdf_xml)
        return pybullet.loadURDF(path, physicsClientId=client_id, **kwargs)
    finally:
        os.remove(path)


class Plant:
    """A fixed-base arm in its own PyBullet DIRECT client, driven by joint torques.

    Args:
        urdf_path: Path of the arm's URDF.
        initial_positions: Joint angles at t = 0, rad: a sequence in
            :attr:`joint_names` order or a mapping name → angle (missing
            joints 0). None = all zero.
        time_step_s: Physics step, s, > 0 (change with :meth:`set_time_step`).
        gravity_mps2: Magnitude of gravity along −z, m/s², ≥ 0.
        link_damping: PyBullet linear and angular link damping, ≥ 0
            (0 = faithful rigid body; PyBullet's own default is 0.04).
        urdf_joint_damping: If True, apply the URDF's joint damping as a
            torque −b·q̇ (float64, computed here each step); if False
            (default) ignore it. PyBullet's own application of it is always
            switched off.
        solver_iterations: Constraint-solver iterations per step (joint
            limits, payloads, the crank grip), ≥ 1.
        urdf_xml: URDF text to load instead of ``urdf_path`` (pass
            ``urdf_path=None``).

    Raises:
        ConfigError, ConfigTypeError: An invalid argument, naming it.
        ModelError: The URDF is one PyBullet would crash on or alter
            (:func:`~sim_bridge.urdf_check.check_urdf`; several roots, NaN,
            negative mass, an unphysical inertia, ...). ``field`` is
            ``urdf_path.<element>`` or ``robot_description.<element>``, e.g.
            ``urdf_path.link[orphan]``; nothing is loaded into PyBullet then.
    """

    def __init__(self, urdf_path, initial_positions=None, time_step_s=1e-3, gravity_mps2=9.8,
                 link_damping=0.0, urdf_joint_damping=False, solver_iterations=200,
                 urdf_xml=None):
        time_step_s = real('time_step_s', time_step_s, minimum=0.0, strict=True)
        gravity_mps2 = real('gravity_mps2', gravity_mps2, minimum=0.0)
        link_damping = real('link_damping', link_damping, minimum=0.0)
        self._urdf_damped = boolean('urdf_joint_damping', urdf_joint_damping)
        solver_iterations = integer('solver_iterations', solver_iterations, minimum=1)
        if urdf_xml is None and not (isinstance(urdf_path, (str, os.PathLike))
                                     and os.path.isfile(urdf_path)):
            raise ConfigError('urdf_path', urdf_path, 'expected the path of a URDF file')
        field = 'robot_description' if urdf_xml is not None else 'urdf_path'
        try:
            robot = check_urdf(urdf_xml if urdf_xml is not None else os.fspath(urdf_path))
        except ModelError as error:
            raise error.prefixed(field) from None
        self._client = pybullet.connect(pybullet.DIRECT)
        self._hooks = []
        try:
            self._setup(robot, urdf_path, urdf_xml, time_step_s, gravity_mps2, link_damping,
                        solver_iterations)
            if initial_positions is not None:
                self.reset_state(self._as_initial_positions(initial_positions))
        except BaseException:
            pybullet.disconnect(physicsClientId=self._client)
            self._client = None
            raise

    @classmethod
    def from_urdf_xml(cls, urdf_xml, **kwargs):
        """Build a plant from URDF text (e.g. a ``robot_description`` parameter)."""
        if not isinstance(urdf_xml, str):
            raise ConfigTypeError('robot_description', urdf_xml, 'URDF XML text')
        return cls(None, urdf_xml=urdf_xml, **kwargs)

    def _setup(self, robot, urdf_path, urdf_xml, time_step_s, gravity_mps2, link_damping,
               solver_iterations):
        client = self._client
        pybullet.setPhysicsEngineParameter(
            fixedTimeStep=time_step_s, numSubSteps=0, numSolverIterations=solver_iterations,
            deterministicOverlappingPairs=1, physicsClientId=client)
        pybullet.setGravity(0.0, 0.0, -gravity_mps2, physicsClientId=client)
        flags = pybullet.URDF_USE_INERTIA_FROM_FILE
        field = 'robot_description' if urdf_xml is not None else 'urdf_path'
        try:
            if urdf_xml is not None:
                body = _load_checked_text(urdf_xml, client, useFixedBase=True, flags=flags)
            else:
                body = pybullet.loadURDF(os.fspath(urdf_path), useFixedBase=True, flags=flags,
                                         physicsClientId=client)
        except pybullet.error as error:
            raise ConfigError(field, urdf_path if urdf_xml is None else '<xml>',
                              f'PyBullet cannot load it ({error})') from None
        self._body = body
        self._gravity_mps2 = gravity_mps2
        self._link_damping = link_damping
        pybullet.changeDynamics(body, -1, linearDamping=link_damping,
                                angularDamping=link_damping, physicsClientId=client)
        self._link_names = [pybullet.getBodyInfo(body, physicsClientId=client)[0].decode()]
        names, indices, damping = [], [], []
        for j in range(pybullet.getNumJoints(body, physicsClientId=client)):
            info = pybullet.getJointInfo(body, j, physicsClientId=client)
            self._link_names.append(info[12].decode())
            if info[2] == pybullet.JOINT_FIXED:
                continue
            if info[2] not in _MOVABLE:
                raise ModelError(f'joint[{info[1].decode()}].type', info[2],
                                 'expected a revolute, continuous, prismatic or fixed joint')
            names.append(info[1].decode())
            indices.append(j)
            damping.append(info[6])
            pybullet.changeDynamics(body, j, jointDamping=0.0, physicsClientId=client)
        self._joint_names = tuple(names)
        self._joint_indices = indices
        self._effort_limits = np.array([robot.joints[name].effort for name in names])
        self._urdf_damping = np.array(damping, dtype=np.float64)
        self._dof = len(indices)
        pybullet.setJointMotorControlArray(body, indices, pybullet.VELOCITY_CONTROL,
                                           forces=[0.0] * self._dof, physicsClientId=client)
        self._masses = [pybullet.getDynamicsInfo(body, j, physicsClientId=client)[0]
                        for j in range(len(self._link_names) - 1)]
        self._q = np.zeros(self._dof)
        self._qd = np.zeros(self._dof)
        self._zeros = [0.0] * self._dof
        self._stale = True
        self._time_step_s = time_step_s
        self._time_base_s = 0.0
        self._steps = 0

    def _as_initial_positions(self, initial_positions):
        if isinstance(initial_positions, dict):
            positions = np.zeros(self._dof)
            for name, value in initial_positions.items():
                if name not in self._joint_names:
                    raise ConfigError(f'initial_positions.{name}', value,
                                      f'unknown joint; expected one of {list(self._joint_names)}')
                positions[self._joint_names.index(name)] = real(
                    f'initial_positions.{name}', value)
            return positions
        if isinstance(initial_positions, (str, bytes)):
            raise ConfigTypeError('initial_positions', initial_positions,
                                  'a sequence of floats or a mapping joint name → rad')
        try:
            positions = np.array(initial_positions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ConfigTypeError('initial_positions', initial_positions,
                                  'a sequence of floats or a mapping joint name → rad') from None
        if positions.shape != (self._dof,) or not np.all(np.isfinite(positions)):
            raise ConfigError('initial_positions', initial_positions,
                              f'expected {self._dof} finite angles, one per joint')
        return positions

    # --- identity -------------------------------------------------------------------------

    @property
    def client_id(self):
        """int: The PyBullet physics client of this plant."""
        return self._client

    @property
    def body_id(self):
        """int: The arm's body id in :attr:`client_id`."""
        return self._body

    @property
    def joint_names(self):
        """Names of the movable joints in URDF order (tuple of str)."""
        return self._joint_names

    @property
    def dof(self):
        """int: Number of movable joints n."""
        return self._dof

    @property
    def effort_limits(self):
        """np.ndarray: The URDF's effort limits per joint, N·m (N), inf where none (a copy)."""
        return self._effort_limits.copy()

    @property
    def link_names(self):
        """Link names (tuple of str); entry k is PyBullet link index k − 1 (base first)."""
        return tuple(self._link_names)

    @property
    def gravity_mps2(self):
        """float: Magnitude of gravity along −z, m/s²."""
        return self._gravity_mps2

    @property
    def link_damping(self):
        """float: The linear and angular link damping set on the body."""
        return self._link_damping

    @property
    def urdf_joint_damping(self):
        """np.ndarray: The URDF's joint damping b per joint, N·m·s/rad (a copy)."""
        return self._urdf_damping.copy()

    def link_index(self, link):
        """Return the PyBullet link index (−1 = base) of a link name or index.

        Raises:
            ConfigError: Unknown name or index out of range (field ``link``).
        """
        if isinstance(link, str):
            if link not in self._link_names:
                raise ConfigError('link', link,
                                  f'unknown link; expected one of {self._link_names}')
            return self._link_names.index(link) - 1
        if isinstance(link, bool) or not isinstance(link, int) or not (
                -1 <= link < len(self._link_names) - 1):
            raise ConfigError('link', link, 'expected a link name or a PyBullet link index')
        return link

    # --- time -----------------------------------------------------------------------------

    @property
    def time_s(self):
        """float: Simulated time since construction, s."""
        return self._time_base_s + self._steps * self._time_step_s

    @property
    def time_step_s(self):
        """float: Current physics step, s."""
        return self._time_step_s

    def set_time_step(self, time_step_s):
        """Change the physics step (no-op if unchanged); :attr:`time_s` stays exact.

        Raises:
            InputError: ``time_step_s`` is not a finite number > 0.
        """
        if time_step_s == self._time_step_s:
            return
        if not (isinstance(time_step_s, (int, float)) and math.isfinite(time_step_s)
                and time_step_s > 0.0):
            raise InputError('time_step_s', time_step_s, 'expected a finite time > 0 in s')
        self._time_base_s = self.time_s
        self._steps = 0
        self._time_step_s = float(time_step_s)
        pybullet.setPhysicsEngineParameter(fixedTimeStep=self._time_step_s,
                                           physicsClientId=self._client)

    # --- state ----------------------------------------------------------------------------

    def _refresh(self):
        if self._stale:
            states = pybullet.getJointStates(self._body, self._joint_indices,
                                             physicsClientId=self._client)
            q, qd = self._q, self._qd
            for i, state in enumerate(states):
                q[i] = state[0]
                qd[i] = state[1]
            self._stale = False

    @property
    def positions(self):
        """np.ndarray: True joint angles, rad (a copy), shape (n,)."""
        self._refresh()
        return self._q.copy()

    @property
    def velocities(self):
        """np.ndarray: True joint velocities, rad/s (a copy), shape (n,)."""
        self._refresh()
        return self._qd.copy()

    def state_buffers(self):
        """Return the internal (positions, velocities) arrays, refreshed.

        For per-substep loops that must not allocate: the arrays are
        overwritten by the next read after a step; never modify them.
        """
        self._refresh()
        return self._q, self._qd

    def reset_state(self, positions, velocities=None):
        """Teleport the arm to ``positions`` (rad) with ``velocities`` (rad/s, default 0).

        Bodies attached by constraints (payloads, crank) are not moved.

        Raises:
            InputError: Wrong length or a non-finite entry.
        """
        q = self._checked_vector('positions', positions)
        qd = np.zeros(self._dof) if velocities is None else self._checked_vector(
            'velocities', velocities)
        for j, angle, rate in zip(self._joint_indices, q, qd):
            pybullet.resetJointState(self._body, j, float(angle), float(rate),
                                     physicsClientId=self._client)
        self._stale = True

    def _checked_vector(self, field, value):
        try:
            vector = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError(field, value, f'expected {self._dof} floats') from None
        if vector.shape != (self._dof,) or not np.all(np.isfinite(vector)):
            raise InputError(field, value, f'expected {self._dof} finite values, one per joint')
        return vector

    # --- stepping -------------------------------------------------------------------------

    def add_pre_step_hook(self, hook):
        """Call ``hook()`` before every physics step (after the joint torques are set).

        Used by attached bodies that need a force re-applied each step (the
        crank's bearing damping); forces set in a hook last one step.
        """
        self._hooks.append(hook)

    def step_once(self, joint_torques):
        """Apply joint torques for one physics step and take the step.

        Args:
            joint_torques: Torques in :attr:`joint_names` order, N·m (forces
                for prismatic joints, N); they act for this step only.

        Raises:
            InputError: Wrong length or a non-finite torque.
        """
        if (type(joint_torques) is np.ndarray and joint_torques.shape == self._q.shape
                and joint_torques.dtype == np.float64):
            forces = joint_torques.tolist()  # the loop's case: n floats, one check each
            if all(map(math.isfinite, forces)):
                self.step_unchecked(forces)
                return
        self.step_unchecked(self._checked_vector('joint_torques', joint_torques).tolist())

    def step_unchecked(self, joint_torques):
        """As :meth:`step_once` for an already validated list of n floats (hot path)."""
        if self._urdf_damped:
            self._refresh()
            joint_torques = [t - b * v for t, b, v in
                             zip(joint_torques, self._urdf_damping, self._qd)]
        client = self._client
        pybullet.setJointMotorControlArray(self._body, self._joint_indices,
                                           pybullet.TORQUE_CONTROL, forces=joint_torques,
                                           physicsClientId=client)
        for hook in self._hooks:
            hook()
        pybullet.stepSimulation(physicsClientId=client)
        self._steps += 1
        self._stale = True

    # --- dynamics and kinematics ----------------------------------------------------------

    def _state_list(self, q):
        if q is None:
            self._refresh()
            return self._q.tolist()
        return self._checked_vector('q', q).tolist()

    def mass_matrix(self, q=None):
        """Joint-space inertia R(q), kg·m², shape (n, n); q defaults to the true state."""
        return np.array(pybullet.calculateMassMatrix(self._body, self._state_list(q),
                                                     physicsClientId=self._client))

    def inverse_dynamics(self, q, qd, qdd):
        """Joint torques that give accelerations ``qdd`` at (q, qd), arm alone, N·m."""
        return np.array(pybullet.calculateInverseDynamics(
            self._body, self._state_list(q), self._checked_vector('qd', qd).tolist(),
            self._checked_vector('qdd', qdd).tolist(), physicsClientId=self._client))

    def gravity_torque(self, q=None):
        """Torque g(q) holding the bare arm still at q, N·m; q defaults to the true state."""
        return np.array(pybullet.calculateInverseDynamics(
            self._body, self._state_list(q), self._zeros, self._zeros,
            physicsClientId=self._client))

    def inertial_frame(self, link):
        """Return the (position, quaternion) of a link's centre-of-mass frame in its link frame."""
        info = pybullet.getDynamicsInfo(self._body, self.link_index(link),
                                        physicsClientId=self._client)
        return info[3], info[4]

    def point_in_com_frame(self, link, point_local_m):
        """Express a point given in a link's URDF frame in that link's COM frame.

        PyBullet's constraints, Jacobians and link states all refer to the
        centre-of-mass frame (SPEC §5).
        """
        position, orientation = self.inertial_frame(link)
        inverse = pybullet.invertTransform(position, orientation)
        return pybullet.multiplyTransforms(inverse[0], inverse[1],
                                           [float(v) for v in point_local_m],
                                           IDENTITY_QUATERNION)[0]

    def link_frame_pose(self, link):
        """World (position, quaternion) of a link's URDF frame at the true state.

        Positions carry PyBullet's single-precision error (≈ 5e-8 m).
        """
        index = self.link_index(link)
        if index == -1:
            com = pybullet.getBasePositionAndOrientation(self._body, physicsClientId=self._client)
            inverse = pybullet.invertTransform(*self.inertial_frame(-1))
            return pybullet.multiplyTransforms(com[0], com[1], inverse[0], inverse[1])
        state = pybullet.getLinkState(self._body, index, computeForwardKinematics=True,
                                      physicsClientId=self._client)
        return state[4], state[5]

    def com_pose(self, link):
        """World (position, quaternion) of a link's centre-of-mass frame at the true state."""
        index = self.link_index(link)
        if index == -1:
            return pybullet.getBasePositionAndOrientation(self._body,
                                                          physicsClientId=self._client)
        state = pybullet.getLinkState(self._body, index, computeForwardKinematics=True,
                                      physicsClientId=self._client)
        return state[0], state[1]

    def point_world(self, link, point_local_m=(0.0, 0.0, 0.0)):
        """World position of a point fixed in a link's URDF frame, m, shape (3,)."""
        position, orientation = self.link_frame_pose(link)
        return np.array(pybullet.multiplyTransforms(
            position, orientation, [float(v) for v in point_local_m], IDENTITY_QUATERNION)[0])

    def point_jacobian(self, link, point_local_m=(0.0, 0.0, 0.0), q=None):
        """Linear Jacobian ∂p/∂q of a point fixed in a link's URDF frame, shape (3, n).

        PyBullet 3.2.7's ``calculateJacobian`` takes the point about the link
        frame origin (unlike constraint frames, which are about the centre of
        mass); checked against finite differences in the tests.
        """
        index = self.link_index(link)
        linear, _ = pybullet.calculateJacobian(
            self._body, index, [float(v) for v in point_local_m],
            self._state_list(q), self._zeros, self._zeros, physicsClientId=self._client)
        return np.array(linear)

    def kinetic_energy(self):
        """½ q̇ᵀ R(q) q̇ of the arm alone at the true state, J."""
        self._refresh()
        return 0.5 * float(self._qd @ self.mass_matrix() @ self._qd)

    def potential_energy(self):
        """Σ mᵢ g zᵢ of the arm's links (centres of mass) at the true state, J."""
        states = pybullet.getLinkStates(self._body, list(range(len(self._masses))),
                                        computeForwardKinematics=True,
                                        physicsClientId=self._client)
        return self._gravity_mps2 * sum(m * s[0][2] for m, s in zip(self._masses, states))

    # --- lifetime -------------------------------------------------------------------------

    @property
    def closed(self):
        """bool: True once :meth:`close` has run."""
        return self._client is None

    def close(self):
        """Disconnect the physics client (idempotent); every body in it goes."""
        if self._client is not None:
            pybullet.disconnect(physicsClientId=self._client)
            self._client = None

    def __enter__(self):
        """Return the plant for a ``with`` block that closes it."""
        return self

    def __exit__(self, *exc_info):
        """Close the plant."""
        self.close()
