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

Configuration: see :mod:`takegaki_control.certificates.gain_setup` (a scenario,
a ROS parameter file or check-gains's own flat shape, each read by the reader
that already exists for it). The text of a report:
:mod:`takegaki_control.certificates.gain_report`.

Verdict: ``passed`` when at least one check ran and every check that ran
holds; when every check was skipped the verdict is 'nothing checked' and the
command exits 1, as for a failed check (the skip reasons say what is missing).
"""

import json
import time

import numpy as np

from takegaki_control.certificates.gain_conditions import (CONDITION_LIMIT,
                                                           integral_gain_condition, task_dynamics,
                                                           tracking_optimality_conditions)
from takegaki_control.certificates.gain_report import format_report, vector_text
from takegaki_control.certificates.gain_setup import (gains_of, read_config, search_options,
                                                      targets)
from takegaki_control.certificates.pd_certificate import joint_pd_certificate, PdCertificate
from takegaki_control.certificates.region_of_attraction import (region_of_attraction,
                                                                RegionOfAttraction,
                                                                torus_box_reason)
from takegaki_control.certificates.trig_potential import TrigPotential
from takegaki_control.errors import ModelError
from takegaki_control.task import joint_space_map, TaskSpace

__all__ = ['PdCertificate', 'RegionOfAttraction', 'add_check_gains_subcommand', 'check_gains',
           'format_report', 'integral_gain_condition', 'joint_pd_certificate',
           'region_of_attraction', 'tracking_optimality_conditions']

CURRENT_BIAS_REASON = (
    "gravity_bias 'current': g(x) is compensated at the current state, law (3-19), whose "
    'H = 1/2 x_dot^T R x_dot + 1/2 e^T W e never increases for any W, Q >= 0 (SPEC 2.2); '
    '(3-40) and 3.5 are conditions of (3-36) (constant bias g(x_bar)): set gravity_bias: '
    'target to check (3-36)')
NOT_JOINT_REASON = ('(3-40) and 3.5 are conditions of the joint PD law (3-36); this servo '
                    'system is not a linear map of the joints, so its law is (3-19), which '
                    'compensates g(x) at the current state and whose H = 1/2 x_dot^T R x_dot + '
                    '1/2 e^T W e never increases for any W, Q >= 0 (SPEC 2.2)')

COMPUTED_TORQUE_REASON = (
    'the law is the computed-torque baseline (servo.computed_torque), not one of the '
    "thesis's: (3-40), 3.5, (4-20) and (4-13) are conditions of (3-36), (4-15) and (3-19), "
    'and none applies to it (its own exact-model closed loop is e_ddot + Kv e_dot + Kp e = 0, '
    'stable for Kp, Kv > 0, but nothing is certified for a model error)')
CHECK_NAMES = ('(3-40)', '(3-34)', '(4-20)', '(4-13)')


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
    setup, values = read_config(config)
    model, servo = setup.model, setup.servo
    space = TaskSpace.from_spec(model, servo.system, servo.cylinder_centre)
    joint_map = joint_space_map(space)
    gains = gains_of(servo)
    bias = servo.gravity_bias
    options = search_options(values, model, space, max_boxes, resolution_rad)
    target, joint_target = targets(setup, space, joint_map, options['configuration'])
    configuration = (joint_target if options['configuration'] is None
                     else options['configuration'])
    timings, checks = {}, {}
    potential = TrigPotential(model)
    names = list(space.names)
    if servo.computed_torque is not None:
        checks = {name: {'skipped': COMPUTED_TORQUE_REASON} for name in CHECK_NAMES}
    elif joint_map is None or bias == 'current':
        reason = NOT_JOINT_REASON if joint_map is None else CURRENT_BIAS_REASON
        checks['(3-40)'] = {'skipped': reason}
        checks['(3-34)'] = {'skipped': reason}
    else:
        checks['(3-40)'] = _joint_pd(model, gains, joint_map, joint_target, options, potential,
                                     timings, names, bias)
        checks['(3-34)'] = _region(model, gains, joint_map, target, options, potential,
                                   timings, bias)
    if servo.computed_torque is None:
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
        error = {'error': f'the task Jacobian is singular at q = {vector_text(configuration)}: '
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
