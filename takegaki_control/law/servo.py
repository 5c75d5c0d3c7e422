"""The servo: one object that turns a joint state into joint torques, every law of the thesis.

    u = g(x_bias) - J^T [ W e + Q2 (y_dot - y_ref_dot) + S int e ] - Q1 x_dot

covers (3-19) task-space regulation with joint and/or task damping and free
(zero-gain) components, (3-15)/(3-16) (Q2 = 0 or Q1 = 0), (3-36) joint PD with
the gravity bias at the target (a joint servo system, J = M constant), (3-33)
constrained tasks (zero gain on the components the environment fixes), (4-3)
tracking (y_ref_dot feedforward) and (4-15) integral action. With an
adaptive section the bracket becomes (5-4), K1 de + K2 e - K3 y_ref_ddot - k,
with K1..k adapted by (5-11). Nothing here inverts the inertia matrix or J.

With a ``computed_torque`` section the servo runs instead the computed-torque
baseline of :mod:`~takegaki_control.law.computed_torque` (inverse dynamics
from the full model, for comparison only; never the default).

Safety (docs/servo_node.md, "Plausibility and faults"): states, sensor
readings and targets outside :mod:`~takegaki_control.law.plausibility`'s bounds
raise ``InputError``; stamps follow :class:`~takegaki_control.law.time_base.TimeBase`
(a bad stamp or a restarted clock is recovered from; after a restart the
servo holds the y of its first new state); and a cycle whose law torque is
not finite commands the safe torque g(x) within the effort limits instead,
with ``ServoRecord.fault`` set. So every torque returned is finite and
within the effort limits.
"""

from dataclasses import dataclass, replace
import math
from typing import Any, cast, Iterable, Mapping, Optional, Union

import numpy as np
from numpy.typing import ArrayLike

from takegaki_control.errors import ConfigError, InputError
from takegaki_control.law.adaptation import AdaptiveCompensator
from takegaki_control.law.computed_torque import ComputedTorqueLaw
from takegaki_control.law.integral_action import IntegralAction
from takegaki_control.law.law_kernel import law_layout, law_pass, pack_law, spring_energy
from takegaki_control.law.plausibility import StateBounds, TargetBounds
from takegaki_control.law.servo_config import (AdaptiveConfig, computed_torque_problem, Gains,
                                               ServoConfig)
from takegaki_control.law.time_base import TimeBase
from takegaki_control.law.velocity_estimator import VelocityEstimator
from takegaki_control.model.chain_kernel import servo_pass
from takegaki_control.model.kinematics import Kinematics
from takegaki_control.model.robot_model import RobotModel
from takegaki_control.references import make_reference, Reference
from takegaki_control.task import TaskSpace
from takegaki_control.task.joint_positions import joint_space_map
from takegaki_control.validation import wrap_angle

#: ``ServoRecord.fault`` of a cycle whose law torque was not finite.
FAULT_TORQUE_NOT_FINITE = 'torque_not_finite'
#: Reference kinds that can hold a value (a restarted clock holds with the same kind).
_HOLDING_KINDS = ('step', 'ramp', 'linear', 'cubic')


@dataclass(slots=True)
class ServoRecord:
    """What one servo cycle computed (task units; torques in N m).

    Attributes:
        t_s: Servo time of the state, s.
        y, y_dot: Task value and rate.
        y_ref, y_ref_dot, y_ref_ddot: Reference sample.
        error: y - y_ref.
        potential_energy: 1/2 e^T W e (K2 with adaptation, the one this cycle's
            torque used), the spring part of H.
        joint_velocity: Joint velocity used (measured or differenced).
        integral: The running integral of the error after this cycle's update
            (zero until the integral first acts; kept, not reset, afterwards).
        integral_active: Whether the integral acted this cycle.
        torque_unclamped: The law's torque before effort limits.
        torque: The torque commanded.
        saturated: Per joint, whether the effort limit clamped it.
        adaptive: ``{'K1', 'K2', 'K3', 'k'}`` copies after this cycle's update, or None.
        fault: None, or :data:`FAULT_TORQUE_NOT_FINITE`: the law's torque was not
            finite, ``torque`` is the safe g(x) (zeros if that is not finite either)
            and the integral and adaptation did not update.
        time_event: The time base's step kind (``TimeStep.kind``: ``start``, ``next``,
            ``gap``, ``outlier``, ``restart``).
        states_missed: States missing from the stamp sequence before this one
            (``TimeStep.missed``).
    """

    t_s: float
    y: np.ndarray
    y_dot: np.ndarray
    y_ref: np.ndarray
    y_ref_dot: np.ndarray
    y_ref_ddot: np.ndarray
    error: np.ndarray
    potential_energy: float
    joint_velocity: np.ndarray
    integral: np.ndarray
    integral_active: bool
    torque_unclamped: np.ndarray
    torque: np.ndarray
    saturated: np.ndarray
    adaptive: Optional[dict] = None
    fault: Optional[str] = None
    time_event: str = 'next'
    states_missed: int = 0


class Servo:
    """Task-space feedback control with gravity compensation for one robot model.

    Args:
        model: ``RobotModel`` of the arm (gravity, kinematics).
        config: ``ServoConfig``.
        clock_jump_s: The time base's clock jump J (``TimeBase``), s, or None for
            none (no gap or restart rule: every stamp must increase).

    Raises:
        ConfigError: The config's target is out of reach, or ``gravity_bias`` needs
            a joint servo system.
    """

    def __init__(self, model: RobotModel, config: ServoConfig,
                 clock_jump_s: Optional[float] = None) -> None:
        """Build the task space, integral and adaptation state from the config."""
        self.model = model
        self.config = config
        self.task = TaskSpace.from_spec(model, config.system, config.cylinder_centre)
        self.gains = config.gains
        self.effort_limits = (model.effort_limits if config.effort_limits is None
                              else config.effort_limits)
        self._negative_limits = -self.effort_limits
        self._joint_map = joint_space_map(self.task)
        if config.gravity_bias != 'current' and self._joint_map is None:
            raise ConfigError('gravity_bias', config.gravity_bias,
                              "'target' and 'reference' need a joint servo system")
        self._periodic = np.flatnonzero(self.task.periodic) if self.task.periodic.any() else None
        self._needs = self.task.needs_measurements
        self.state_bounds = StateBounds(model)
        self.target_bounds = TargetBounds(self.task)
        if config.reference.target is not None:
            problem = self.target_bounds.problem(config.reference.target)
            if problem is not None:
                raise ConfigError('reference.target', config.reference.target.tolist(), problem)
        self.time_base = TimeBase(clock_jump_s)
        self._holding = False
        self._velocity = VelocityEstimator(model.dof, config.velocity_cutoff_hz)
        self.integral = IntegralAction(config.integral, self.task.dimension)
        self.adaptive = (None if config.adaptive is None
                         else AdaptiveCompensator(config.adaptive))
        self.computed_torque: Optional[ComputedTorqueLaw] = None
        if config.computed_torque is not None:
            problem = computed_torque_problem(self.task)
            if problem is not None:
                raise ConfigError('system', config.system, problem)
            self.computed_torque = ComputedTorqueLaw(config.computed_torque, self.task,
                                                     self._joint_map)
        self.reference: Optional[Reference] = None
        self._pending_target: Optional[np.ndarray] = None
        self._bias_cache = None
        self._continuous_y = None
        layout = law_layout(self.task.dimension, model.dof)
        self._law_size = layout['size']
        self._law_slices = tuple(layout[name] for name in (
            'y_dot', 'error', 'error_rate', 'torque_unclamped', 'torque', 'saturated'))
        self._law_scalars = layout['potential_energy'], layout['finite']
        self._pack_law()
        self._load_kernels()

    def _load_kernels(self):
        # Compile (first run) or load from the disk cache the kernels a cycle calls, now
        # rather than in the first cycle; on zeros, whatever the task's Python rows need.
        n, m = self.model.dof, self.task.dimension
        buffer = np.empty(self.task._pass_size)
        servo_pass(np.zeros(n), self.task._constants, buffer)
        if self._law_constants is not None:
            law_pass(buffer, np.zeros(n), np.zeros(m), np.zeros(m), np.zeros(n), np.zeros(m),
                     False, self._law_constants, np.empty(self._law_size))

    def _pack_law(self):
        # The plain law runs compiled (law_kernel); adaptation, computed torque and
        # periodic components keep the numpy code.
        self._law_constants = None
        self._law_gains = self.gains
        if self.adaptive is None and self.computed_torque is None and self._periodic is None:
            gains = self.gains
            self._law_constants = pack_law(
                gains.W, gains.Q2, gains.Q1, gains.S, self.effort_limits,
                self.task._value_slice.start, self.task._jacobian_slice.start,
                self.config.velocity_feedforward)

    @property
    def names(self) -> tuple[str, ...]:
        """Task component names."""
        return self.task.names

    def update_gains(self, changes: Mapping[str, Any]) -> None:
        """Replace some of W, Q1, Q2, S atomically (all validated before any applies).

        The integral state is kept as the integral of the error, so a new S
        scales it and no torque jumps beyond what the new gains imply.

        Raises:
            ConfigError: A change is invalid; the old gains stay in force.
        """
        self.use_gains(self.gains.updated(changes))

    def use_gains(self, gains: Gains) -> None:
        """Take already validated gains (of this servo's sizes) from the next cycle.

        Args:
            gains: ``Gains``, e.g. of a ServoConfig validated for this task space.
        """
        self.gains = gains
        self.config = replace(self.config, gains=gains)

    def update_adaptive(self, adaptive: AdaptiveConfig,
                        reset_gains: Iterable[str] = ()) -> None:
        """Take new adaptation settings (rates, Lambda, cut-off) from the next cycle.

        Args:
            adaptive: A validated ``AdaptiveConfig`` of the same task size.
            reset_gains: Names among ``K1``, ``K2``, ``K3``, ``k`` whose current
                (adapting) value is set to the new configuration's; the others
                keep adapting from where they are.
        """
        if self.adaptive is None:
            raise ConfigError('adaptive', None, 'this servo was built without adaptation')
        unknown = sorted(set(reset_gains) - {'K1', 'K2', 'K3', 'k'})
        if unknown:
            raise ConfigError('adaptive.reset_gains', unknown, 'names are K1, K2, K3, k')
        m = self.task.dimension
        if adaptive.K1.shape != (m, m) or adaptive.k.shape != (m,):
            raise ConfigError('adaptive', adaptive.K1.shape,
                              f'expected gains for {m} task components')
        for name in reset_gains:
            setattr(self.adaptive, name, getattr(adaptive, name).copy())
        self.adaptive.config = adaptive
        self.config = replace(self.config, adaptive=adaptive)

    def set_target(self, target: ArrayLike) -> None:
        """A new final target; from the next cycle the reference restarts from y_ref there.

        Args:
            target: Final value in task coordinates.
        """
        try:
            target = np.array(target, dtype=float)
        except (TypeError, ValueError):
            raise InputError('target', target, f'expected {self.task.dimension} finite values '
                             f'{list(self.names)}') from None
        if target.shape != (self.task.dimension,) or not np.isfinite(target).all():
            raise InputError('target', target.tolist(),
                             f'expected {self.task.dimension} finite values {list(self.names)}')
        problem = self.target_bounds.problem(target)
        if problem is not None:
            raise InputError('target', target.tolist(), problem)
        self._pending_target = target

    def reset(self) -> None:
        """Forget the reference, integral, adaptation and velocity history."""
        self.reference = None
        self._pending_target = None
        self.time_base.reset()
        self._holding = False
        self._bias_cache = None
        self._continuous_y = None
        self._velocity.reset()
        self.integral.reset()
        if self.adaptive is not None:
            self.adaptive.reset()
        if self.computed_torque is not None:
            self.computed_torque.reset()

    def _joint_velocity(self, t_s, q, q_dot):
        if q_dot is not None:
            # Keep the estimator warm: a later state without velocity differences from here.
            self._velocity.observe(t_s, q, q_dot)
            return q_dot
        return self._velocity.update(t_s, q)

    def _restart_time_base(self):
        """A restarted clock: forget the reference and the histories; hold the next y."""
        self.reference = None
        self._holding = True
        self._bias_cache = None
        self._continuous_y = None
        self._velocity.reset()

    def _hold_reference(self, y, t_s):
        reference = self.config.reference
        if reference.kind in _HOLDING_KINDS:
            return make_reference(reference.kind, y, y, start_time_s=t_s, **reference.parameters)
        return make_reference('step', y, y, start_time_s=t_s)

    def _gravity(self, kinematics, sample):
        bias = self.config.gravity_bias
        if bias == 'current':
            return kinematics.gravity()  # (3-19)
        if bias == 'target':
            if self._bias_cache is None or self._bias_cache[0] is not self.reference:
                q_target = np.linalg.solve(self._joint_map, self.reference.target)
                self._bias_cache = (self.reference, self.model.gravity(q_target))  # (3-36)
            return self._bias_cache[1]
        return self.model.gravity(np.linalg.solve(self._joint_map, sample.position))

    def _continuous(self, y):
        """Return y with its periodic components unwrapped along the run, for the reference."""
        if self._periodic is None:
            return y
        if self._continuous_y is None:
            return y.copy()
        continuous = y.copy()
        index = self._periodic
        previous = self._continuous_y[index]
        continuous[index] = previous + wrap_angle(y[index] - previous)
        return continuous

    def _reference_sample(self, t_s, y):
        if self.reference is None:
            self.reference = (self._hold_reference(y, t_s) if self._holding
                              else self.config.reference.build(y, t_s))
        if self._pending_target is not None:
            self.reference = self.reference.restarted(t_s, self._pending_target, measured=y)
            self._pending_target = None
        return self.reference.sample(t_s, measured=y)

    def _numpy_law(self, t_s, q, kinematics, jacobian, joint_velocity, sample, error,
                   error_rate, y_dot):
        """Return (unclamped torque, potential energy, acceleration_on) of the numpy laws."""
        gains = self.gains
        reference = cast(Reference, self.reference)
        acceleration_on = True
        if self.computed_torque is not None:
            joint_error, joint_error_rate, joint_acceleration = self.computed_torque.joint_errors(
                q, joint_velocity, error, y_dot - sample.velocity, sample.position,
                sample.velocity, sample.acceleration)
            torque_unclamped = self.computed_torque.torque(
                kinematics, joint_velocity, joint_error, joint_error_rate, joint_acceleration)
            potential_energy = spring_energy(joint_error, self.computed_torque.config.Kp)
            return torque_unclamped, potential_energy, acceleration_on
        if self.adaptive is None:
            task_force = gains.W @ error + gains.Q2 @ error_rate  # (3-19), (4-3)
            stiffness = gains.W
        else:
            acceleration_on = not (self.adaptive.config.k3_cutoff
                                   and t_s > reference.start_time_s + reference.duration_s / 2)
            task_force = self.adaptive.task_force(error, error_rate, sample.acceleration,
                                                  acceleration_on)  # (5-4)
            stiffness = self.adaptive.K2
        potential_energy = spring_energy(error, stiffness)  # before (5-11) moves K2
        if self.integral.started:
            task_force = task_force + gains.S @ self.integral.value  # (4-15)
        torque_unclamped = (self._gravity(kinematics, sample) - jacobian.T @ task_force
                            - gains.Q1 @ joint_velocity)
        return torque_unclamped, potential_energy, acceleration_on

    def step(self, t_s: float, q: ArrayLike, q_dot: Optional[ArrayLike] = None,
             measured: Optional[Mapping[str, float]] = None) -> tuple[np.ndarray, 'ServoRecord']:
        """One servo cycle.

        Args:
            t_s: Time of the state (servo clock), s; strictly increasing.
            q: Joint positions, rad or m.
            q_dot: Joint velocities, or None to difference positions.
            measured: Sensor readings a coordinate needs, e.g. ``{'crank': phi}``.

        Returns:
            tuple: (torque (n,), ``ServoRecord``).

        Raises:
            InputError: Non-finite, implausible (``plausibility``) or mis-shaped
                state, or a stale stamp (``TimeBase``); the servo's state is
                unchanged (but for a restart candidate's stamp), so the caller
                can hold a safe command.
        """
        bounds = self.state_bounds
        t_s = bounds.check_stamp(t_s)
        q = bounds.check_position(q)
        if q_dot is not None and self.config.velocity_source == 'measured':
            q_dot = bounds.check_velocity(q_dot)
        else:
            q_dot = None
        if self._needs:
            if measured is None:
                measured = {}
            missing = [name for name in self._needs if name not in measured]
            if missing:
                raise InputError(f'measured.{missing[0]}', None,
                                 f'the {missing[0]} coordinate needs its sensor reading')
            measured = {name: bounds.check_reading(name, measured[name]) for name in self._needs}
        time_step = self.time_base.advance(t_s)
        if time_step.kind == 'restart':
            self._restart_time_base()
        elif time_step.kind in ('gap', 'outlier'):
            self._velocity.reset()
        kinematics, y, jacobian = self.task.evaluate_at(q, measured)
        joint_velocity = self._joint_velocity(t_s, q, q_dot)
        continuous_y = self._continuous(y)
        sample = self._reference_sample(t_s, continuous_y)
        period_s = time_step.integration_period_s
        self._continuous_y = continuous_y

        gains = self.gains
        reference = cast(Reference, self.reference)  # set by _reference_sample
        switch_on_s = self.integral.switch_on_s(reference.start_time_s, reference.duration_s)
        integral_on = t_s >= switch_on_s
        if gains is not self._law_gains:  # new gains (use_gains, or set directly)
            self._pack_law()
        if self._law_constants is not None:
            # (3-19), (4-3), (4-15) in one compiled call (law_kernel).
            if not joint_velocity.flags.c_contiguous:  # the kernel's one layout
                joint_velocity = np.ascontiguousarray(joint_velocity)
            out = np.empty(self._law_size)
            law_pass(kinematics._buffer, joint_velocity, sample.position, sample.velocity,
                     self._gravity(kinematics, sample), self.integral.value,
                     self.integral.started, self._law_constants, out)
            y_dot_at, error_at, rate_at, unclamped_at, torque_at, saturated_at = self._law_slices
            y_dot, error, error_rate = out[y_dot_at], out[error_at], out[rate_at]
            torque_unclamped = out[unclamped_at]
            potential_at, finite_at = self._law_scalars
            potential_energy = float(out[potential_at])
            finite = out[finite_at] != 0.0
        else:
            y_dot = jacobian @ joint_velocity
            error = y - sample.position
            if self._periodic is not None:
                error[self._periodic] = wrap_angle(error[self._periodic])
            error_rate = (y_dot - sample.velocity if self.config.velocity_feedforward
                          else y_dot)
            torque_unclamped, potential_energy, acceleration_on = self._numpy_law(
                t_s, q, kinematics, jacobian, joint_velocity, sample, error, error_rate, y_dot)
            finite = all(map(math.isfinite, torque_unclamped.tolist()))
        fault = None
        if not finite:
            # Defence in depth: the bounds should make this unreachable; never pass it on.
            fault = FAULT_TORQUE_NOT_FINITE
            torque = self.safe_torque(kinematics)
            saturated = np.zeros(self.model.dof, dtype=bool)
            period_s = 0.0
            integral_on = False
        elif self._law_constants is not None:
            torque = out[torque_at]
            saturated = out[saturated_at] != 0.0
        else:
            torque = np.minimum(np.maximum(torque_unclamped, self._negative_limits),
                                self.effort_limits)
            saturated = torque != torque_unclamped

        integral_period_s = min(period_s, t_s - switch_on_s)  # none from before switch-on
        if integral_on and integral_period_s > 0.0:
            # Freeze components whose growth would push a saturated joint further.
            push = -(jacobian.T @ gains.S) * (error * integral_period_s)[None, :]
            direction = np.sign(torque_unclamped)[:, None]
            frozen = ((push * direction > 0.0) & saturated[:, None]).any(axis=0)
            self.integral.accumulate(error, integral_period_s, gains.S, frozen)
        adaptive_state = None
        if self.adaptive is not None:
            if period_s > 0.0 and fault is None:
                self.adaptive.adapt(error, error_rate, sample.acceleration, period_s,
                                    acceleration_on)  # (5-11)
            adaptive_state = {'K1': self.adaptive.K1.copy(), 'K2': self.adaptive.K2.copy(),
                              'K3': self.adaptive.K3.copy(), 'k': self.adaptive.k.copy()}
        record = ServoRecord(
            t_s=t_s, y=y, y_dot=y_dot, y_ref=sample.position, y_ref_dot=sample.velocity,
            y_ref_ddot=sample.acceleration, error=error,
            potential_energy=potential_energy,
            joint_velocity=joint_velocity, integral=self.integral.value.copy(),
            integral_active=integral_on, torque_unclamped=torque_unclamped, torque=torque,
            saturated=saturated, adaptive=adaptive_state, fault=fault,
            time_event=time_step.kind, states_missed=time_step.missed)
        return torque, record

    def safe_torque(self, kinematics_or_q: Union[Kinematics, ArrayLike]) -> np.ndarray:
        """The safe command g(x) within the effort limits (zeros if g(x) is not finite).

        Args:
            kinematics_or_q: A forward pass or joint positions.
        """
        kinematics: Any = kinematics_or_q
        if not hasattr(kinematics, 'gravity'):
            kinematics = self.model.kinematics(np.asarray(kinematics_or_q, dtype=float))
        gravity = kinematics.gravity()
        if not np.isfinite(gravity).all():
            return np.zeros(self.model.dof)
        return np.minimum(np.maximum(gravity, self._negative_limits), self.effort_limits)
