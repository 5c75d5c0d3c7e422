"""The servo: one object that turns a joint state into joint torques, every law of the thesis.

    u = g(x_bias) - J^T [ W e + Q2 (y_dot - y_ref_dot) + S int e ] - Q1 x_dot

covers (3-19) task-space regulation with joint and/or task damping and free
(zero-gain) components, (3-15)/(3-16) (Q2 = 0 or Q1 = 0), (3-36) joint PD with
the gravity bias at the target (a joint servo system, J = M constant), (3-33)
constrained tasks (zero gain on the components the environment fixes), (4-3)
tracking (y_ref_dot feedforward) and (4-15) integral action. With an
adaptive section the bracket becomes (5-4), K1 de + K2 e - K3 y_ref_ddot - k,
with K1..k adapted by (5-11). Nothing here inverts the inertia matrix or J.
"""

from dataclasses import dataclass, replace
import math

import numpy as np

from takegaki_control.adaptation import AdaptiveCompensator
from takegaki_control.errors import ConfigError, InputError
from takegaki_control.integral_action import IntegralAction
from takegaki_control.servo_config import joint_space_map
from takegaki_control.task import TaskSpace
from takegaki_control.velocity_estimator import VelocityEstimator


@dataclass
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
    adaptive: dict = None


class Servo:
    """Task-space feedback control with gravity compensation for one robot model.

    Args:
        model: ``RobotModel`` of the arm (gravity, kinematics).
        config: ``ServoConfig``.
    """

    def __init__(self, model, config):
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
        self._velocity = VelocityEstimator(model.dof, config.velocity_cutoff_hz)
        self.integral = IntegralAction(config.integral, self.task.dimension)
        self.adaptive = (None if config.adaptive is None
                         else AdaptiveCompensator(config.adaptive))
        self.reference = None
        self._pending_target = None
        self._last_t_s = None
        self._bias_cache = None
        self._continuous_y = None

    @property
    def names(self):
        """Task component names."""
        return self.task.names

    def update_gains(self, changes):
        """Replace some of W, Q1, Q2, S atomically (all validated before any applies).

        The integral state is kept as the integral of the error, so a new S
        scales it and no torque jumps beyond what the new gains imply.

        Raises:
            ConfigError: A change is invalid; the old gains stay in force.
        """
        self.gains = self.gains.updated(changes)
        self.config = replace(self.config, gains=self.gains)

    def update_adaptive(self, adaptive, reset_gains=()):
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

    def set_target(self, target):
        """A new final target; from the next cycle the reference restarts from y_ref there.

        Args:
            target: Final value in task coordinates.
        """
        target = np.asarray(target, dtype=float)
        if target.shape != (self.task.dimension,) or not np.isfinite(target).all():
            raise InputError('target', target.tolist(),
                             f'expected {self.task.dimension} finite values {list(self.names)}')
        self._pending_target = target

    def reset(self):
        """Forget the reference, integral, adaptation and velocity history."""
        self.reference = None
        self._pending_target = None
        self._last_t_s = None
        self._bias_cache = None
        self._continuous_y = None
        self._velocity.reset()
        self.integral.reset()
        if self.adaptive is not None:
            self.adaptive.reset()

    def _joint_velocity(self, t_s, q, q_dot):
        if self.config.velocity_source == 'measured' and q_dot is not None:
            q_dot = np.asarray(q_dot, dtype=float)
            if q_dot.shape != q.shape or not np.isfinite(q_dot).all():
                raise InputError('velocity', q_dot.tolist(),
                                 f'expected {self.model.dof} finite values')
            # Keep the estimator warm: a later state without velocity differences from here.
            self._velocity.observe(t_s, q, q_dot)
            return q_dot
        return self._velocity.update(t_s, q)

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
        continuous[index] = previous + np.remainder(y[index] - previous + math.pi,
                                                    2.0 * math.pi) - math.pi
        return continuous

    def _reference_sample(self, t_s, y):
        if self.reference is None:
            self.reference = self.config.reference.build(y, t_s)
        if self._pending_target is not None:
            self.reference = self.reference.restarted(t_s, self._pending_target, measured=y)
            self._pending_target = None
        return self.reference.sample(t_s, measured=y)

    def step(self, t_s, q, q_dot=None, measured=None):
        """One servo cycle.

        Args:
            t_s: Time of the state (servo clock), s; strictly increasing.
            q: Joint positions, rad or m.
            q_dot: Joint velocities, or None to difference positions.
            measured: Sensor readings a coordinate needs, e.g. ``{'crank': phi}``.

        Returns:
            tuple: (torque (n,), ``ServoRecord``).

        Raises:
            InputError: Non-finite or mis-shaped state, or time not increasing;
                the servo's state is unchanged, so the caller can hold a safe command.
        """
        if not math.isfinite(t_s):
            raise InputError('stamp', t_s, 'must be a finite time in s')
        q = np.asarray(q, dtype=float)
        if q.shape != (self.model.dof,) or not np.isfinite(q).all():
            raise InputError('position', np.asarray(q).tolist(),
                             f'expected {self.model.dof} finite joint positions')
        if self._last_t_s is not None and not t_s > self._last_t_s:
            raise InputError('stamp', t_s, f'must be after the previous state ({self._last_t_s})')
        kinematics = self.model.kinematics(q)
        y, jacobian = self.task.evaluate(kinematics, measured)
        joint_velocity = self._joint_velocity(t_s, q, q_dot)
        y_dot = jacobian @ joint_velocity
        continuous_y = self._continuous(y)
        sample = self._reference_sample(t_s, continuous_y)
        period_s = 0.0 if self._last_t_s is None else t_s - self._last_t_s
        self._last_t_s = t_s
        self._continuous_y = continuous_y

        gains = self.gains
        error = y - sample.position
        if self._periodic is not None:
            error[self._periodic] = np.remainder(error[self._periodic] + math.pi,
                                                 2.0 * math.pi) - math.pi
        error_rate = y_dot - sample.velocity if self.config.velocity_feedforward else y_dot
        reference = self.reference
        switch_on_s = self.integral.switch_on_s(reference.start_time_s, reference.duration_s)
        integral_on = t_s >= switch_on_s
        if self.adaptive is None:
            task_force = gains.W @ error + gains.Q2 @ error_rate  # (3-19), (4-3)
            stiffness = gains.W
        else:
            acceleration_on = not (self.config.adaptive.k3_cutoff
                                   and t_s > reference.start_time_s + reference.duration_s / 2)
            task_force = self.adaptive.task_force(error, error_rate, sample.acceleration,
                                                  acceleration_on)  # (5-4)
            stiffness = self.adaptive.K2
        potential_energy = 0.5 * float(error @ stiffness @ error)  # before (5-11) moves K2
        if self.integral.started:
            task_force = task_force + gains.S @ self.integral.value  # (4-15)
        torque_unclamped = (self._gravity(kinematics, sample) - jacobian.T @ task_force
                            - gains.Q1 @ joint_velocity)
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
            if period_s > 0.0:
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
            saturated=saturated, adaptive=adaptive_state)
        return torque, record


def is_finite_record(record):
    """Whether every number of a record is finite (for checks at singularities)."""
    arrays = [record.y, record.y_dot, record.torque, record.torque_unclamped, record.error]
    return all(np.all(np.isfinite(a)) for a in arrays) and math.isfinite(record.potential_energy)
