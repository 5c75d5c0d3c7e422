"""The servo node's parameters as data, and the mapping parameters <-> ServoConfig section.

ROS-free: the node declares its parameters from :data:`PARAMETERS` and
validates every set with :func:`config_from_parameters`, so the same table
gives the declarations (type, default, units, bounds, description), the
validation and the documentation (:func:`markdown_table`), and can be unit
tested without rclpy. Every error is a ``ConfigError`` whose ``field`` is
the name of the offending parameter.
"""

import math

import numpy as np
from takegaki_control.errors import ConfigError, TakegakiError
from takegaki_control.law.plausibility import GAIN_MAX
from takegaki_control.law.servo_config import (AdaptiveConfig, ComputedTorqueConfig,
                                               GRAVITY_BIAS, INTEGRAL_STARTS, ServoConfig,
                                               VELOCITY_SOURCES)
from takegaki_control.model.robot_model import RobotModel
from takegaki_control.references import REFERENCE_KINDS
from takegaki_control.references.factory import reference_parameters
from takegaki_control.resources import resolve_path
from takegaki_control.ros.parameter_table import (descriptor_fields, ParameterSpec,  # noqa: F401
                                                  ParameterTable, TYPES)
from takegaki_control.ros.realtime_process import PARAMETERS as REALTIME_PARAMETERS
from takegaki_control.task import PRESETS, TaskSpace
import yaml

#: How a change of a parameter is applied at run time.
#: ``startup``: read once (read-only); ``rebuild``: a new Servo whose reference starts
#: from the current y; ``gains``: ``Servo.update_gains`` at the next cycle;
#: ``adaptive``: the adaptive law's rates or current gains, at the next cycle;
#: ``target``: ``Servo.set_target`` (the reference restarts from the current y_ref);
#: ``node``: the node's own timers.
APPLY_KINDS = ('startup', 'rebuild', 'gains', 'adaptive', 'target', 'node')
#: Kinds of change that alter the law: the servo reports each on ``/diagnostics``
#: (``applies_after_stamp_ns``) and bag replay pairs them with ``/parameter_events``.
LAW_KINDS = frozenset(('gains', 'adaptive', 'target', 'rebuild'))

_INF = math.inf
_GAIN_BOUNDS = {'minimum': -GAIN_MAX, 'maximum': GAIN_MAX}
_RATE_BOUNDS = {'minimum': 0.0, 'maximum': GAIN_MAX}


def _p(*args, **kwargs):
    return ParameterSpec(*args, **kwargs)


_GAIN = ('{count} diagonal entries, or {count}x{count} row-major entries of a symmetric '
         'positive semi-definite matrix; empty = zeros')
_SIGNED = ('m diagonal entries or m x m row-major entries (any sign); empty = zeros')

#: Every parameter of the servo node (SPEC 3.4), in declaration order.
PARAMETERS = (
    # The arm.
    _p('robot_description', 'string', '', '',
       'URDF of the arm as XML; empty = load urdf_path', apply='startup'),
    _p('urdf_path', 'string', 'si_4dof.urdf', '',
       'URDF file, or the name of a shipped one (config/urdf/), used when '
       'robot_description is empty', apply='startup'),
    _p('tip_link', 'string', '', '',
       'hand reference frame; empty = the only leaf link of the chain', apply='startup'),
    # The servo system.
    _p('servo_system', 'string', 'joint', '',
       "task components: a preset 'joint' | 'cartesian' | 'cylindrical', or a YAML flow "
       'list of joint names, x, y, z, e1x..e3z, r, phi, crank and mappings '
       '{name: theta4, weights: {joint2: 1, joint3: 1, joint4: 1}}',
       section=('system',)),
    _p('cylinder_centre', 'double_array', [0.0, 0.0, 0.0], 'm',
       'a point of the vertical axis of the r, phi components (base frame)',
       section=('cylinder_centre',), constraints='3 entries'),
    # Gains of (3-19), (4-3), (4-15).
    _p('W', 'double_array', [], 'task units',
       'task stiffness W of (3-19); a zero entry leaves that component free',
       apply='gains', **_GAIN_BOUNDS, section=('gains', 'W'), constraints=_GAIN.format(count='m')),
    _p('Q1', 'double_array', [], 'N m s/rad',
       'joint damping Q1 of (3-19)', apply='gains', **_GAIN_BOUNDS, section=('gains', 'Q1'),
       constraints=_GAIN.format(count='n')),
    _p('Q2', 'double_array', [], 'task units',
       'task damping Q2 of (3-19)/(4-3), acting on y_dot - y_ref_dot',
       apply='gains', **_GAIN_BOUNDS, section=('gains', 'Q2'),
       constraints=_GAIN.format(count='m')),
    _p('S', 'double_array', [], 'task units',
       'integral gain S of (4-15)', apply='gains', **_GAIN_BOUNDS, section=('gains', 'S'),
       constraints=_GAIN.format(count='m')),
    # The reference.
    _p('reference_kind', 'string', 'step', '',
       f"reference y_ref(t): {' | '.join(REFERENCE_KINDS)}", section=('reference', 'kind')),
    _p('target', 'double_array', [], 'task units',
       'final value of y_ref; empty = use delta, or hold the y of the first state',
       apply='target', section=('reference', 'target'), constraints='m entries or empty'),
    _p('delta', 'double_array', [], 'task units',
       'final value relative to the y of the first state (alternative to target); a '
       'non-zero delta needs apply_delta', section=('reference', 'delta'),
       constraints='m entries or empty'),
    _p('apply_delta', 'bool', False, '',
       "true: a non-zero delta moves the arm from the y of the first state (a scenario's "
       'relative move; the ROS runner sets it). false: a non-zero delta is refused, so a '
       'restarted servo never repeats the move: it holds the y of its first state, or goes '
       'to the absolute target'),
    _p('reference_duration_s', 'double', 0.0, 's',
       'duration T of a linear or cubic reference (> 0 for those); ignored by other kinds',
       minimum=0.0, maximum=_INF, section=('reference', 'duration_s')),
    _p('reference_params', 'string', '', '',
       'YAML flow mapping of kind-specific parameters: ramp {steps_n, cycles_per_step, '
       'period_s}; circle {angle_index, period_s, turns, direction, ramp_s}; crank_carrot '
       '{angle_index, lead_rad}; angle_index may be a component name',
       section=('reference',)),
    # Options.
    _p('gravity_bias', 'string', 'current', '',
       f"gravity term: {' | '.join(GRAVITY_BIAS)} (g(x) of (3-19), g(x_target) of (3-36), "
       'g(x_ref(t)); the last two need a joint servo system)',
       section=('gravity_bias',)),
    _p('velocity_source', 'string', 'measured', '',
       f"{' | '.join(VELOCITY_SOURCES)}: JointState.velocity when present, or finite "
       'differences of positions', section=('velocity', 'source')),
    _p('velocity_cutoff_hz', 'double', 0.0, 'Hz',
       'first-order low-pass on differenced velocity; 0 = no filter',
       minimum=0.0, maximum=_INF, section=('velocity', 'cutoff_hz')),
    _p('velocity_feedforward', 'bool', True, '',
       'damp y_dot - y_ref_dot (4-3) rather than y_dot (with adaptation also de of (5-4), '
       '(5-11))', section=('velocity', 'feedforward')),
    _p('integral_start', 'string', 'never', '',
       f"when the integral of (4-15) acts: {' | '.join(INTEGRAL_STARTS)}, or a time in s "
       'after the reference started (e.g. "1.6")', section=('integral', 'start')),
    _p('integral_limit', 'double_array', [], 'task units',
       'bound on |S integral| per component (anti-windup); empty = unbounded',
       minimum=0.0, section=('integral', 'limit'), constraints='m entries or empty'),
    _p('effort_limits', 'double_array', [], 'N m',
       'torque limits per joint; empty = the URDF limits', minimum=0.0,
       section=('effort_limits',), constraints='n entries or empty'),
    # Adaptive tracking (5-4), (5-11), (5-15).
    _p('adaptive_enabled', 'bool', False, '',
       'use the adaptive law (5-4) with the adaptation (5-11) instead of W, Q2',
       section=('adaptive',)),
    _p('K1', 'double_array', [], 'task units',
       'adaptive damping gain K1 (the current value; adapts from there)',
       apply='adaptive', section=('adaptive', 'K1'), constraints=_SIGNED, **_GAIN_BOUNDS),
    _p('K2', 'double_array', [], 'task units',
       'adaptive stiffness gain K2 (the current value; adapts from there)',
       apply='adaptive', section=('adaptive', 'K2'), constraints=_SIGNED, **_GAIN_BOUNDS),
    _p('K3', 'double_array', [], 'task units',
       'adaptive acceleration gain K3 (the current value; adapts from there)',
       apply='adaptive', section=('adaptive', 'K3'), constraints=_SIGNED, **_GAIN_BOUNDS),
    _p('k', 'double_array', [], 'task units',
       'adaptive disturbance compensation k (the current value; adapts from there)',
       apply='adaptive', section=('adaptive', 'k'), constraints='m entries; empty = zeros',
       **_GAIN_BOUNDS),
    _p('gamma', 'double_array', [], '',
       'adaptation rates gamma1..gamma4 of (5-11) for K1, K2, K3, k (with alpha, beta); '
       'leave empty when giving gamma_alpha, gamma_beta', **_RATE_BOUNDS,
       apply='adaptive', section=('adaptive', 'gamma'), constraints='4 entries or empty'),
    _p('alpha', 'double', 0.0, '', 'alpha of (5-15)', **_RATE_BOUNDS,
       apply='adaptive', section=('adaptive', 'alpha')),
    _p('beta', 'double', 0.0, '', 'beta of (5-15)', **_RATE_BOUNDS,
       apply='adaptive', section=('adaptive', 'beta')),
    _p('gamma_alpha', 'double_array', [], '',
       'rate products gamma_L alpha for L = K1, K2, K3, k (as the experiments state them; '
       'alternative to gamma, alpha, beta)', **_RATE_BOUNDS, apply='adaptive',
       section=('adaptive', 'gamma_alpha'), constraints='4 entries or empty'),
    _p('gamma_beta', 'double_array', [], '',
       'rate products gamma_L beta for L = K1, K2, K3, k', **_RATE_BOUNDS, apply='adaptive',
       section=('adaptive', 'gamma_beta'), constraints='4 entries or empty'),
    _p('lambda1', 'double_array', [], '1/s',
       'Lambda1 of the desired error dynamics (5-15); empty = 20 each', **_RATE_BOUNDS,
       apply='adaptive', section=('adaptive', 'lambda1'), constraints='m entries or empty'),
    _p('lambda2', 'double_array', [], '1/s^2',
       'Lambda2 of the desired error dynamics (5-15), > 0; empty = 125 each',
       maximum=GAIN_MAX, apply='adaptive', section=('adaptive', 'lambda2'),
       constraints='m entries or empty'),
    _p('k3_cutoff', 'bool', False, '',
       'cut the acceleration compensation for t > T/2 (Fig. 7-8)', apply='adaptive',
       section=('adaptive', 'k3_cutoff')),
    # The computed-torque baseline (law/computed_torque.py; comparison only, never the default).
    _p('computed_torque_enabled', 'bool', False, '',
       'use the computed-torque baseline u = R(x)(x_ref_ddot + Kv de + Kp e) + C x_dot + '
       "g(x) (needs the arm's full inertial parameters and m = n components, none periodic "
       'or measured; W, Q1, Q2 unused, S must be zero; no thesis certificate applies) '
       'instead of the laws of the thesis', section=('computed_torque',)),
    _p('Kp', 'double_array', [], '1/s^2',
       'computed-torque joint stiffness Kp', **_GAIN_BOUNDS, section=('computed_torque', 'Kp'),
       constraints=_GAIN.format(count='n')),
    _p('Kv', 'double_array', [], '1/s',
       'computed-torque joint damping Kv', **_GAIN_BOUNDS, section=('computed_torque', 'Kv'),
       constraints=_GAIN.format(count='n')),
    # The node.
    _p('watchdog_timeout_s', 'double', 0.5, 's',
       'no valid state for this long (node clock) -> diagnostics ERROR and the safe command '
       'g(x_last) (gravity compensation at the last position, zero task force); 0 = off',
       minimum=0.0, maximum=3600.0, apply='node'),
    _p('lockstep', 'bool', False, '',
       'true: RELIABLE depth-10 QoS on the state and command topics (no state dropped, '
       'for a lock-stepped bridge); false: SensorData QoS (best effort, latest wins)',
       apply='startup'),
    _p('clock_from_states', 'bool', False, '',
       'with lockstep and use_sim_time: the node clock is set from each /joint_states '
       'stamp instead of read from /clock (a lock-step bridge publishes /clock at the stamp '
       'of the state it just sent): one message per cycle fewer; the stamp-lead check '
       'then always passes', apply='startup'),
    *(_p(name, spec['type'], spec['default'], spec['units'], spec['description'],
         minimum=spec['minimum'], maximum=spec['maximum'], apply='startup')
      for name, spec in REALTIME_PARAMETERS.items()),
    _p('max_stamp_lead_s', 'double', 1.0, 's',
       'a state stamped more than this ahead of the node clock is rejected (one state from '
       'the future would otherwise block every later one); 0 = off',
       minimum=0.0, maximum=3600.0, apply='node'),
    _p('clock_jump_s', 'double', 0.5, 's',
       'stamps further apart than this break the time base: a later state is not integrated '
       'across (integral, adaptation, differenced velocity); an earlier one followed by a '
       'later one is a restarted clock (the servo resets its time base and holds the y of '
       'the new first state); 0 = off (every stamp must increase)',
       minimum=0.0, maximum=3600.0, apply='node'),
    _p('diagnostics_period_s', 'double', 1.0, 's',
       'period of /diagnostics (steady clock)', minimum=0.1, maximum=10.0, apply='node'),
    _p('monitor_decimation', 'integer', 1, 'cycles',
       'publish /servo/task_state, /servo/reference and /servo/adaptive_gains on every N-th '
       'answered cycle, each only while a subscription is matched (/joint_commands goes '
       'out every cycle, /effort_controller/commands every cycle while matched)',
       minimum=1, maximum=1000000, apply='node'),
)

#: The servo node's parameter table.
TABLE = ParameterTable(PARAMETERS, 'servo node')
#: name -> ParameterSpec.
SPECS = TABLE.by_name


def default_parameters():
    """Return a fresh dict of every parameter's default value."""
    return TABLE.defaults()


def check_parameter(name, value):
    """Check one value against its table entry (:meth:`ParameterTable.check`).

    Returns:
        The value as the declared type (a list of floats for arrays).

    Raises:
        ConfigError: Unknown parameter, non-finite or out of bounds.
        ConfigTypeError: Wrong type.
    """
    return TABLE.check(name, value)


def coerce_parameter(name, value):
    """:func:`check_parameter`, taking a number for a string (:meth:`ParameterTable.coerce`)."""
    return TABLE.coerce(name, value)


def checked_parameters(values):
    """Return the defaults overridden by ``values``, each checked by :func:`check_parameter`."""
    return TABLE.checked(values)


def _one_line(error):
    return ' '.join(str(error).split())


def parse_servo_system(text):
    """The ``system`` of a ServoConfig from the ``servo_system`` string.

    A preset name stays a string; anything else is parsed as YAML and must be a
    list (a single component name is taken as a one-component list).
    """
    text = text.strip()
    if text in PRESETS:
        return text
    try:
        system = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ConfigError('servo_system', text,
                          f'not a preset and not valid YAML ({_one_line(error)})')
    if isinstance(system, str):
        return [system]
    if not isinstance(system, list) or not system:
        raise ConfigError('servo_system', text,
                          f'expected a preset {list(PRESETS)} or a non-empty YAML list')
    return system


def parse_reference_params(text):
    """The kind-specific reference parameters from the ``reference_params`` YAML string."""
    if not text.strip():
        return {}
    try:
        params = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ConfigError('reference_params', text, f'not valid YAML ({_one_line(error)})')
    if params is None:
        return {}
    if not isinstance(params, dict):
        raise ConfigError('reference_params', text, 'expected a YAML mapping {key: value}')
    for key in params:
        if key in ('kind', 'target', 'delta', 'duration_s'):
            owners = {'kind': 'reference_kind', 'duration_s': 'reference_duration_s'}
            owner = owners.get(key, key)
            raise ConfigError('reference_params', text, f'{key}: set it with {owner}')
    return dict(params)


def _matrix(values, size):
    """A diagonal list, or a size x size nested list from size**2 row-major entries."""
    if size is not None and size > 1 and len(values) == size * size:
        return np.array(values, dtype=float).reshape(size, size).tolist()
    return list(values) if values else 0.0


def _vector(values, default=None):
    return list(values) if values else default


def section_from_parameters(values, task_size=None, joint_size=None):
    """The ServoConfig section (for ``ServoConfig.from_dict``) of a parameter dict.

    Args:
        values: Parameter name -> value; missing names take their defaults.
        task_size, joint_size: m and n, to read m**2 / n**2 entries as a full matrix;
            None reads every list as a diagonal.

    Raises:
        ConfigError, ConfigTypeError: A value is invalid; ``field`` names the parameter.
    """
    return _section(checked_parameters(values), task_size, joint_size)


def _section(p, task_size, joint_size):
    """:func:`section_from_parameters` of checked values ``p`` (every parameter)."""
    reference = {'kind': p['reference_kind']}
    reference.update(parse_reference_params(p['reference_params']))
    if p['target'] and p['delta']:
        raise ConfigError('target', p['target'], 'give target or delta, not both')
    if p['target']:
        reference['target'] = list(p['target'])
    else:
        reference['delta'] = list(p['delta']) if p['delta'] else 0.0
    if (p['reference_kind'] in REFERENCE_KINDS
            and 'duration_s' in reference_parameters(p['reference_kind'])):
        reference['duration_s'] = p['reference_duration_s']
    start = p['integral_start'].strip()
    if start not in INTEGRAL_STARTS:
        try:
            start = float(start)
        except ValueError:
            raise ConfigError('integral_start', p['integral_start'],
                              f'expected one of {list(INTEGRAL_STARTS)} or a time in s')
    section = {
        'system': parse_servo_system(p['servo_system']),
        'cylinder_centre': list(p['cylinder_centre']),
        'gains': {'W': _matrix(p['W'], task_size), 'Q1': _matrix(p['Q1'], joint_size),
                  'Q2': _matrix(p['Q2'], task_size), 'S': _matrix(p['S'], task_size)},
        'reference': reference,
        'gravity_bias': p['gravity_bias'],
        'velocity': {'source': p['velocity_source'],
                     'cutoff_hz': p['velocity_cutoff_hz'] or None,
                     'feedforward': p['velocity_feedforward']},
        'integral': {'start': start, 'limit': _vector(p['integral_limit'])},
    }
    if p['effort_limits']:
        section['effort_limits'] = list(p['effort_limits'])
    if p['adaptive_enabled']:
        section['adaptive'] = _adaptive_section(p, task_size)
    if p['computed_torque_enabled']:
        section['computed_torque'] = _computed_torque_section(p, joint_size)
    return section


def _computed_torque_section(p, joint_size):
    return {name: _matrix(p[name], joint_size) for name in ('Kp', 'Kv')}


def _adaptive_section(p, task_size):
    adaptive = {name: _matrix(p[name], task_size) for name in ('K1', 'K2', 'K3')}
    adaptive['k'] = _vector(p['k'], 0.0)
    adaptive['lambda1'] = _vector(p['lambda1'], 20.0)
    adaptive['lambda2'] = _vector(p['lambda2'], 125.0)
    adaptive['k3_cutoff'] = p['k3_cutoff']
    if p['gamma_alpha'] or p['gamma_beta']:
        if p['gamma'] or p['alpha'] or p['beta']:
            raise ConfigError('gamma', p['gamma'],
                              'give either gamma, alpha, beta or gamma_alpha, gamma_beta')
        adaptive['gamma_alpha'] = _vector(p['gamma_alpha'], 0.0)
        adaptive['gamma_beta'] = _vector(p['gamma_beta'], 0.0)
    else:
        adaptive['gamma'] = _vector(p['gamma'], 0.0)
        adaptive['alpha'] = p['alpha']
        adaptive['beta'] = p['beta']
    return adaptive


def parameter_for_field(field):
    """The parameter name behind a ServoConfig error field (``servo.gains.W`` -> ``W``)."""
    if field in SPECS:
        return field
    parts = field.split('.')
    if parts[0] == 'servo':
        parts = parts[1:]
    if not parts:
        return 'servo_system'
    if parts[0].startswith(('servo_system', 'crank_')) or parts[0] == 'system':
        return 'servo_system'
    best, best_length = None, 0
    for spec in PARAMETERS:
        path = spec.section
        if path and len(path) > best_length and tuple(parts[:len(path)]) == path:
            best, best_length = spec.name, len(path)
    return best or 'servo_system'


def task_names(model, values):
    """The task component names of the servo system the checked ``values`` give on ``model``.

    Raises:
        ConfigError: ``servo_system`` or ``cylinder_centre`` is invalid.
    """
    system = parse_servo_system(values['servo_system'])
    try:
        return TaskSpace.from_spec(model, system, values['cylinder_centre']).names
    except TakegakiError as error:
        raise ConfigError(parameter_for_field(error.field), system, error.reason) from None


def model_from_parameters(values):
    """The servo's RobotModel: ``robot_description``, else the ``urdf_path`` file or shipped name.

    Args:
        values: Parameter name -> value; missing names take their defaults.

    Returns:
        (str, RobotModel): The URDF's path ('(robot_description)' for XML) and the model.

    Raises:
        ConfigError: ``urdf_path`` is neither a file nor a shipped name.
        ModelError: The URDF is not a usable serial chain.
    """
    p = checked_parameters(values)
    tip_link = p['tip_link'] or None
    if p['robot_description'].strip():
        return '(robot_description)', RobotModel.from_urdf(p['robot_description'],
                                                           tip_link=tip_link)
    path = resolve_path(p['urdf_path'], 'urdf', field='urdf_path')
    return path, RobotModel.from_urdf(path, tip_link=tip_link)


def config_from_parameters(values, model):
    """Validate a parameter dict into a ServoConfig for ``model``.

    Args:
        values: Parameter name -> value; missing names take their defaults.
        model: The ``RobotModel``.

    Returns:
        ServoConfig.

    Raises:
        ConfigError: Any invalid value or combination; ``field`` is the parameter name,
            ``reason`` what is expected.
    """
    return config_from_checked(checked_parameters(values), model)


def config_from_checked(p, model, names=None):
    """:func:`config_from_parameters` of values already checked: no value is checked twice.

    Args:
        p: Every parameter name -> its value as :func:`check_parameter` returned it.
        model: The ``RobotModel``.
        names: The task component names of ``p``'s servo system on ``model``, if known
            (:func:`task_names`); None builds the task space to find them.

    Returns:
        ServoConfig.

    Raises:
        ConfigError: Any invalid combination; ``field`` is the parameter name.
    """
    if p['delta'] and any(p['delta']) and not p['apply_delta']:
        raise ConfigError('delta', p['delta'],
                          'a delta moves the arm relative to wherever the servo (re)starts, '
                          'so a restart would repeat the move: give an absolute target, or '
                          'set apply_delta to true (as scenario runs do)')
    if names is None:
        names = task_names(model, p)
    section = _section(p, len(names), model.dof)
    reference = section['reference']
    index = reference.get('angle_index')
    if isinstance(index, str):
        if index not in names:
            raise ConfigError('reference_params', p['reference_params'],
                              f'angle_index: {index!r} is not a component of {list(names)}')
        reference['angle_index'] = names.index(index)
    try:
        if 'adaptive' not in section:
            # Disabled, but checked all the same, so enabling it later cannot fail on them.
            AdaptiveConfig.from_dict(_adaptive_section(p, len(names)), len(names),
                                     'servo.adaptive')
        if 'computed_torque' not in section:
            ComputedTorqueConfig.from_dict(_computed_torque_section(p, model.dof), model.dof,
                                           'servo.computed_torque')
        return ServoConfig.from_dict(section, model)
    except TakegakiError as error:
        name = parameter_for_field(error.field)
        reason = error.reason
        if name == 'reference_params':
            reason = f"{error.field.rsplit('.', 1)[-1]}: {reason}"
        raise ConfigError(name, p.get(name), reason) from None


def _diagonal_or_flat(matrix):
    matrix = np.asarray(matrix, dtype=float)
    if not np.any(matrix):
        return []
    if np.array_equal(matrix, np.diag(np.diag(matrix))):
        return np.diag(matrix).tolist()
    return matrix.ravel().tolist()


def parameters_from_config(config):
    """The parameter dict (non-node parameters) that reproduces ``config``.

    ``config_from_parameters(parameters_from_config(config), model)`` equals
    ``config``. Adaptive rates come back as ``gamma_alpha``/``gamma_beta``.
    """
    system = config.system
    if not isinstance(system, str):
        system = yaml.safe_dump(system, default_flow_style=True, sort_keys=False,
                                width=1 << 16).strip()
    reference = config.reference
    extras = dict(reference.parameters)
    duration = extras.pop('duration_s', 0.0)
    integral = config.integral
    values = {
        'servo_system': system,
        'cylinder_centre': [float(v) for v in config.cylinder_centre],
        'W': _diagonal_or_flat(config.gains.W), 'Q1': _diagonal_or_flat(config.gains.Q1),
        'Q2': _diagonal_or_flat(config.gains.Q2), 'S': _diagonal_or_flat(config.gains.S),
        'reference_kind': reference.kind,
        'target': [] if reference.target is None else reference.target.tolist(),
        'delta': ([] if reference.delta is None or not np.any(reference.delta)
                  else reference.delta.tolist()),
        'reference_duration_s': float(duration),
        'reference_params': (yaml.safe_dump(extras, default_flow_style=True,
                                            sort_keys=False).strip() if extras else ''),
        'gravity_bias': config.gravity_bias,
        'velocity_source': config.velocity_source,
        'velocity_cutoff_hz': float(config.velocity_cutoff_hz or 0.0),
        'velocity_feedforward': config.velocity_feedforward,
        'integral_start': (integral.start if isinstance(integral.start, str)
                           else repr(float(integral.start))),
        'integral_limit': [] if integral.limit is None else integral.limit.tolist(),
        'effort_limits': ([] if config.effort_limits is None
                          else config.effort_limits.tolist()),
        'adaptive_enabled': config.adaptive is not None,
        'computed_torque_enabled': config.computed_torque is not None,
    }
    values['apply_delta'] = bool(values['delta'])
    adaptive = config.adaptive
    if adaptive is not None:
        values.update({
            'K1': _signed_flat(adaptive.K1), 'K2': _signed_flat(adaptive.K2),
            'K3': _signed_flat(adaptive.K3), 'k': adaptive.k.tolist(),
            'gamma_alpha': adaptive.gamma_alpha.tolist(),
            'gamma_beta': adaptive.gamma_beta.tolist(),
            'lambda1': adaptive.lambda1.tolist(), 'lambda2': adaptive.lambda2.tolist(),
            'k3_cutoff': adaptive.k3_cutoff,
        })
    if config.computed_torque is not None:
        values['Kp'] = _diagonal_or_flat(config.computed_torque.Kp)
        values['Kv'] = _diagonal_or_flat(config.computed_torque.Kv)
    return values


def _signed_flat(matrix):
    if np.array_equal(matrix, np.diag(np.diag(matrix))):
        return np.diag(matrix).tolist()
    return matrix.ravel().tolist()


def markdown_table():
    """The parameter table as README-ready markdown (one row per parameter)."""
    return TABLE.markdown()
