"""What check-gains checks, read from a configuration by the readers that already exist.

A configuration is a mapping, or a YAML/JSON file (a path, or the name of a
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
"""

from dataclasses import dataclass
import os

import numpy as np

from takegaki_control.certificates.pd_certificate import DEFAULT_RESOLUTION_RAD, joint_box
from takegaki_control.errors import ConfigError, ConfigTypeError
from takegaki_control.law.servo_config import ServoConfig
from takegaki_control.resources import resolve_path
from takegaki_control.ros.servo_parameters import (coerce_parameter, config_from_parameters,
                                                   model_from_parameters)
from takegaki_control.runners.scenario import ARM_KEYS, Scenario
from takegaki_control.task import joint_positions
from takegaki_control.validation import (finite_float, float_vector, integer, keys, mapping,
                                         yaml_file)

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


@dataclass(frozen=True)
class Setup:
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


def read_config(config):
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
    if 'W' not in (section.get('gains') or {}) and 'computed_torque' not in section:
        raise ConfigError('servo.gains.W', None, 'W is needed for every check')
    goal = None
    if 'reference' in section:
        reference = scenario.servo.reference
        key = 'target' if reference.target is not None else 'delta'
        goal = (key, getattr(reference, key), f'servo.reference.{key}')
    return Setup(scenario.urdf_path, scenario.model, scenario.servo,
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
    return Setup(urdf, model, servo, initial, given, goal)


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
    return Setup(scenario.urdf_path, scenario.model, scenario.servo,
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


def targets(setup, space, joint_map, configuration):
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


def gains_of(servo):
    """W, Q1, Q2, S of a ``ServoConfig`` by name."""
    gains = servo.gains
    return {'W': gains.W, 'Q1': gains.Q1, 'Q2': gains.Q2, 'S': gains.S}


def search_options(values, model, space, max_boxes, resolution_rad):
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
