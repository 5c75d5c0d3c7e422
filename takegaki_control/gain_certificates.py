"""Gain certificates: the thesis's stability and optimality conditions checked offline.

One entry point, ``check_gains(config)``, runs every check that applies to a
servo configuration and returns a JSON-able report; ``format_report`` turns it
into text and ``add_check_gains_subcommand`` adds ``takegaki check-gains`` to
the CLI. The checks (SPEC §2.2):

- (3-40) ``joint_pd_certificate``: W + d2V/dx2 > 0 for every joint position of
  the box, proven by branch-and-bound (joint servo systems y = M x only: it is
  the condition of the joint PD law (3-36) with the constant bias g(x_ref)).
- §3.5 ``region_of_attraction``: mu = min of V0 (3-34) on the boundary of the
  torus box around the target, with a guaranteed lower bound, and the safe
  starts {V0 < mu}.
- (4-20) ``integral_gain_condition``: the integral gain S at the final target.
- (4-13) ``tracking_optimality_conditions``: LQ optimality of (W, Q).

The gravity bias decides which law is checked. (3-40) and §3.5 are conditions
of (3-36), whose bias g(x_bar) is constant: they run for ``gravity_bias``
'target', and for 'reference' (g(x_ref(t)), which is g(x_bar) once the
reference has ended). With 'current' (the servo's default) g(x) is compensated
at the current state, law (3-19), whose H = 1/2 x_dot^T R x_dot + 1/2 e^T W e
never increases for any W, Q >= 0 (SPEC §2.2): they are skipped, saying so. In
(4-13), (4-20) and the linearised (4-16) G_bar = d2V/dy2 at the target with a
constant bias and 0 with 'current' (gravity cancels); the report says which.

Configuration, one of these shapes (flat keys may be added to the others and
win)::

    {urdf, servo_system, gains: {W, Q1, Q2, S}, target, gravity_bias, configuration}
    {arm: {urdf, initial_positions, ...}, servo: {system, gains, reference: {target},
     gravity_bias}, ...}                              # a scenario file
    {servo: {ros__parameters: {...}}, bridge: {ros__parameters: {initial_positions}}}

A ROS-parameter file (the servo node's parameters, also as a top-level
``ros__parameters``) is read through ``servo_parameters.section_from_parameters``
like a scenario's ``servo`` section, with the bridge's ``initial_positions``
as the start. Unknown top-level keys of the flat shape are errors; a scenario's
other sections (events, devices, pass_criteria, ...) and other nodes'
parameters are ignored.

``target`` is in task coordinates (a list of joint positions is accepted when
its length is the joint count but not the task dimension, or as
``target_joint``); ``reference.delta`` is taken from the initial positions
(q = 0 if none are given; the report says so). ``configuration`` is where
(4-20)/(4-13) are evaluated (default the target's joint positions). ``Q`` is
accepted for ``Q2`` (task damping, which is (3-36)'s Q on y_dot); in
(4-20)/(4-13) the damping is Q2 + J^-T Q1 J^-1.

Verdict: ``passed`` when at least one check ran and every check that ran
holds; when every check was skipped the verdict is 'nothing checked' and the
command exits 1, as for a failed check (the skip reasons say what is missing).
"""

import json
import os
import time

import numpy as np

from takegaki_control.errors import ConfigError, ConfigTypeError, ModelError
from takegaki_control.gain_conditions import (CONDITION_LIMIT, integral_gain_condition,
                                              task_dynamics, tracking_optimality_conditions)
from takegaki_control.pd_certificate import (DEFAULT_RESOLUTION_RAD, joint_box,
                                             joint_pd_certificate, PdCertificate)
from takegaki_control.region_of_attraction import (region_of_attraction, RegionOfAttraction,
                                                   torus_box_reason)
from takegaki_control.resources import resolve_path
from takegaki_control.robot_model import RobotModel
from takegaki_control.scenario import (absolute_to_joint, ARM_KEYS, POSITION_FRAMES,
                                       SCENARIO_KEYS)
from takegaki_control.servo_config import GRAVITY_BIAS, joint_space_map, ServoConfig
from takegaki_control.servo_parameters import checked_parameters, section_from_parameters
from takegaki_control.task import TaskSpace
from takegaki_control.trig_potential import TrigPotential
from takegaki_control.validation import (choice, finite_float, float_vector, gain_matrix,
                                         mapping)
import yaml

__all__ = ['PdCertificate', 'RegionOfAttraction', 'add_check_gains_subcommand', 'check_gains',
           'format_report', 'integral_gain_condition', 'joint_pd_certificate',
           'region_of_attraction', 'tracking_optimality_conditions']

FLAT_KEYS = ('urdf', 'base_link', 'tip_link', 'gravity_mps2', 'servo_system',
             'cylinder_centre', 'gains', 'target', 'target_joint', 'delta', 'configuration',
             'initial_positions', 'initial_positions_frame', 'gravity_bias', 'box',
             'half_width', 'max_boxes', 'resolution_rad')
GAIN_KEYS = ('W', 'Q', 'Q1', 'Q2', 'S')
BOX_KEYS = ('lower', 'upper')
PARAMETERS_KEY = 'ros__parameters'
# Parameters every ROS node has; not the servo's own.
ROS_NODE_PARAMETERS = ('use_sim_time',)
IK_ITERATIONS = 200
IK_TOLERANCE = 1e-10
CURRENT_BIAS_REASON = (
    "gravity_bias 'current': g(x) is compensated at the current state, law (3-19), whose "
    'H = 1/2 x_dot^T R x_dot + 1/2 e^T W e never increases for any W, Q >= 0 (SPEC 2.2); '
    '(3-40) and 3.5 are conditions of (3-36) (constant bias g(x_bar)): set gravity_bias: '
    'target to check (3-36)')
NOT_JOINT_REASON = ('(3-40) and 3.5 are conditions of the joint PD law (3-36); this servo '
                    'system is not a linear map of the joints, so its law is (3-19), which '
                    'compensates g(x) at the current state and whose H = 1/2 x_dot^T R x_dot + '
                    '1/2 e^T W e never increases for any W, Q >= 0 (SPEC 2.2)')
REFERENCE_BIAS_NOTE = ("gravity_bias 'reference': g(x_ref(t)) is the constant g(x_bar) of "
                       '(3-36) once the reference has ended; this holds from then on')


def _load(config):
    if isinstance(config, (str, os.PathLike)):
        path = os.fspath(config)
        if not os.path.exists(path):
            raise ConfigError('config', path, 'no such file')
        try:
            with open(path, encoding='utf-8') as stream:
                config = yaml.safe_load(stream)
        except yaml.YAMLError as error:
            raise ConfigError('config', path, f'not YAML/JSON: {error}') from None
    if not isinstance(config, dict):
        raise ConfigTypeError('config', config, 'a mapping')
    return config


def _node_sections(config):
    return {key: value for key, value in config.items()
            if isinstance(value, dict) and isinstance(value.get(PARAMETERS_KEY), dict)}


def _parameter_shape(config):
    """The servo's parameters and their prefix, or (None, None) if not a parameter file."""
    if isinstance(config.get(PARAMETERS_KEY), dict):
        return config[PARAMETERS_KEY], PARAMETERS_KEY
    servo = config.get('servo')
    if isinstance(servo, dict) and isinstance(servo.get(PARAMETERS_KEY), dict):
        return servo[PARAMETERS_KEY], f'servo.{PARAMETERS_KEY}'
    return None, None


def _from_parameters(values, prefix, flat, fields):
    """Read the servo node's parameters like a scenario's ``servo`` section."""
    values = {key: value for key, value in values.items() if key not in ROS_NODE_PARAMETERS}
    try:
        parameters = checked_parameters(values)
        section = section_from_parameters(values)
    except (ConfigError, ConfigTypeError) as error:
        raise error.prefixed(prefix) from None
    flat['_parameters'] = (values, prefix)
    description = parameters['robot_description'].strip()
    flat['urdf'] = description or parameters['urdf_path']
    fields['urdf'] = f"{prefix}.{'robot_description' if description else 'urdf_path'}"
    if parameters['tip_link']:
        flat['tip_link'] = parameters['tip_link']
    for key, source, name in (('servo_system', 'system', 'servo_system'),
                              ('cylinder_centre', 'cylinder_centre', 'cylinder_centre'),
                              ('gravity_bias', 'gravity_bias', 'gravity_bias')):
        flat[key] = section[source]
        fields[key] = f'{prefix}.{name}'
    flat['gains'] = section['gains']
    fields['gains'] = prefix
    reference = section['reference']
    # No target and no delta: the servo holds the first state, which is not known here.
    for key in ('target', 'delta'):
        if parameters[key]:
            flat[key] = reference[key]
            fields[key] = f'{prefix}.{key}'


def _from_scenario(config, flat, fields):
    arm = mapping('arm', config.get('arm'), ARM_KEYS)
    for key, value in arm.items():
        flat[key], fields[key] = value, f'arm.{key}'
    servo = mapping('servo', config.get('servo'), ServoConfig.KEYS)
    for source, key in (('system', 'servo_system'), ('cylinder_centre', 'cylinder_centre'),
                        ('gains', 'gains'), ('gravity_bias', 'gravity_bias')):
        if source in servo:
            flat[key], fields[key] = servo[source], f'servo.{source}'
    reference = servo.get('reference')
    if reference is not None and not isinstance(reference, dict):
        raise ConfigTypeError('servo.reference', reference, 'a mapping {kind, target|delta}')
    for key in ('target', 'delta'):
        if (reference or {}).get(key) is not None:
            flat[key], fields[key] = reference[key], f'servo.reference.{key}'


def _normalise(config):
    """One flat dict, and the dotted name of each value's source, from any of the shapes."""
    config = _load(config)
    flat, fields = {}, {}
    parameters, prefix = _parameter_shape(config)
    nodes = _node_sections(config)
    if parameters is not None:
        valid = FLAT_KEYS + GAIN_KEYS + (PARAMETERS_KEY,) + tuple(nodes)
        _from_parameters(parameters, prefix, flat, fields)
        bridge = nodes.get('bridge', {}).get(PARAMETERS_KEY, {})
        if bridge.get('initial_positions'):
            flat['initial_positions'] = bridge['initial_positions']
            fields['initial_positions'] = f'bridge.{PARAMETERS_KEY}.initial_positions'
    elif 'arm' in config or 'servo' in config:
        valid = SCENARIO_KEYS + FLAT_KEYS + GAIN_KEYS  # check-gains reads arm and servo
        _from_scenario(config, flat, fields)
    else:
        valid = FLAT_KEYS + GAIN_KEYS
    unknown = sorted(set(config) - set(valid), key=str)
    if unknown:
        raise ConfigError(str(unknown[0]), config[unknown[0]],
                          f'unknown key; valid keys are {sorted(valid)}')
    for key in FLAT_KEYS:
        if key in config:
            flat[key], fields[key] = config[key], key
    if 'gains' in config:
        flat.pop('_parameters', None)   # the flat gains replace the parameters' ones
    # Top-level W, Q, Q1, Q2, S override single gains of any shape.
    flat['_gain_overrides'] = {key: config[key] for key in GAIN_KEYS if key in config}
    flat = {key: value for key, value in flat.items() if value is not None}
    if 'urdf' not in flat:
        raise ConfigError('urdf', None, 'name the arm: urdf (or arm.urdf)')
    return flat, fields


def _field(fields, key):
    return fields.get(key, key)


def _model(flat, fields):
    urdf = flat['urdf']
    if not isinstance(urdf, str):
        raise ConfigTypeError(_field(fields, 'urdf'), urdf, 'a URDF path or shipped name')
    gravity = finite_float(_field(fields, 'gravity_mps2'), flat.get('gravity_mps2', 9.8),
                           minimum=0.0)
    if urdf.lstrip().startswith('<'):
        path = '(robot_description)'
    else:
        path = urdf = resolve_path(urdf, 'urdf', field=_field(fields, 'urdf'))
    return path, RobotModel.from_urdf(urdf, base_link=flat.get('base_link'),
                                      tip_link=flat.get('tip_link'),
                                      gravity_world=(0.0, 0.0, -gravity))


def _initial(flat, fields, model):
    """(initial joint positions, whether they were given)."""
    given = 'initial_positions' in flat
    initial = float_vector(_field(fields, 'initial_positions'),
                           flat.get('initial_positions', [0.0] * model.dof), model.dof)
    frame = choice(_field(fields, 'initial_positions_frame'),
                   flat.get('initial_positions_frame', 'joint'), POSITION_FRAMES)
    if frame == 'absolute':
        initial = absolute_to_joint(model, initial)
    return initial, given


def _inverse_kinematics(space, target, start, field):
    """Joint positions with f(q) = target by damped Newton steps from ``start``."""
    q = np.array(start, dtype=float)
    revolute = np.asarray(space.model.is_revolute, dtype=bool)
    for _ in range(IK_ITERATIONS):
        value, jacobian = space.evaluate(q)
        error = target - value
        if np.linalg.norm(error) < IK_TOLERANCE:
            # The same pose with revolute joints in [-pi, pi) (C and G are 2 pi-periodic).
            return np.where(revolute, np.remainder(q + np.pi, 2.0 * np.pi) - np.pi, q)
        damping = 1e-6 * np.eye(len(target))
        q = q + jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + damping, error)
    raise ConfigError(field, target.tolist(),
                      'inverse kinematics did not reach it; give configuration (joint positions)')


def _targets(flat, fields, model, space, joint_map, initial):
    """(task target, joint target) from target / target_joint / delta, or (None, None)."""
    m, n = space.dimension, model.dof
    target = flat.get('target')
    joint_target = flat.get('target_joint')
    joint_field = _field(fields, 'target_joint')
    if target is not None and joint_target is None and m != n and np.size(target) == n:
        target, joint_target, joint_field = None, target, _field(fields, 'target')
    if joint_target is not None:
        joint_target = float_vector(joint_field, joint_target, n)
        return space.value(joint_target), joint_target
    target_field = _field(fields, 'target')
    if target is None and flat.get('delta') is not None:
        target_field = _field(fields, 'delta')
        target = space.value(initial) + float_vector(target_field, flat['delta'], m)
    if target is None:
        return None, None
    target = float_vector(target_field, target, m)
    if joint_map is not None:
        return target, np.linalg.solve(joint_map, target)
    start = flat.get('configuration', initial)
    start = float_vector(_field(fields, 'configuration'), start, n)
    return target, _inverse_kinematics(space, target, start, target_field)


def _gains(flat, fields, model, space):
    m, n = space.dimension, model.dof
    gains = flat.get('gains') or {}
    prefix = _field(fields, 'gains')
    if not isinstance(gains, dict):
        raise ConfigTypeError(prefix, gains, 'a mapping {W, Q1, Q2, S}')
    if '_parameters' in flat:
        # Again with the sizes known, so that m*m / n*n entries read as full matrices.
        values, parameter_prefix = flat['_parameters']
        try:
            gains = section_from_parameters(values, m, n)['gains']
        except (ConfigError, ConfigTypeError) as error:
            raise error.prefixed(parameter_prefix) from None
    overrides = flat.get('_gain_overrides', {})
    gains = dict(gains, **overrides)
    names = {key: key if key in overrides else f'{prefix}.{key}' for key in gains}
    unknown = sorted(set(gains) - set(GAIN_KEYS), key=str)
    if unknown:
        raise ConfigError(names[unknown[0]], gains[unknown[0]],
                          f'unknown gain; valid: {list(GAIN_KEYS)}')
    if 'W' not in gains:
        raise ConfigError(f'{prefix}.W', None, 'W is needed for every check')
    if 'Q' in gains and 'Q2' in gains:
        raise ConfigError(names['Q'], gains['Q'], 'give Q2 (task damping) or its alias Q')
    damping = 'Q2' if 'Q2' in gains else 'Q'
    return {
        'W': gain_matrix(names['W'], gains['W'], m),
        'Q1': gain_matrix(names.get('Q1', 'Q1'), gains.get('Q1', 0.0), n),
        'Q2': gain_matrix(names.get(damping, 'Q2'), gains.get(damping, 0.0), m),
        'S': (None if gains.get('S') is None
              else gain_matrix(names['S'], gains['S'], m)),
    }


def _gravity_bias(flat, fields, joint_map):
    field = _field(fields, 'gravity_bias')
    bias = flat.get('gravity_bias', 'current')
    if not isinstance(bias, str):
        raise ConfigTypeError(field, bias, f'a string, one of {list(GRAVITY_BIAS)}')
    choice(field, bias, GRAVITY_BIAS)
    if bias != 'current' and joint_map is None:
        raise ConfigError(field, bias, "'target' and 'reference' need a joint servo system "
                          '(components that are an invertible linear map of the joints)')
    return bias


def _budget(field, value):
    if isinstance(value, bool) or not (isinstance(value, int) and value >= 1):
        raise ConfigError(field, value, 'must be a positive integer')
    return value


def _options(flat, fields, model, space, max_boxes, resolution_rad):
    """The search settings, validated here so that a bad one is a ConfigError up front.

    Command-line values (``max_boxes``, ``resolution_rad``) win over the file's.
    """
    options = {'max_boxes': None, 'resolution_rad': DEFAULT_RESOLUTION_RAD,
               'lower': None, 'upper': None, 'half_width': None}
    field = 'max_boxes' if max_boxes is not None else _field(fields, 'max_boxes')
    max_boxes = max_boxes if max_boxes is not None else flat.get('max_boxes')
    if max_boxes is not None:
        options['max_boxes'] = _budget(field, max_boxes)
    field = 'resolution_rad' if resolution_rad is not None else _field(fields, 'resolution_rad')
    resolution_rad = resolution_rad if resolution_rad is not None else flat.get('resolution_rad')
    if resolution_rad is not None:
        options['resolution_rad'] = finite_float(field, resolution_rad, minimum=1e-9)
    if 'box' in flat:
        box = flat['box']
        if not isinstance(box, dict):
            raise ConfigTypeError('box', box, 'a mapping {lower, upper} of joint positions')
        box = mapping('box', box, BOX_KEYS)
        if box:
            options['lower'], options['upper'] = joint_box(
                model, box.get('lower'), box.get('upper'), field_prefix='box.')
    if 'half_width' in flat:
        half = float_vector(_field(fields, 'half_width'), flat['half_width'], space.dimension)
        if np.any(half <= 0.0):
            raise ConfigError(_field(fields, 'half_width'), flat['half_width'],
                              'entries must be > 0')
        options['half_width'] = half
    return options


def _run(name, timings, function, *args, **kwargs):
    """Run one check; a numerical failure becomes its 'error' entry, config errors raise."""
    start = time.perf_counter()
    try:
        return function(*args, **kwargs)
    except (np.linalg.LinAlgError, ModelError) as error:
        return {'error': str(error)}
    finally:
        timings[name] = round(time.perf_counter() - start, 4)


def check_gains(config, max_boxes=None, resolution_rad=None):
    """Run every applicable check of SPEC §2.2 on a servo configuration.

    Args:
        config: A mapping (flat, scenario or ROS-parameter shape; see the module
            docstring) or the path of a YAML/JSON file holding one.
        max_boxes: Box budget of the branch-and-bound searches (default: theirs).
        resolution_rad: Smallest box width of the (3-40) search, rad.

    Returns:
        dict: JSON-able: ``model``, ``servo_system``, ``gravity_bias``, ``target``,
        ``configuration``, ``initial_positions`` (and whether they were given),
        ``checks`` ({'(3-40)', '(3-34)', '(4-20)', '(4-13)'}: each a result, or
        ``{'skipped': reason}`` / ``{'error': message}`` for a numerical failure),
        ``verdict`` ('pass', 'fail' or 'nothing checked'), ``passed`` (at least one
        check ran and every check that ran holds) and ``timing_s``.

    Raises:
        ConfigError, ConfigTypeError: The configuration itself is unusable, including
            the search settings (``max_boxes``, ``resolution_rad``, ``box``,
            ``half_width``); ``field`` is its dotted name.
    """
    flat, fields = _normalise(config)
    path, model = _model(flat, fields)
    centre = tuple(float_vector(_field(fields, 'cylinder_centre'),
                                flat.get('cylinder_centre', [0.0] * 3), 3))
    space = TaskSpace.from_spec(model, flat.get('servo_system', 'joint'), centre)
    joint_map = joint_space_map(space)
    gains = _gains(flat, fields, model, space)
    bias = _gravity_bias(flat, fields, joint_map)
    initial, initial_given = _initial(flat, fields, model)
    target, joint_target = _targets(flat, fields, model, space, joint_map, initial)
    configuration = flat.get('configuration')
    configuration = (float_vector(_field(fields, 'configuration'), configuration, model.dof)
                     if configuration is not None else joint_target)
    options = _options(flat, fields, model, space, max_boxes, resolution_rad)
    timings, checks = {}, {}
    potential = TrigPotential(model)
    names = list(space.names)
    if joint_map is None or bias == 'current':
        reason = NOT_JOINT_REASON if joint_map is None else CURRENT_BIAS_REASON
        checks['(3-40)'] = {'skipped': reason}
        checks['(3-34)'] = {'skipped': reason}
    else:
        checks['(3-40)'] = _joint_pd(model, gains, joint_map, joint_target, options, potential,
                                     timings, names, bias)
        checks['(3-34)'] = _region(model, gains, joint_map, target, options, potential,
                                   timings, bias)
    checks.update(_linearised(model, space, gains, configuration, bias, timings))
    ran = [check for check in checks.values() if 'skipped' not in check]
    passed = bool(ran) and all(_passed(check) for check in ran)
    return {
        'model': {'urdf': path, 'joint_names': list(model.joint_names),
                  'gravity_mps2': float(np.linalg.norm(model.gravity_world))},
        'servo_system': names,
        'cylinder_centre': list(centre),
        'joint_map': None if joint_map is None else joint_map.tolist(),
        'gravity_bias': bias,
        'gains': {name: (None if value is None else value.tolist())
                  for name, value in gains.items()},
        'target': None if target is None else target.tolist(),
        'target_joint': None if joint_target is None else joint_target.tolist(),
        'configuration': None if configuration is None else configuration.tolist(),
        'initial_positions': initial.tolist(),
        'initial_positions_given': initial_given,
        'target_from_delta': 'delta' in flat and 'target' not in flat
                             and 'target_joint' not in flat,
        'checks': checks,
        'verdict': 'nothing checked' if not ran else ('pass' if passed else 'fail'),
        'passed': passed,
        'timing_s': timings,
    }


def _joint_damping(gains, joint_map):
    """Q2 + M^-T Q1 M^-1: the damping of (3-36) on y_dot for y = M x."""
    inverse = np.linalg.inv(joint_map)
    damping = gains['Q2'] + inverse.T @ gains['Q1'] @ inverse
    return 0.5 * (damping + damping.T)


def _joint_pd(model, gains, joint_map, joint_target, options, potential, timings, names,
              bias):
    """(3-40) on the box (default the joint limits, the torus for continuous joints)."""
    result = _run('(3-40)', timings, joint_pd_certificate, model, gains['W'], joint_map,
                  options['lower'], options['upper'], centre=joint_target,
                  resolution_rad=options['resolution_rad'], max_boxes=options['max_boxes'],
                  potential=potential)
    if not isinstance(result, PdCertificate):
        return result
    result = result.as_dict()
    result.update({'components': names, 'gravity_bias': bias})
    return result


def _region(model, gains, joint_map, target, options, potential, timings, bias):
    """§3.5 around the target, on the torus box or the given half-widths."""
    if target is None:
        return {'skipped': 'no target given'}
    half = options['half_width']
    if half is None:
        reason = torus_box_reason(model, gains['W'], joint_map, potential)
        if reason is not None:
            return {'skipped': f'3.5 does not apply: {reason}'}
        half = np.pi
    kwargs = {} if options['max_boxes'] is None else {'max_boxes': options['max_boxes']}
    result = _run('(3-34)', timings, region_of_attraction, model, gains['W'], target,
                  joint_map, half_width=half, potential=potential,
                  Q=_joint_damping(gains, joint_map), **kwargs)
    if not isinstance(result, RegionOfAttraction):
        return result
    result = result.as_dict()
    result.update({'gravity_bias': bias, 'torus': options['half_width'] is None})
    return result


def _linearised(model, space, gains, configuration, bias, timings):
    """(4-20) and (4-13) at the configuration, or why they cannot run."""
    reason = None
    if configuration is None:
        reason = 'no target or configuration given'
    elif space.needs_measurements:
        reason = 'a measured component (crank) has no model Jacobian to linearise'
    elif space.dimension != model.dof:
        reason = f'(4-13)/(4-20) need as many task components as joints ({model.dof})'
    elif not (np.any(gains['W']) or np.any(gains['Q1']) or np.any(gains['Q2'])
              or (gains['S'] is not None and np.any(gains['S']))):
        reason = 'W, Q1, Q2 and S are all zero: every component is free'
    if reason is not None:
        return {'(4-20)': {'skipped': reason}, '(4-13)': {'skipped': reason}}
    if np.linalg.cond(space.jacobian(configuration)) > CONDITION_LIMIT:
        error = {'error': f'the task Jacobian is singular at q = {_vector(configuration)}: '
                          'C and G_bar are undefined there; give another configuration'}
        return {'(4-20)': error, '(4-13)': dict(error)}
    damping = _run('damping', timings, _task_damping, model, space, gains, configuration)
    if isinstance(damping, dict):
        return {'(4-20)': damping, '(4-13)': dict(damping)}
    checks = {}
    if gains['S'] is None or not np.any(gains['S']):
        checks['(4-20)'] = {'skipped': 'no integral gain S'}
    else:
        checks['(4-20)'] = _run('(4-20)', timings, integral_gain_condition, model, space,
                                gains['W'], damping, gains['S'], configuration,
                                gravity_bias=bias)
    checks['(4-13)'] = _run('(4-13)', timings, tracking_optimality_conditions, model, space,
                            gains['W'], damping, configuration, gravity_bias=bias)
    return checks


def _task_damping(model, space, gains, q):
    """Q2 + J^-T Q1 J^-1: the task-space damping of both damping terms at ``q``."""
    jacobian = task_dynamics(model, space, q)['jacobian']
    inverse = np.linalg.inv(jacobian)
    damping = gains['Q2'] + inverse.T @ gains['Q1'] @ inverse
    return 0.5 * (damping + damping.T)


def _passed(check):
    if 'error' in check:
        return False
    if check.get('equation') == '(3-40)':
        return check['certified_globally']
    if check.get('equation', '').startswith('(3-34)'):
        return check['mu'] > 0.0 and check['converges']
    if check.get('equation') == '(4-20)':
        return check['holds']
    if check.get('equation') == '(4-13)':
        return check['thesis_conditions']
    return True


def _vector(values, digits=3):
    return '[' + ', '.join(f'{v:.{digits}f}' for v in values) + ']'


def _format_pd(check):
    verdict = {'certified': 'CERTIFIED on the whole box',
               'violated': 'NOT certified: violated',
               'undecided': 'NOT certified: undecided (no violation found)'}[check['verdict']]
    lines = [f'(3-40) W + d2V/dx2 > 0 (joint PD law (3-36)): {verdict}',
             f"  box: {_vector(check['box']['lower'])} .. {_vector(check['box']['upper'])}",
             f"  smallest eigenvalue of W + d2V/dy2 found: {check['min_eigenvalue']:.4g} "
             f"at q = {_vector(check['min_eigenvalue_at'])}"]
    if check.get('gravity_bias') == 'reference':
        lines.append(f'  {REFERENCE_BIAS_NOTE}')
    if check['free_joints']:
        lines.append(f"  free (no stiffness, no gravity; left out): {check['free_joints']}")
    if not check['certified_globally']:
        lines.append(f"  proven on {100.0 * check['certified_fraction']:.1f} % of the box "
                     f"({check['boxes_evaluated']} boxes"
                     f"{'' if check['complete'] else ', budget exhausted'})")
        if check['region'] is None:
            lines.append('  the centre '
                         f"{_vector(check['region_centre'])} is not in a certified box")
        else:
            lines.append(f"  certified box around q = {_vector(check['region_centre'])}:")
            for name, (low, high) in check['region'].items():
                lines.append(f'    {name:>12} in [{low:+.3f}, {high:+.3f}]')
        if check['certifying_scale'] is not None:
            lines.append(f"  scaling W by {check['certifying_scale']:.3g} certifies it at once "
                         '(entrywise bound of d2V/dy2 on the box; a smaller factor may do)')
    if check['sufficient_stiffness'] is not None:
        names = check.get('components') or []
        coordinates = f" on ({', '.join(names)})" if names else ''
        lines.append('  sufficient: W - diag(s) positive definite on the components W or '
                     f"gravity acts on, s = {_vector(check['sufficient_stiffness'], 2)}"
                     f"{coordinates} in W's units (diagonal dominance of d2V/dy2 on the box)")
    return lines


def _format_region(check):
    if check['converges']:
        verdict = ('V0 proven convex on A and the damping positive definite on the controlled '
                   'components: those starts converge to the target')
    elif check['convex'] == 'certified':
        damping = check['damping_min_eigenvalue']
        verdict = ('V0 proven convex on A, but the damping is not positive definite on the '
                   'controlled components'
                   + ('' if damping is None else f' (smallest eigenvalue {damping:.4g})')
                   + ': those starts stay in A, convergence not proven')
    elif check['convex'] == 'violated':
        verdict = 'V0 NOT convex on A: those starts stay in A, convergence not proven'
    else:
        verdict = 'convexity of V0 on A undecided: those starts stay in A, convergence not proven'
    box = ('|y - y_ref| = pi' if check.get('torus', True)
           else f"|y - y_ref| = {_vector(check['half_width'])}")
    lines = [f'(3-34)/3.5 mu = min V0 on the box boundary {box}: '
             f"{check['mu']:.6g} J (guaranteed; found {check['mu_sampled']:.6g} J "
             f"at q = {_vector(check['mu_at'])})",
             f'  starts at rest with V0 < mu stay in A; {verdict}']
    if check.get('gravity_bias') == 'reference':
        lines.append(f'  {REFERENCE_BIAS_NOTE}')
    if check['outside_joint_limits']:
        lines.append('  part of A is outside the joint limits of '
                     f"{', '.join(check['outside_joint_limits'])} (kept: the bound is "
                     'conservative, the arm reaches less of the boundary)')
    return lines


def _format_subsystem(check):
    if check['G_bar_source'] == 'zero':
        source = ("G_bar = 0 (gravity_bias 'current': g(x) cancels gravity in the "
                  'linearisation)')
    elif check['gravity_bias'] == 'reference':
        source = ("G_bar = d2V/dy2 at q (gravity_bias 'reference': g(x_ref(t)) is constant "
                  'once the reference has ended)')
    else:
        source = "G_bar = d2V/dy2 at q (constant gravity bias 'target')"
    lines = [f'  {source}']
    if check['left_out']:
        lines.append(f"  evaluated on ({', '.join(check['components'])}); left out "
                     f"({', '.join(check['left_out'])}): no W, Q or S and no gravity, free "
                     'as in (3-40) (the subsystem with C restricted to the others)')
    if check['ungained_components']:
        lines.append(f"  kept ({', '.join(check['ungained_components'])}): no W, Q or S, but "
                     'gravity acts on them')
    return lines


def _format_integral(check):
    verdict = 'holds' if check['holds'] else 'does NOT hold'
    return [f"(4-20) q_m (g_m + w_m) > s_M / c_m: {check['lhs']:.4g} > {check['rhs']:.4g} "
            f'{verdict}',
            f"  q_m = {check['q_m']:.4g}, g_m = {check['g_bar_m']:.4g}, w_m = {check['w_m']:.4g},"
            f" s_M = {check['s_M']:.4g}, c_m = {check['c_m']:.4g}",
            '  sharper q_m lambda_min(G + W) > s_M / c_m: '
            f"{'holds' if check['holds_sharper'] else 'does not hold'}; linearised (4-16): "
            f"max Re = {check['max_real_part']:.4g} "
            f"({'stable' if check['linearised_stable'] else 'NOT stable'})"
            ] + _format_subsystem(check)


def _format_optimality(check):
    lines = ['(4-13) LQ-optimality conditions: '
             f"{'hold' if check['thesis_conditions'] else 'do NOT hold'}",
             f"  min eig K1 = Q: {check['K1_min_eigenvalue']:.4g}, K2 + G: "
             f"{check['K2_plus_G_min_eigenvalue']:.4g}"]
    if check['T22_min_eigenvalue'] is not None:
        lines.append(f"  T22 = K1 - (R K1^-1 K2 + K2 K1^-1 R): {check['T22_min_eigenvalue']:.4g};"
                     f" T11: {check['T11_min_eigenvalue']:.4g}; X: {check['X_min_eigenvalue']:.4g}"
                     f" -> LQ-optimal with PSD weights: {check['lq_optimal']}")
    return lines + _format_subsystem(check)


def format_report(result):
    """Human-readable text of a ``check_gains`` result."""
    lines = [f"takegaki check-gains: {os.path.basename(result['model']['urdf'])}, "
             f"servo system ({', '.join(result['servo_system'])})"
             + (' = M x' if result['joint_map'] is not None else '')
             + f", gravity_bias {result['gravity_bias']}"]
    if result['target'] is not None:
        lines.append(f"target y = {_vector(result['target'])}, "
                     f"joint target q = {_vector(result['target_joint'])}")
        if result['target_from_delta'] and not result['initial_positions_given']:
            lines.append('  initial positions not given: q0 = 0 assumed (target = y(q0) + '
                         'delta)')
    formatters = {'(3-40)': _format_pd, '(3-34)': _format_region,
                  '(4-20)': _format_integral, '(4-13)': _format_optimality}
    for key, check in result['checks'].items():
        if 'skipped' in check:
            lines.append(f"{key}: skipped ({check['skipped']})")
        elif 'error' in check:
            lines.append(f"{key}: error: {check['error']}")
        else:
            lines.extend(formatters[key](check))
    if result['configuration'] is not None:
        lines.append(f"(4-20)/(4-13) evaluated at q = {_vector(result['configuration'])}")
    lines.append({'pass': 'all checks that ran pass',
                  'fail': 'some checks do not pass (see above)',
                  'nothing checked': 'nothing was checked: every check was skipped '
                                     '(see the reasons above)'}[result['verdict']])
    return '\n'.join(lines)


def _check_gains_command(arguments):
    result = check_gains(arguments.config, max_boxes=arguments.max_boxes,
                         resolution_rad=arguments.resolution_rad)
    if arguments.json:
        print(json.dumps(result, indent=2))
    else:
        print(format_report(result))
    return 0 if result['passed'] else 1


def add_check_gains_subcommand(subparsers):
    """Add ``check-gains CONFIG [--json]`` to the ``takegaki`` CLI's subparsers.

    Exit code 0 if every applicable check passes, 1 if one does not or none
    could run (every check skipped); the caller maps ``TakegakiError`` (an
    unusable configuration) to 2.
    """
    parser = subparsers.add_parser(
        'check-gains', help='check W, Q, S against (3-40), 3.5, (4-20) and (4-13)',
        description='Offline gain certificates of Takegaki & Arimoto (1981): (3-40) '
        'W + d2V/dx2 > 0 on the whole joint box (proven, with the certified region), the '
        'region of attraction of (3-36) (3.5), the integral-gain condition (4-20) and the '
        'LQ-optimality conditions (4-13). (3-40) and 3.5 need gravity_bias target or '
        'reference (law (3-36)). Exit 0: every check that ran passes; 1: one does not, or '
        'nothing could be checked; 2: the configuration is unusable.')
    parser.add_argument('config', help='YAML/JSON: {urdf, servo_system, gains, target, '
                        'gravity_bias, configuration}, a scenario file (arm/servo sections) '
                        'or a ROS parameter file (servo: {ros__parameters: ...})')
    parser.add_argument('--json', action='store_true', help='print the JSON report')
    parser.add_argument('--max-boxes', type=int, default=None,
                        help='box budget of each branch-and-bound search')
    parser.add_argument('--resolution-rad', type=float, default=None,
                        help='smallest box width of the (3-40) search, rad')
    parser.set_defaults(handler=_check_gains_command)
