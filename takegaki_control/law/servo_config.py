"""Validated configuration of a Servo: servo system, gains, reference, options.

One parser serves scenario YAMLs, ROS parameters and the Python API, so the
same mistake gets the same message everywhere. Every error names the field.
"""

from dataclasses import dataclass, field, replace
import math
import numbers
from typing import Any, Mapping, Optional, Sequence, Union

import numpy as np

from takegaki_control.errors import ConfigError, ConfigTypeError
from takegaki_control.law.plausibility import GAIN_MAX, TargetBounds
from takegaki_control.model.robot_model import RobotModel
from takegaki_control.references import make_reference, Reference, REFERENCE_KINDS
from takegaki_control.task import TaskSpace
from takegaki_control.task.joint_positions import joint_space_map
from takegaki_control.validation import (choice, finite_float, float_vector, gain_matrix, mapping,
                                         signed_matrix)

GRAVITY_BIAS = ('current', 'target', 'reference')
VELOCITY_SOURCES = ('measured', 'difference')
INTEGRAL_STARTS = ('after_reference', 'always', 'never')
ADAPTIVE_LAWS = 4  # K1, K2, K3, k of (5-11)


@dataclass(frozen=True)
class Gains:
    """Gains of (3-19)/(4-3)/(4-15): symmetric, positive semi-definite.

    Attributes:
        W: (m x m) task stiffness; a zero diagonal entry leaves that component free.
        Q1: (n x n) joint damping.
        Q2: (m x m) task damping (acts on y_dot - y_ref_dot when tracking).
        S: (m x m) integral gain of (4-15).
    """

    W: np.ndarray
    Q1: np.ndarray
    Q2: np.ndarray
    S: np.ndarray

    NAMES = ('W', 'Q1', 'Q2', 'S')

    @classmethod
    def from_dict(cls, values: Optional[Mapping[str, Any]], task_size: int, joint_size: int,
                  prefix: str = 'gains') -> 'Gains':
        """Parse ``{W, Q1, Q2, S}`` (diagonal lists or matrices); missing ones are zero."""
        values = mapping(prefix, values, cls.NAMES)
        sizes = {'W': task_size, 'Q1': joint_size, 'Q2': task_size, 'S': task_size}
        return cls(**{name: gain_matrix(f'{prefix}.{name}' if prefix else name,
                                        values.get(name, 0.0), sizes[name], GAIN_MAX)
                      for name in cls.NAMES})

    def updated(self, changes: Mapping[str, Any], prefix: str = '') -> 'Gains':
        """A copy with some gains replaced; validates every change before any applies."""
        parsed = {}
        for name, value in mapping(prefix or 'gains', changes, self.NAMES).items():
            size = getattr(self, name).shape[0]
            parsed[name] = gain_matrix(f'{prefix}{name}', value, size, GAIN_MAX)
        return replace(self, **parsed)


@dataclass(frozen=True)
class ReferenceConfig:
    """Which reference to follow: kind, target (absolute) or delta, parameters.

    Attributes:
        kind: One of ``REFERENCE_KINDS``.
        target: Final value in task coordinates, or None to use ``delta``.
        delta: Final value relative to the task value at the first cycle.
        parameters: Kind-specific parameters (``duration_s`` ...).
    """

    kind: str = 'step'
    target: Optional[np.ndarray] = None
    delta: Optional[np.ndarray] = None
    parameters: dict = field(default_factory=dict)

    @classmethod
    def from_dict(cls, values: Optional[Mapping[str, Any]], task_size: int,
                  prefix: str = 'reference') -> 'ReferenceConfig':
        """Parse ``{kind, target | delta, <parameters>}``."""
        if not isinstance(values, dict):
            raise ConfigTypeError(prefix, values, 'a mapping')
        values = dict(values)
        kind = choice(f'{prefix}.kind', values.pop('kind', 'step'), REFERENCE_KINDS)
        target = values.pop('target', None)
        delta = values.pop('delta', None)
        if (target is None) == (delta is None):
            raise ConfigError(f'{prefix}.target', target, 'give exactly one of target or delta')
        target = None if target is None else float_vector(f'{prefix}.target', target, task_size)
        delta = None if delta is None else float_vector(f'{prefix}.delta', delta, task_size)
        config = cls(kind, target, delta, values)
        # Build once with dummy endpoints so bad parameters fail now, not at the first cycle.
        try:
            config.build(np.zeros(task_size), 0.0)
        except (ConfigError, ConfigTypeError) as error:
            name = error.field.split('.', 1)[-1] if error.field.startswith('reference') else (
                error.field)
            raise ConfigError(f'{prefix}.{name}', error.value, error.reason) from None
        return config

    def build(self, start: np.ndarray, t_s: float) -> Reference:
        """The reference from ``start`` (task value at ``t_s``) to this target."""
        target = self.target if self.target is not None else start + self.delta
        return make_reference(self.kind, start, target, start_time_s=t_s, **self.parameters)


@dataclass(frozen=True)
class IntegralConfig:
    """Integral action of (4-15).

    Attributes:
        start: ``'after_reference'`` (t >= T, the experiments' rule), ``'always'``,
            ``'never'``, or a time in s after the reference started.
        limit: Per-component bound on |S integral|, in the units of W e (anti-windup);
            None for no bound.
    """

    start: Union[str, float] = 'after_reference'
    limit: Optional[np.ndarray] = None

    @classmethod
    def from_dict(cls, values: Optional[Mapping[str, Any]], task_size: int,
                  prefix: str = 'integral') -> 'IntegralConfig':
        """Parse ``{start, limit}``."""
        values = mapping(prefix, values, ('start', 'limit'))
        start = values.get('start', 'after_reference')
        if isinstance(start, numbers.Real) and not isinstance(start, bool):
            start = finite_float(f'{prefix}.start', start, minimum=0.0)
        else:
            start = choice(f'{prefix}.start', start, INTEGRAL_STARTS)
        limit = values.get('limit')
        if limit is not None:
            limit = float_vector(f'{prefix}.limit', limit, task_size, minimum=0.0)
        return cls(start, limit)


@dataclass(frozen=True)
class AdaptiveConfig:
    """Adaptive tracking (5-4) with the adaptation laws (5-11) and f of (5-15).

    The rates are kept as the products gamma_L alpha and gamma_L beta for the
    four laws L = (K1, K2, K3, k), which is how the experiments state them
    (gamma3 alpha, gamma3 beta, gamma4 beta); (gamma, alpha, beta) is accepted
    too and multiplied out.

    Attributes:
        K1, K2, K3: (m x m) initial gains (damping, stiffness, acceleration).
        k: (m,) initial disturbance compensation.
        gamma_alpha, gamma_beta: (4,) rate products per law.
        lambda1, lambda2: (m,) desired error dynamics (Lambda of (5-15)).
        k3_cutoff: Cut the acceleration compensation for t > T/2 (Fig. 7-8).
    """

    K1: np.ndarray
    K2: np.ndarray
    K3: np.ndarray
    k: np.ndarray
    gamma_alpha: np.ndarray
    gamma_beta: np.ndarray
    lambda1: np.ndarray
    lambda2: np.ndarray
    k3_cutoff: bool = False

    KEYS = ('K1', 'K2', 'K3', 'k', 'gamma', 'alpha', 'beta', 'gamma_alpha', 'gamma_beta',
            'lambda1', 'lambda2', 'k3_cutoff')

    @classmethod
    def from_dict(cls, values: Optional[Mapping[str, Any]], task_size: int,
                  prefix: str = 'adaptive') -> 'AdaptiveConfig':
        """Parse the adaptive section; see the class docstring for the keys."""
        values = mapping(prefix, values, cls.KEYS)
        products = 'gamma_alpha' in values or 'gamma_beta' in values
        plain = any(key in values for key in ('gamma', 'alpha', 'beta'))
        if products and plain:
            raise ConfigError(f'{prefix}.gamma', values.get('gamma'),
                              'give either gamma/alpha/beta or gamma_alpha/gamma_beta')
        if products:
            gamma_alpha = float_vector(f'{prefix}.gamma_alpha', values.get('gamma_alpha', 0.0),
                                       ADAPTIVE_LAWS, minimum=0.0, maximum=GAIN_MAX)
            gamma_beta = float_vector(f'{prefix}.gamma_beta', values.get('gamma_beta', 0.0),
                                      ADAPTIVE_LAWS, minimum=0.0, maximum=GAIN_MAX)
        else:
            gamma = float_vector(f'{prefix}.gamma', values.get('gamma', 0.0), ADAPTIVE_LAWS,
                                 minimum=0.0, maximum=GAIN_MAX)
            alpha = finite_float(f'{prefix}.alpha', values.get('alpha', 0.0), minimum=0.0,
                                 maximum=GAIN_MAX)
            beta = finite_float(f'{prefix}.beta', values.get('beta', 0.0), minimum=0.0,
                                maximum=GAIN_MAX)
            gamma_alpha, gamma_beta = gamma * alpha, gamma * beta
            if max(gamma_alpha.max(), gamma_beta.max()) > GAIN_MAX:
                raise ConfigError(f'{prefix}.gamma', values.get('gamma'),
                                  f'the rates gamma alpha and gamma beta must be <= {GAIN_MAX:g} '
                                  '(the documented plausibility bound)')
        lambda2 = float_vector(f'{prefix}.lambda2', values.get('lambda2', 125.0), task_size,
                               maximum=GAIN_MAX)
        if np.any(lambda2 <= 0.0):
            raise ConfigError(f'{prefix}.lambda2', values.get('lambda2'), 'entries must be > 0')
        k3_cutoff = values.get('k3_cutoff', False)
        if not isinstance(k3_cutoff, bool):
            raise ConfigError(f'{prefix}.k3_cutoff', k3_cutoff, 'must be true or false')
        return cls(
            K1=signed_matrix(f'{prefix}.K1', values.get('K1', 0.0), task_size, GAIN_MAX),
            K2=signed_matrix(f'{prefix}.K2', values.get('K2', 0.0), task_size, GAIN_MAX),
            K3=signed_matrix(f'{prefix}.K3', values.get('K3', 0.0), task_size, GAIN_MAX),
            k=float_vector(f'{prefix}.k', values.get('k', 0.0), task_size, maximum=GAIN_MAX),
            gamma_alpha=gamma_alpha, gamma_beta=gamma_beta,
            lambda1=float_vector(f'{prefix}.lambda1', values.get('lambda1', 20.0), task_size,
                                 minimum=0.0, maximum=GAIN_MAX),
            lambda2=lambda2, k3_cutoff=k3_cutoff)


@dataclass(frozen=True)
class ComputedTorqueConfig:
    """Gains of the computed-torque baseline (``law.computed_torque``), joint space.

    Attributes:
        Kp: (n x n) joint stiffness, 1/s^2 (it multiplies the joint error into an
            acceleration, which R(x) turns into torque).
        Kv: (n x n) joint damping, 1/s.
    """

    Kp: np.ndarray
    Kv: np.ndarray

    KEYS = ('Kp', 'Kv')

    @classmethod
    def from_dict(cls, values: Optional[Mapping[str, Any]], joint_size: int,
                  prefix: str = 'computed_torque') -> 'ComputedTorqueConfig':
        """Parse ``{Kp, Kv}`` (diagonal lists or matrices); missing ones are zero."""
        values = mapping(prefix, values, cls.KEYS)
        return cls(**{name: gain_matrix(f'{prefix}.{name}', values.get(name, 0.0), joint_size,
                                        GAIN_MAX) for name in cls.KEYS})


def computed_torque_problem(task: TaskSpace) -> Optional[str]:
    """Why the computed-torque law cannot map this servo system's reference to joints, or None."""
    if joint_space_map(task) is not None:
        return None
    if task.dimension != task.model.dof:
        return (f'computed_torque needs as many task components as joints ({task.model.dof}), '
                f'got {task.dimension}')
    if task.periodic.any() or task.needs_measurements:
        return ('computed_torque maps the reference by inverse kinematics, which takes no '
                'periodic (phi) or measured (crank) component')
    return None


def _check_computed_torque(config, task, prefix):
    """Refuse what the computed-torque law cannot honour (a named field each)."""
    if config.adaptive is not None:
        raise ConfigError(f'{prefix}.computed_torque', 'computed_torque',
                          'give either adaptive or computed_torque, not both')
    problem = computed_torque_problem(task)
    if problem is not None:
        raise ConfigError(f'{prefix}.system', config.system, problem)
    if np.any(config.gains.S):
        raise ConfigError(f'{prefix}.gains.S', config.gains.S.tolist(),
                          'computed_torque has no integral action; leave S zero')


@dataclass(frozen=True)
class ServoConfig:
    """Everything a Servo needs besides the robot model.

    Attributes:
        system: Preset name or list of task components (see ``TaskSpace.from_spec``).
        cylinder_centre: Axis point for cylindrical components, m.
        gains: ``Gains``.
        reference: ``ReferenceConfig``.
        gravity_bias: ``'current'`` g(x) (3-19), ``'target'`` g(x_target) (3-36), or
            ``'reference'`` g(x_ref(t)) (the experiments' precomputed bias).
        velocity_source: ``'measured'`` (use the given joint velocity) or
            ``'difference'`` (finite differences of positions, the thesis's set-up).
        velocity_cutoff_hz: Low-pass cut-off of the differenced velocity, or None.
        velocity_feedforward: Damp y_dot - y_ref_dot (4-3) rather than y_dot; with
            adaptation, de of (5-4) and (5-11) is then y_dot as well.
        integral: ``IntegralConfig``.
        adaptive: ``AdaptiveConfig`` or None. With it the law is (5-4): K2 and K1
            take the place of W and Q2, which are then not used (so adaptation
            can be switched on and off without re-entering the fixed gains);
            Q1 and S still act.
        effort_limits: (n,) torque limits overriding the URDF's, or None.
        computed_torque: ``ComputedTorqueConfig`` or None. With it the law is the
            computed-torque baseline (``law.computed_torque``, the thesis's
            "method 2", for comparison only): it needs the arm's full inertial
            parameters and a joint servo system or a square one without
            periodic or measured components (the reference is then mapped to
            the joints by inverse kinematics); W, Q1, Q2, S, ``gravity_bias``
            and ``velocity.feedforward`` are not used.
    """

    system: Union[str, Sequence[Any]]
    gains: Gains
    reference: ReferenceConfig
    cylinder_centre: tuple = (0.0, 0.0, 0.0)
    gravity_bias: str = 'current'
    velocity_source: str = 'measured'
    velocity_cutoff_hz: Optional[float] = None
    velocity_feedforward: bool = True
    integral: IntegralConfig = IntegralConfig(start='never')
    adaptive: Optional[AdaptiveConfig] = None
    effort_limits: Optional[np.ndarray] = None
    computed_torque: Optional[ComputedTorqueConfig] = None

    KEYS = ('system', 'cylinder_centre', 'gains', 'reference', 'gravity_bias', 'velocity',
            'integral', 'adaptive', 'effort_limits', 'computed_torque')

    @classmethod
    def from_dict(cls, values: Optional[Mapping[str, Any]], model: RobotModel,
                  prefix: str = 'servo') -> 'ServoConfig':
        """Parse and validate a servo section against ``model``.

        Keys: ``system``, ``cylinder_centre``, ``gains`` {W, Q1, Q2, S},
        ``reference`` {kind, target|delta, ...}, ``gravity_bias``,
        ``velocity`` {source, cutoff_hz, feedforward}, ``integral`` {start,
        limit}, ``adaptive`` {...}, ``effort_limits``, ``computed_torque``
        {Kp, Kv}.
        """
        values = mapping(prefix, values, cls.KEYS)
        system = values.get('system', 'joint')
        centre = tuple(float_vector(f'{prefix}.cylinder_centre',
                                    values.get('cylinder_centre', [0.0, 0.0, 0.0]), 3))
        task = TaskSpace.from_spec(model, system, centre)
        m, n = task.dimension, model.dof
        velocity = mapping(f'{prefix}.velocity', values.get('velocity'),
                           ('source', 'cutoff_hz', 'feedforward'))
        cutoff = velocity.get('cutoff_hz')
        if cutoff is not None:
            cutoff = finite_float(f'{prefix}.velocity.cutoff_hz', cutoff, minimum=1e-9)
        feedforward = velocity.get('feedforward', True)
        if not isinstance(feedforward, bool):
            raise ConfigError(f'{prefix}.velocity.feedforward', feedforward,
                              'must be true or false')
        adaptive = values.get('adaptive')
        effort_limits = values.get('effort_limits')
        computed_torque = values.get('computed_torque')
        config = cls(
            system=system,
            cylinder_centre=centre,
            gains=Gains.from_dict(values.get('gains'), m, n, f'{prefix}.gains'),
            reference=ReferenceConfig.from_dict(values.get('reference', {'delta': [0.0] * m}),
                                                m, f'{prefix}.reference'),
            gravity_bias=choice(f'{prefix}.gravity_bias', values.get('gravity_bias', 'current'),
                                GRAVITY_BIAS),
            velocity_source=choice(f'{prefix}.velocity.source',
                                   velocity.get('source', 'measured'), VELOCITY_SOURCES),
            velocity_cutoff_hz=cutoff,
            velocity_feedforward=feedforward,
            integral=IntegralConfig.from_dict(values.get('integral', {'start': 'never'}), m,
                                              f'{prefix}.integral'),
            adaptive=None if adaptive is None else AdaptiveConfig.from_dict(
                adaptive, m, f'{prefix}.adaptive'),
            effort_limits=None if effort_limits is None else float_vector(
                f'{prefix}.effort_limits', effort_limits, n, minimum=0.0),
            computed_torque=None if computed_torque is None else ComputedTorqueConfig.from_dict(
                computed_torque, n, f'{prefix}.computed_torque'),
        )
        if config.computed_torque is not None:
            _check_computed_torque(config, task, prefix)
        if config.effort_limits is not None and np.any(config.effort_limits
                                                       > model.effort_limits):
            raise ConfigError(f'{prefix}.effort_limits', config.effort_limits.tolist(),
                              f'must not exceed the URDF effort limits '
                              f'{model.effort_limits.tolist()}')
        bounds = TargetBounds(task)
        reference = config.reference
        if reference.target is not None:
            problem = bounds.problem(reference.target)
            if problem is not None:
                raise ConfigError(f'{prefix}.reference.target', reference.target.tolist(),
                                  problem)
        if reference.delta is not None:
            problem = bounds.delta_problem(reference.delta)
            if problem is not None:
                raise ConfigError(f'{prefix}.reference.delta', reference.delta.tolist(),
                                  problem)
        if (np.any(config.gains.S) and config.integral.start == 'after_reference'
                and not math.isfinite(config.reference.build(np.zeros(m), 0.0).duration_s)):
            raise ConfigError(f'{prefix}.integral.start', 'after_reference',
                              f'a {config.reference.kind} reference never reaches its final '
                              "value; give a start time in s or 'always'")
        if config.gravity_bias != 'current' and joint_space_map(task) is None:
            raise ConfigError(f'{prefix}.gravity_bias', config.gravity_bias,
                              "'target' and 'reference' need a joint servo system "
                              '(components that are an invertible linear map of the joints)')
        return config
