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

Configuration: a mapping, or a YAML/JSON file (a path, or the name of a
file shipped in config/scenarios or config/params, e.g. ``fig6_2.yaml``), of
one of three shapes, each read by the reader that already exists for it, so
that every error ``takegaki run`` or the servo node gives, check-gains gives
too (exit 2, naming the field):

- a scenario (``{name, arm, servo, duration_s, ...}``): ``Scenario.from_dict``,
  as ``takegaki run`` reads it (every section is validated; ``arm`` and
  ``servo`` are used, with ``servo.reference``'s target or delta from
  ``arm.initial_positions``);
- a ROS parameter file (``servo: {ros__parameters: ...}``, or a top-level
  ``ros__parameters``): ``model_from_parameters`` and
  ``config_from_parameters`` (through ``section_from_parameters``), as the
  servo node reads its parameters; the bridge's ``initial_positions`` are the
  start; other nodes' sections are ignored;
- check-gains's own flat shape ``{urdf, servo_system, gains: {W, Q1, Q2, S},
  target | target_joint | delta, gravity_bias, cylinder_centre, base_link,
  tip_link, gravity_mps2, initial_positions, initial_positions_frame}`` (top-level
  W, Q, Q1, Q2, S win over ``gains``'), read as a scenario's ``arm`` and
  ``servo`` sections by ``Scenario.from_dict``; errors name the flat keys.

``target`` is in task coordinates (in the flat shape a list of joint
positions is accepted when its length is the joint count but not the task
dimension, or as ``target_joint``); a ``delta`` is taken from the initial
positions (q = 0 if none are given; the report says so). ``W`` must be given
in the flat and scenario shapes. ``Q`` is accepted for ``Q2`` (task damping,
which is (3-36)'s Q on y_dot); in (4-20)/(4-13) the damping is
Q2 + J^-T Q1 J^-1.

check-gains's own settings may be added at the top level of every shape:
``configuration`` (where (4-20)/(4-13) are evaluated, default the target's
joint positions; also the start of the inverse kinematics of a task target),
``box`` {lower, upper} and ``resolution_rad`` of the (3-40) search,
``half_width`` of the 3.5 box, ``max_boxes`` (command-line values win).

Verdict: ``passed`` when at least one check ran and every check that ran
holds; when every check was skipped the verdict is 'nothing checked' and the
command exits 1, as for a failed check (the skip reasons say what is missing).
"""

from dataclasses import dataclass
import json
import os
import time

import numpy as np

from takegaki_control.certificates.gain_conditions import (CONDITION_LIMIT,
                                                           integral_gain_condition, task_dynamics,
                                                           tracking_optimality_conditions)
from takegaki_control.certificates.pd_certificate import (DEFAULT_RESOLUTION_RAD, joint_box,
                                                          joint_pd_certificate, PdCertificate)
from takegaki_control.certificates.region_of_attraction import (region_of_attraction,
                                                                RegionOfAttraction,
                                                                torus_box_reason)
from takegaki_control.certificates.trig_potential import TrigPotential
from takegaki_control.errors import ConfigError, ConfigTypeError, ModelError
from takegaki_control.law.servo_config import ServoConfig
from takegaki_control.resources import resolve_path
from takegaki_control.ros.servo_parameters import (coerce_parameter, config_from_parameters,
                                                   model_from_parameters)
from takegaki_control.runners.scenario import ARM_KEYS, Scenario
from takegaki_control.task import joint_positions, joint_space_map, TaskSpace
from takegaki_control.validation import (finite_float, float_vector, integer, keys, mapping,
                                         yaml_file)

__all__ = ['PdCertificate', 'RegionOfAttraction', 'add_check_gains_subcommand', 'check_gains',
           'format_report', 'integral_gain_condition', 'joint_pd_certificate',
           'region_of_attraction', 'tracking_optimality_conditions']

FLAT_KEYS = ('urdf', 'base_link', 'tip_link', 'gravity_mps2', 'initial_positions',
             'initial_positions_frame', 'servo_system', 'cylinder_centre', 'gains',
             'gravity_bias', 'target', 'target_joint', 'delta')
GAIN_KEYS = ('W', 'Q', 'Q1', 'Q2', 'S')
#: check-gains's own settings, accepted at the top level of every shape.
OPTION_KEYS = ('configuration', 'box', 'half_width', 'max_boxes', 'resolution_rad')
BOX_KEYS = ('lower', 'upper')
PARAMETERS_KEY = 'ros__parameters'
# Parameters every ROS node has; not the servo's own.
ROS_NODE_PARAMETERS = ('use_sim_time',)
#: Stand-ins for the scenario fields check-gains has no use for (flat shape only).
FLAT_SCENARIO = {'name': 'check-gains', 'duration_s': 1.0}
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


@dataclass(frozen=True)
class _Setup:
    """What the checks need from a configuration, as the configuration's reader made it.

    Attributes:
        urdf: Path of the arm's URDF, or '(robot_description)'.
        model: ``RobotModel``.
        servo: ``ServoConfig`` (system, cylinder centre, gains, gravity bias).
        initial: Joint positions at the start, rad.
        initial_given: Whether the configuration gave them (else q = 0).
        goal: (kind, value, field) of the final target, kind 'target' (task
            coordinates), 'delta' (from the start) or 'joint' (joint positions);
            None when none is given.
    """

    urdf: str
    model: object
    servo: ServoConfig
    initial: np.ndarray
    initial_given: bool
    goal: tuple


def _read(config):
    """(what the checks need, check-gains's own settings) from a configuration of any shape."""
    base_dir = source = None
    if isinstance(config, (str, os.PathLike)):
        source = resolve_path(config, 'scenarios', 'params', field='config')
        base_dir = os.path.dirname(source)
        config = yaml_file('config', source)
    mapping('config', config, required=True)
    options = {key: config[key] for key in OPTION_KEYS if key in config}
    values = {key: value for key, value in config.items() if key not in OPTION_KEYS}
    if _parameters(values)[0] is not None:
        return _from_parameters(values), options
    if 'arm' in values or 'servo' in values:
        return _from_scenario(values, base_dir, source), options
    return _from_flat(values, base_dir), options


def _parameters(config):
    """The servo's parameters and their dotted prefix, or (None, None) if not a parameter file."""
    if isinstance(config.get(PARAMETERS_KEY), dict):
        return config[PARAMETERS_KEY], PARAMETERS_KEY
    servo = config.get('servo')
    if isinstance(servo, dict) and isinstance(servo.get(PARAMETERS_KEY), dict):
        return servo[PARAMETERS_KEY], f'servo.{PARAMETERS_KEY}'
    return None, None


def _from_scenario(values, base_dir, source):
    """A scenario, read by the reader of ``takegaki run`` (``Scenario.from_dict``)."""
    scenario = Scenario.from_dict(values, base_dir=base_dir, source_path=source)
    section = values['servo']
    if 'W' not in (section.get('gains') or {}):
        raise ConfigError('servo.gains.W', None, 'W is needed for every check')
    goal = None
    if 'reference' in section:
        reference = scenario.servo.reference
        key = 'target' if reference.target is not None else 'delta'
        goal = (key, getattr(reference, key), f'servo.reference.{key}')
    return _Setup(scenario.urdf_path, scenario.model, scenario.servo,
                  scenario.initial_positions, 'initial_positions' in values['arm'], goal)


def _from_parameters(values):
    """A ROS parameter file, read as the servo node reads its parameters.

    The model by ``model_from_parameters`` and the servo by
    ``config_from_parameters`` (which reads them with ``section_from_parameters``),
    the values coerced as the node's declarations take them; the bridge's
    ``initial_positions`` are the start.
    """
    parameters, prefix = _parameters(values)
    nodes = [key for key, value in values.items()
             if isinstance(value, dict) and isinstance(value.get(PARAMETERS_KEY), dict)]
    keys('', values, (PARAMETERS_KEY,) + tuple(nodes) + OPTION_KEYS)
    parameters = {key: value for key, value in parameters.items()
                  if key not in ROS_NODE_PARAMETERS}
    try:
        parameters = {key: coerce_parameter(key, value) for key, value in parameters.items()}
        urdf, model = model_from_parameters(parameters)
        servo = config_from_parameters(parameters, model)
    except (ConfigError, ConfigTypeError) as error:
        raise error.prefixed(prefix) from None
    bridge = (values.get('bridge') or {}).get(PARAMETERS_KEY) or {}
    given = bool(bridge.get('initial_positions'))
    initial = (float_vector(f'bridge.{PARAMETERS_KEY}.initial_positions',
                            bridge['initial_positions'], model.dof)
               if given else np.zeros(model.dof))
    goal = None
    # No target and no delta: the servo holds its first state, which is not known here.
    for key in ('target', 'delta'):
        if parameters.get(key):
            goal = (key, getattr(servo.reference, key), f'{prefix}.{key}')
    return _Setup(urdf, model, servo, initial, given, goal)


def _from_flat(values, base_dir):
    """check-gains's own shape, read as the ``arm`` and ``servo`` sections of a scenario."""
    values = {key: value for key, value in values.items() if value is not None}
    keys('', values, FLAT_KEYS + GAIN_KEYS + OPTION_KEYS)
    if 'urdf' not in values:
        raise ConfigError('urdf', None, 'name the arm: urdf (or arm.urdf)')
    gains = values.get('gains', {})
    if not isinstance(gains, dict):
        raise ConfigTypeError('gains', gains, 'a mapping {W, Q1, Q2, S}')
    overrides = {key: values[key] for key in GAIN_KEYS if key in values}
    gains = dict(gains, **overrides)     # top-level W, Q, Q1, Q2, S win
    fields = {key: key if key in overrides else f'gains.{key}' for key in gains}
    if 'Q' in gains:
        if 'Q2' in gains:
            raise ConfigError(fields['Q'], gains['Q'], 'give Q2 (task damping) or its alias Q')
        gains['Q2'], fields['Q2'] = gains.pop('Q'), fields.pop('Q')
    if 'W' not in gains:
        raise ConfigError('gains.W', None, 'W is needed for every check')
    goals = [key for key in ('target', 'target_joint', 'delta') if key in values]
    if len(goals) > 1:
        raise ConfigError(goals[1], values[goals[1]],
                          f'give one of target, target_joint or delta (also got {goals[0]})')
    servo = {'system': values.get('servo_system', 'joint'), 'gains': gains}
    servo.update({key: values[key] for key in ('cylinder_centre', 'gravity_bias')
                  if key in values})
    arm = {key: values[key] for key in ARM_KEYS if key in values}
    try:
        scenario = Scenario.from_dict(dict(FLAT_SCENARIO, arm=arm, servo=servo),
                                      base_dir=base_dir)
    except (ConfigError, ConfigTypeError) as error:
        raise _flat_error(error, fields) from None
    goal = None
    if goals:
        key = goals[0]
        goal = ('joint' if key == 'target_joint' else key, values[key], key)
    return _Setup(scenario.urdf_path, scenario.model, scenario.servo,
                  scenario.initial_positions, 'initial_positions' in values, goal)


def _flat_error(error, gain_fields):
    """A scenario reader's error named as in the flat shape (``servo.gains.W`` -> ``gains.W``)."""
    field = str(error.field)
    if field.startswith('servo.gains.'):
        name = field[len('servo.gains.'):]
        field = gain_fields.get(name, f'gains.{name}')
    elif field.startswith('servo.system'):
        field = 'servo_system' + field[len('servo.system'):]
    elif field.startswith(('arm.', 'servo.')):
        field = field.split('.', 1)[1]
    return error.renamed(field)


def _targets(setup, space, joint_map, configuration):
    """(task target, joint target) of the setup's goal, or (None, None)."""
    if setup.goal is None:
        return None, None
    kind, value, field = setup.goal
    m, n = space.dimension, setup.model.dof
    if kind == 'target' and m != n and np.size(value) == n:
        kind = 'joint'      # a list of joint positions (flat shape)
    if kind == 'joint':
        joint_target = float_vector(field, value, n)
        return space.value(joint_target), joint_target
    target = float_vector(field, value, m)
    if kind == 'delta':
        target = space.value(setup.initial) + target
    start = setup.initial if configuration is None else configuration
    return target, joint_positions(space, target, start, field, joint_map)


def _gains(servo):
    gains = servo.gains
    return {'W': gains.W, 'Q1': gains.Q1, 'Q2': gains.Q2, 'S': gains.S}


def _options(values, model, space, max_boxes, resolution_rad):
    """The search settings, validated here so that a bad one is a ConfigError up front.

    Command-line values (``max_boxes``, ``resolution_rad``) win over the file's.
    """
    options = {'max_boxes': None, 'resolution_rad': DEFAULT_RESOLUTION_RAD,
               'lower': None, 'upper': None, 'half_width': None, 'configuration': None}
    max_boxes = max_boxes if max_boxes is not None else values.get('max_boxes')
    if max_boxes is not None:
        options['max_boxes'] = integer('max_boxes', max_boxes, minimum=1)
    resolution_rad = resolution_rad if resolution_rad is not None else values.get(
        'resolution_rad')
    if resolution_rad is not None:
        options['resolution_rad'] = finite_float('resolution_rad', resolution_rad,
                                                 minimum=1e-9)
    if values.get('box') is not None:
        box = mapping('box', values['box'], BOX_KEYS, required=True)
        if box:
            options['lower'], options['upper'] = joint_box(
                model, box.get('lower'), box.get('upper'), field_prefix='box.')
    if values.get('half_width') is not None:
        half = float_vector('half_width', values['half_width'], space.dimension)
        if np.any(half <= 0.0):
            raise ConfigError('half_width', values['half_width'], 'entries must be > 0')
        options['half_width'] = half
    if values.get('configuration') is not None:
        options['configuration'] = float_vector('configuration', values['configuration'],
                                                model.dof)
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
    setup, values = _read(config)
    model, servo = setup.model, setup.servo
    space = TaskSpace.from_spec(model, servo.system, servo.cylinder_centre)
    joint_map = joint_space_map(space)
    gains = _gains(servo)
    bias = servo.gravity_bias
    options = _options(values, model, space, max_boxes, resolution_rad)
    target, joint_target = _targets(setup, space, joint_map, options['configuration'])
    configuration = (joint_target if options['configuration'] is None
                     else options['configuration'])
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
        'model': {'urdf': setup.urdf, 'joint_names': list(model.joint_names),
                  'gravity_mps2': float(np.linalg.norm(model.gravity_world))},
        'servo_system': names,
        'cylinder_centre': list(servo.cylinder_centre),
        'joint_map': None if joint_map is None else joint_map.tolist(),
        'gravity_bias': bias,
        'gains': {name: (None if value is None else value.tolist())
                  for name, value in gains.items()},
        'target': None if target is None else target.tolist(),
        'target_joint': None if joint_target is None else joint_target.tolist(),
        'configuration': None if configuration is None else configuration.tolist(),
        'initial_positions': setup.initial.tolist(),
        'initial_positions_given': setup.initial_given,
        'target_from_delta': setup.goal is not None and setup.goal[0] == 'delta',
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
    parser.add_argument('config', help='YAML/JSON file, or the name of a shipped one '
                        '(fig6_2.yaml, cacs_si.yaml): a scenario (read as `takegaki run` reads '
                        'it), a ROS parameter file (servo: {ros__parameters: ...}, read as the '
                        'servo node reads it) or {urdf, servo_system, gains, target, '
                        'gravity_bias, configuration}')
    parser.add_argument('--json', action='store_true', help='print the JSON report')
    parser.add_argument('--max-boxes', type=int, default=None,
                        help='box budget of each branch-and-bound search')
    parser.add_argument('--resolution-rad', type=float, default=None,
                        help='smallest box width of the (3-40) search, rad')
    parser.set_defaults(handler=_check_gains_command)
