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

Configuration (either shape, or both merged; flat keys win)::

    {urdf, servo_system, gains: {W, Q1, Q2, S}, target, configuration}
    {arm: {urdf, initial_positions, ...}, servo: {system, gains, reference: {target}}}

``target`` is in task coordinates (a list of joint positions is accepted when
its length is the joint count but not the task dimension, or as
``target_joint``); ``reference.delta`` is taken from the initial positions.
``configuration`` is where (4-20)/(4-13) are evaluated (default the target's
joint positions). ``Q`` is accepted for ``Q2`` (task damping, which is (3-36)'s
Q on y_dot); in (4-20)/(4-13) the damping is Q2 + J^-T Q1 J^-1.
"""

import json
import os
import time

import numpy as np

from takegaki_control.errors import ConfigError, ConfigTypeError, TakegakiError
from takegaki_control.gain_conditions import (integral_gain_condition, task_dynamics,
                                              tracking_optimality_conditions)
from takegaki_control.pd_certificate import (DEFAULT_RESOLUTION_RAD, joint_pd_certificate,
                                             PdCertificate)
from takegaki_control.region_of_attraction import region_of_attraction, RegionOfAttraction
from takegaki_control.resources import resolve_path
from takegaki_control.robot_model import RobotModel
from takegaki_control.servo_config import joint_space_map
from takegaki_control.task import TaskSpace
from takegaki_control.trig_potential import TrigPotential
from takegaki_control.validation import finite_float, float_vector, gain_matrix
import yaml

__all__ = ['PdCertificate', 'RegionOfAttraction', 'add_check_gains_subcommand', 'check_gains',
           'format_report', 'integral_gain_condition', 'joint_pd_certificate',
           'region_of_attraction', 'tracking_optimality_conditions']

FLAT_KEYS = ('urdf', 'base_link', 'tip_link', 'gravity_mps2', 'servo_system',
             'cylinder_centre', 'gains', 'target', 'target_joint', 'delta', 'configuration',
             'initial_positions', 'initial_positions_frame', 'box', 'half_width', 'max_boxes',
             'resolution_rad')
GAIN_KEYS = ('W', 'Q', 'Q1', 'Q2', 'S')
IK_ITERATIONS = 200
IK_TOLERANCE = 1e-10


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


def _normalise(config):
    """One flat dict from the flat, scenario (arm/servo) or ROS-parameter shapes."""
    config = _load(config)
    flat = {}
    parameters = config.get('ros__parameters')
    servo = config.get('servo')
    if isinstance(servo, dict) and isinstance(servo.get('ros__parameters'), dict):
        parameters, servo = servo['ros__parameters'], None
    if isinstance(parameters, dict):
        system = parameters.get('servo_system')
        if isinstance(system, str) and system not in ('joint', 'cartesian', 'cylindrical'):
            system = yaml.safe_load(system)
        flat.update({'urdf': parameters.get('urdf_path'), 'servo_system': system,
                     'target': parameters.get('target'),
                     'gains': {k: parameters[k] for k in GAIN_KEYS if k in parameters}})
    arm = config.get('arm')
    if isinstance(arm, dict):
        for key in ('urdf', 'base_link', 'tip_link', 'gravity_mps2', 'initial_positions',
                    'initial_positions_frame'):
            if key in arm:
                flat[key] = arm[key]
    if isinstance(servo, dict):
        for source, target in (('system', 'servo_system'), ('cylinder_centre', 'cylinder_centre'),
                               ('gains', 'gains')):
            if source in servo:
                flat[target] = servo[source]
        reference = servo.get('reference')
        if isinstance(reference, dict):
            for key in ('target', 'delta'):
                if reference.get(key) is not None:
                    flat[key] = reference[key]
    for key in FLAT_KEYS:
        if key in config:
            flat[key] = config[key]
    for key in GAIN_KEYS:
        if key in config:
            flat.setdefault('gains', {})
            flat['gains'] = dict(flat['gains'] or {}, **{key: config[key]})
    flat = {key: value for key, value in flat.items() if value is not None}
    if 'urdf' not in flat:
        raise ConfigError('urdf', None, 'name the arm: urdf (or arm.urdf)')
    return flat


def _model(flat):
    if not isinstance(flat['urdf'], str):
        raise ConfigTypeError('urdf', flat['urdf'], 'a URDF path or shipped name')
    gravity = finite_float('gravity_mps2', flat.get('gravity_mps2', 9.8), minimum=0.0)
    path = resolve_path(flat['urdf'], 'urdf')
    return path, RobotModel.from_urdf(path, base_link=flat.get('base_link'),
                                      tip_link=flat.get('tip_link'),
                                      gravity_world=(0.0, 0.0, -gravity))


def _initial(flat, model):
    initial = float_vector('initial_positions', flat.get('initial_positions',
                                                         [0.0] * model.dof), model.dof)
    if flat.get('initial_positions_frame', 'joint') == 'absolute':
        try:
            from takegaki_control.scenario import absolute_to_joint
        except ImportError as error:  # the scenario module is optional here
            raise ConfigError('initial_positions_frame', 'absolute',
                              f'needs takegaki_control.scenario ({error})') from None
        initial = absolute_to_joint(model, initial)
    return initial


def _inverse_kinematics(space, target, start):
    """Joint positions with f(q) = target by damped Newton steps from ``start``."""
    q = np.array(start, dtype=float)
    for _ in range(IK_ITERATIONS):
        value, jacobian = space.evaluate(q)
        error = target - value
        if np.linalg.norm(error) < IK_TOLERANCE:
            return q
        damping = 1e-6 * np.eye(len(target))
        q = q + jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + damping, error)
    raise ConfigError('target', target.tolist(),
                      'inverse kinematics did not reach it; give configuration (joint positions)')


def _targets(flat, model, space, joint_map, initial):
    """(task target, joint target) from target / target_joint / delta, or (None, None)."""
    m, n = space.dimension, model.dof
    target = flat.get('target')
    joint_target = flat.get('target_joint')
    if target is not None and joint_target is None and m != n and np.size(target) == n:
        target, joint_target = None, target
    if joint_target is not None:
        joint_target = float_vector('target_joint', joint_target, n)
        return space.value(joint_target), joint_target
    if target is None and flat.get('delta') is not None:
        target = space.value(initial) + float_vector('delta', flat['delta'], m)
    if target is None:
        return None, None
    target = float_vector('target', target, m)
    if joint_map is not None:
        return target, np.linalg.solve(joint_map, target)
    start = flat.get('configuration', initial)
    return target, _inverse_kinematics(space, target, float_vector('configuration', start, n))


def _gains(flat, model, space):
    m, n = space.dimension, model.dof
    gains = flat.get('gains') or {}
    if not isinstance(gains, dict):
        raise ConfigTypeError('gains', gains, 'a mapping {W, Q1, Q2, S}')
    unknown = sorted(set(gains) - set(GAIN_KEYS))
    if unknown:
        raise ConfigError(f'gains.{unknown[0]}', gains[unknown[0]],
                          f'unknown gain; valid: {list(GAIN_KEYS)}')
    if 'W' not in gains:
        raise ConfigError('gains.W', None, 'W is needed for every check')
    if 'Q' in gains and 'Q2' in gains:
        raise ConfigError('gains.Q', gains['Q'], 'give Q2 (task damping) or its alias Q')
    return {
        'W': gain_matrix('gains.W', gains['W'], m),
        'Q1': gain_matrix('gains.Q1', gains.get('Q1', 0.0), n),
        'Q2': gain_matrix('gains.Q2', gains.get('Q2', gains.get('Q', 0.0)), m),
        'S': None if gains.get('S') is None else gain_matrix('gains.S', gains['S'], m),
    }


def _run(name, timings, function, *args, **kwargs):
    start = time.perf_counter()
    try:
        return function(*args, **kwargs)
    except TakegakiError as error:
        return {'error': str(error)}
    finally:
        timings[name] = round(time.perf_counter() - start, 4)


def check_gains(config, max_boxes=None, resolution_rad=None):
    """Run every applicable check of SPEC §2.2 on a servo configuration.

    Args:
        config: A mapping (flat, scenario or ROS-parameter shape; see the module
            docstring) or the path of a YAML/JSON file holding one.
        max_boxes: Box budget of the branch-and-bound searches (default: theirs).
        resolution_rad: Smallest box width of the (3-40) search.

    Returns:
        dict: JSON-able: ``model``, ``servo_system``, ``target``, ``configuration``,
        ``checks`` ({'(3-40)', '(3-34)', '(4-20)', '(4-13)'}: each a result, or
        ``{'skipped': reason}`` / ``{'error': message}``), ``passed`` (every check
        that ran holds) and ``timing_s``.

    Raises:
        ConfigError, ConfigTypeError: The configuration itself is unusable.
    """
    flat = _normalise(config)
    path, model = _model(flat)
    centre = tuple(float_vector('cylinder_centre', flat.get('cylinder_centre', [0.0] * 3), 3))
    space = TaskSpace.from_spec(model, flat.get('servo_system', 'joint'), centre)
    joint_map = joint_space_map(space)
    gains = _gains(flat, model, space)
    initial = _initial(flat, model)
    target, joint_target = _targets(flat, model, space, joint_map, initial)
    configuration = flat.get('configuration')
    configuration = (float_vector('configuration', configuration, model.dof)
                     if configuration is not None else joint_target)
    # Command-line values win over the file's.
    max_boxes = max_boxes if max_boxes is not None else flat.get('max_boxes')
    resolution_rad = (resolution_rad if resolution_rad is not None
                      else flat.get('resolution_rad')) or DEFAULT_RESOLUTION_RAD
    box = flat.get('box') or {}
    timings, checks = {}, {}
    potential = TrigPotential(model)
    if joint_map is None:
        reason = ('(3-40) is the condition of the joint PD law (3-36); this servo system is '
                  'not a linear map of the joints (its law (3-19) compensates g(x))')
        checks['(3-40)'] = {'skipped': reason}
        checks['(3-34)'] = {'skipped': reason}
    else:
        result = _run('(3-40)', timings, joint_pd_certificate, model, gains['W'], joint_map,
                      box.get('lower'), box.get('upper'), centre=joint_target,
                      resolution_rad=resolution_rad, max_boxes=max_boxes, potential=potential)
        checks['(3-40)'] = result.as_dict() if isinstance(result, PdCertificate) else result
        if target is None:
            checks['(3-34)'] = {'skipped': 'no target given'}
        else:
            kwargs = {} if max_boxes is None else {'max_boxes': max_boxes}
            result = _run('(3-34)', timings, region_of_attraction, model, gains['W'], target,
                          joint_map, half_width=flat.get('half_width', np.pi),
                          potential=potential, **kwargs)
            checks['(3-34)'] = (result.as_dict() if isinstance(result, RegionOfAttraction)
                                else result)
    if configuration is None:
        checks['(4-20)'] = {'skipped': 'no target or configuration given'}
        checks['(4-13)'] = {'skipped': 'no target or configuration given'}
    else:
        damping = _run('damping', timings, _task_damping, model, space, gains, configuration)
        if isinstance(damping, dict):
            checks['(4-20)'] = checks['(4-13)'] = damping
        else:
            if gains['S'] is None or not np.any(gains['S']):
                checks['(4-20)'] = {'skipped': 'no integral gain S'}
            else:
                checks['(4-20)'] = _run('(4-20)', timings, integral_gain_condition, model,
                                        space, gains['W'], damping, gains['S'], configuration)
            checks['(4-13)'] = _run('(4-13)', timings, tracking_optimality_conditions, model,
                                    space, gains['W'], damping, configuration)
    return {
        'model': {'urdf': path, 'joint_names': list(model.joint_names),
                  'gravity_mps2': float(np.linalg.norm(model.gravity_world))},
        'servo_system': list(space.names),
        'joint_map': None if joint_map is None else joint_map.tolist(),
        'gains': {name: (None if value is None else value.tolist())
                  for name, value in gains.items()},
        'target': None if target is None else target.tolist(),
        'target_joint': None if joint_target is None else joint_target.tolist(),
        'configuration': None if configuration is None else configuration.tolist(),
        'checks': checks,
        'passed': all(_passed(check) for check in checks.values()
                      if 'skipped' not in check),
        'timing_s': timings,
    }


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
        return check['mu'] > 0.0 and check['convex'] == 'certified'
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
             f"  smallest eigenvalue found: {check['min_eigenvalue']:.4g} "
             f"at q = {_vector(check['min_eigenvalue_at'])}"]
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
                         '(entrywise bound of d2V/dx2; a smaller factor may do)')
    lines.append('  diagonal joint stiffness that always certifies (diagonal dominance): '
                 f"{_vector(check['sufficient_stiffness'], 2)}")
    return lines


def _format_region(check):
    convex = {'certified': 'proven convex on A: those starts converge to the target',
              'violated': 'NOT convex on A: those starts stay in A, convergence not proven',
              'undecided': 'convexity on A undecided: those starts stay in A'}[check['convex']]
    return ['(3-34)/3.5 mu = min V0 on the box boundary |y - y_ref| = pi: '
            f"{check['mu']:.6g} J (guaranteed; found {check['mu_sampled']:.6g} J "
            f"at q = {_vector(check['mu_at'])})",
            f'  starts at rest with V0 < mu stay in A; V0 {convex}']


def _format_integral(check):
    verdict = 'holds' if check['holds'] else 'does NOT hold'
    return [f"(4-20) q_m (g_m + w_m) > s_M / c_m: {check['lhs']:.4g} > {check['rhs']:.4g} "
            f'{verdict}',
            f"  q_m = {check['q_m']:.4g}, g_m = {check['g_bar_m']:.4g}, w_m = {check['w_m']:.4g},"
            f" s_M = {check['s_M']:.4g}, c_m = {check['c_m']:.4g}",
            '  sharper q_m lambda_min(G + W) > s_M / c_m: '
            f"{'holds' if check['holds_sharper'] else 'does not hold'}; linearised (4-16): "
            f"max Re = {check['max_real_part']:.4g} "
            f"({'stable' if check['linearised_stable'] else 'NOT stable'})"]


def _format_optimality(check):
    lines = ['(4-13) LQ-optimality conditions: '
             f"{'hold' if check['thesis_conditions'] else 'do NOT hold'}",
             f"  min eig K1 = Q: {check['K1_min_eigenvalue']:.4g}, K2 + G: "
             f"{check['K2_plus_G_min_eigenvalue']:.4g}"]
    if check['T22_min_eigenvalue'] is not None:
        lines.append(f"  T22 = K1 - (R K1^-1 K2 + K2 K1^-1 R): {check['T22_min_eigenvalue']:.4g};"
                     f" T11: {check['T11_min_eigenvalue']:.4g}; X: {check['X_min_eigenvalue']:.4g}"
                     f" -> LQ-optimal with PSD weights: {check['lq_optimal']}")
    return lines


def format_report(result):
    """Human-readable text of a ``check_gains`` result."""
    lines = [f"takegaki check-gains: {os.path.basename(result['model']['urdf'])}, "
             f"servo system ({', '.join(result['servo_system'])})"
             + (' = M x' if result['joint_map'] is not None else '')]
    if result['target'] is not None:
        lines.append(f"target y = {_vector(result['target'])}, "
                     f"joint target q = {_vector(result['target_joint'])}")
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
    lines.append('all checks that ran pass' if result['passed']
                 else 'some checks do not pass (see above)')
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

    Exit code 0 if every applicable check passes, 1 if one does not; the
    caller maps ``TakegakiError`` to 2.
    """
    parser = subparsers.add_parser(
        'check-gains', help='check W, Q, S against (3-40), 3.5, (4-20) and (4-13)',
        description='Offline gain certificates of Takegaki & Arimoto (1981): (3-40) '
        'W + d2V/dx2 > 0 on the whole joint box (proven, with the certified region), the '
        'region of attraction of (3-36) (3.5), the integral-gain condition (4-20) and the '
        'LQ-optimality conditions (4-13).')
    parser.add_argument('config', help='YAML/JSON: {urdf, servo_system, gains, target, '
                        'configuration} or a scenario file (arm/servo sections)')
    parser.add_argument('--json', action='store_true', help='print the JSON report')
    parser.add_argument('--max-boxes', type=int, default=None,
                        help='box budget of each branch-and-bound search')
    parser.add_argument('--resolution-rad', type=float, default=None,
                        help='smallest box width of the (3-40) search, rad')
    parser.set_defaults(handler=_check_gains_command)
