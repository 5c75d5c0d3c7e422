"""Servo node parameter table and its mapping to ServoConfig (ROS-free, no rclpy)."""

import math
import os
import subprocess
import sys

from conftest import ROOT, SI_URDF
import numpy as np
import pytest
from takegaki_control import ConfigError, ConfigTypeError, RobotModel
from takegaki_control.law.servo import Servo
from takegaki_control.law.servo_config import ServoConfig
from takegaki_control.ros.servo_parameters import (check_parameter, coerce_parameter,
                                                   config_from_parameters, default_parameters,
                                                   descriptor_fields, markdown_table,
                                                   parameter_for_field, PARAMETERS,
                                                   parameters_from_config, section_from_parameters,
                                                   SPECS, TYPES)
import yaml

THETA4 = '{name: theta4, weights: {joint2: 1, joint3: 1, joint4: 1}}'
CARTESIAN = f'[x, y, z, {THETA4}]'
PARAMS_DIR = os.path.join(ROOT, 'config', 'params')


@pytest.fixture(scope='module')
def model():
    """The S.I model."""
    return RobotModel.from_urdf(SI_URDF)


def _rejected(values, model):
    with pytest.raises((ConfigError, ConfigTypeError)) as error:
        config_from_parameters(values, model)
    return error.value


def test_importing_needs_no_rclpy():
    """servo_parameters imports without rclpy (so the node's validation is unit-testable)."""
    code = ('import sys, takegaki_control.ros.servo_parameters; '
            "sys.exit(1 if 'rclpy' in sys.modules else 0)")
    environment = dict(os.environ, PYTHONPATH=ROOT)
    assert subprocess.run([sys.executable, '-c', code], env=environment).returncode == 0


def test_table_is_complete_and_consistent():
    """Every SPEC 3.4 parameter is in the table once, with a type, units field and description."""
    names = [spec.name for spec in PARAMETERS]
    assert len(names) == len(set(names))
    for name in ('robot_description', 'urdf_path', 'tip_link', 'servo_system',
                 'cylinder_centre', 'W', 'Q1', 'Q2', 'S', 'reference_kind', 'target', 'delta',
                 'reference_duration_s', 'reference_params', 'gravity_bias', 'velocity_source',
                 'velocity_cutoff_hz', 'integral_start', 'integral_limit', 'adaptive_enabled',
                 'K1', 'K2', 'K3', 'k', 'gamma_alpha', 'gamma_beta', 'lambda1', 'lambda2',
                 'k3_cutoff', 'effort_limits', 'watchdog_timeout_s', 'lockstep',
                 'diagnostics_period_s'):
        assert name in SPECS
    for spec in PARAMETERS:
        assert spec.value_type in TYPES
        assert spec.description
        assert check_parameter(spec.name, spec.default) == spec.default
        fields = descriptor_fields(spec)
        if spec.value_type == 'double':
            assert fields['range'] is not None and fields['range'][0] <= spec.default
    assert SPECS['lockstep'].read_only and SPECS['robot_description'].read_only
    assert not SPECS['W'].read_only


def test_defaults_build_a_holding_joint_servo(model):
    """The defaults give a joint servo with zero gains that holds the first state's y."""
    config = config_from_parameters({}, model)
    assert config.system == 'joint'
    assert not np.any(config.gains.W) and config.gains.W.shape == (4, 4)
    assert config.reference.kind == 'step' and config.reference.target is None
    np.testing.assert_array_equal(config.reference.delta, np.zeros(4))
    assert config.adaptive is None and config.effort_limits is None
    assert config.velocity_cutoff_hz is None and config.integral.start == 'never'


def test_parameters_map_onto_the_servo_config(model):
    """Each parameter lands in its ServoConfig field: gains, reference, options, adaptive."""
    config = config_from_parameters({
        'servo_system': CARTESIAN, 'W': [30, 30, 30, 5.0], 'Q1': [1.0, 2.0, 3.0, 4.0],
        'Q2': [15.0, 20.0, 15.0, 5.0], 'S': [1.0, 1.0, 1.0, 0.0],
        'reference_kind': 'cubic', 'delta': [0.3, 0.3, 0.3, 0.0], 'apply_delta': True,
        'reference_duration_s': 2.0, 'velocity_source': 'difference',
        'velocity_cutoff_hz': 30.0, 'velocity_feedforward': False, 'integral_start': '1.5',
        'integral_limit': [1.0, 1.0, 1.0, 1.0], 'effort_limits': [50.0, 60.0, 70.0, 80.0],
        'adaptive_enabled': True, 'K1': [15, 15, 15, 4.0], 'K2': [20, 20, 20, 4.0],
        'K3': [-1.0, -1.0, -1.0, -1.0], 'gamma': [30.0, 30.0, 20.0, 1.0], 'alpha': 10.0,
        'beta': 10.0, 'k3_cutoff': True}, model)
    assert config.system == ['x', 'y', 'z', yaml.safe_load(THETA4)]
    np.testing.assert_array_equal(np.diag(config.gains.W), [30, 30, 30, 5])
    np.testing.assert_array_equal(np.diag(config.gains.Q1), [1, 2, 3, 4])
    np.testing.assert_array_equal(np.diag(config.gains.Q2), [15, 20, 15, 5])
    assert config.reference.kind == 'cubic'
    assert config.reference.parameters == {'duration_s': 2.0}
    np.testing.assert_array_equal(config.reference.delta, [0.3, 0.3, 0.3, 0.0])
    assert config.velocity_source == 'difference' and config.velocity_cutoff_hz == 30.0
    assert config.velocity_feedforward is False and config.integral.start == 1.5
    np.testing.assert_array_equal(config.effort_limits, [50, 60, 70, 80])
    np.testing.assert_array_equal(np.diag(config.adaptive.K3), [-1] * 4)
    np.testing.assert_array_equal(config.adaptive.gamma_alpha, [300, 300, 200, 10])
    np.testing.assert_array_equal(config.adaptive.lambda2, [125.0] * 4)
    assert config.adaptive.k3_cutoff


def test_full_matrix_gains_from_row_major_entries(model):
    """m*m entries of W are read as a row-major symmetric matrix, m entries as its diagonal."""
    matrix = [[2.0, 0.5, 0, 0], [0.5, 2.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]
    config = config_from_parameters({'W': np.ravel(matrix).tolist()}, model)
    np.testing.assert_array_equal(config.gains.W, matrix)
    assert section_from_parameters({'W': [1.0, 2.0]})['gains']['W'] == [1.0, 2.0]


def test_reference_params_and_component_name_angle_index(model):
    """reference_params carries kind-specific keys; angle_index may name a task component."""
    config = config_from_parameters({
        'servo_system': f'[r, phi, z, {THETA4}]', 'reference_kind': 'circle',
        'reference_params': '{angle_index: phi, period_s: 10.0}',
        'target': [0.2, 0.0, -0.5, 1.57], 'reference_duration_s': 3.0}, model)
    assert config.reference.parameters == {'angle_index': 1, 'period_s': 10.0}


def test_config_round_trips_through_parameters(model):
    """config_from_parameters(parameters_from_config(c)) reproduces c, adaptive included."""
    section = {'system': ['x', 'y', 'z', yaml.safe_load(THETA4)],
               'gains': {'W': [[2.0, 0.5, 0, 0], [0.5, 2.0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
                         'Q2': [1.0, 2.0, 3.0, 4.0]},
               'reference': {'kind': 'ramp', 'target': [0.1, 0.2, -1.0, 1.0], 'steps_n': 10,
                             'cycles_per_step': 2, 'period_s': 0.05},
               'velocity': {'source': 'difference', 'cutoff_hz': 20.0},
               'integral': {'start': 2.5, 'limit': [1.0, 1.0, 1.0, 1.0]},
               'adaptive': {'K1': 1.0, 'K3': -1.0, 'gamma_alpha': [0, 0, 1, 0],
                            'gamma_beta': [0, 0, 549, 2745], 'k3_cutoff': True},
               'effort_limits': [10.0, 20.0, 30.0, 40.0]}
    original = ServoConfig.from_dict(section, model)
    values = parameters_from_config(original)
    assert all(name in SPECS for name in values)
    again = config_from_parameters(values, model)
    assert again.system == original.system and again.reference.kind == 'ramp'
    assert again.reference.parameters == original.reference.parameters
    for left, right in ((again.gains.W, original.gains.W), (again.gains.Q2, original.gains.Q2),
                        (again.reference.target, original.reference.target),
                        (again.integral.limit, original.integral.limit),
                        (again.adaptive.K3, original.adaptive.K3),
                        (again.adaptive.gamma_beta, original.adaptive.gamma_beta),
                        (again.effort_limits, original.effort_limits)):
        np.testing.assert_array_equal(left, right)
    assert again.integral.start == 2.5 and again.velocity_cutoff_hz == 20.0


@pytest.mark.parametrize('values, parameter, words', [
    ({'W': [-1.0, 0.0, 0.0, 0.0]}, 'W', 'negative'),
    ({'W': [1.0, 2.0]}, 'W', 'expected 4'),
    ({'Q1': [1.0, 2.0, 3.0]}, 'Q1', 'expected 4'),
    ({'S': [float('nan')] * 4}, 'S', 'finite'),
    ({'W': 'stiff'}, 'W', 'list'),
    ({'servo_system': 'cartesain'}, 'servo_system', 'unknown component'),
    ({'servo_system': '[x, {name: a, weights: [1]}]'}, 'servo_system', 'expected a mapping'),
    ({'servo_system': '[x, y'}, 'servo_system', 'YAML'),
    ({'reference_kind': 'spiral'}, 'reference_kind', 'one of'),
    ({'reference_kind': 'cubic'}, 'reference_duration_s', '> 0'),
    ({'reference_kind': 'circle'}, 'reference_params', 'angle_index'),
    ({'reference_params': '{bogus: 1}'}, 'reference_params', 'bogus'),
    ({'reference_params': '{duration_s: 1}'}, 'reference_params', 'reference_duration_s'),
    ({'target': [0.0] * 4, 'delta': [0.0] * 4}, 'target', 'not both'),
    ({'target': [0.0] * 3}, 'target', 'expected 4'),
    ({'gravity_bias': 'target', 'servo_system': 'cartesian'}, 'gravity_bias', 'joint'),
    ({'velocity_source': 'guess'}, 'velocity_source', 'one of'),
    ({'velocity_cutoff_hz': -1.0}, 'velocity_cutoff_hz', '>= 0'),
    ({'integral_start': 'soon'}, 'integral_start', 'time in s'),
    ({'effort_limits': [1.0, -2.0, 3.0, 4.0]}, 'effort_limits', '>= 0'),
    ({'cylinder_centre': [0.0, 0.0]}, 'cylinder_centre', 'expected 3'),
    ({'gamma': [1.0] * 4, 'gamma_beta': [1.0] * 4}, 'gamma', 'either'),
    ({'lambda2': [0.0, 1.0, 1.0, 1.0]}, 'lambda2', '> 0'),
    ({'K1': [1.0, 2.0]}, 'K1', 'expected 4'),
    ({'watchdog_timeout_s': -0.1}, 'watchdog_timeout_s', '>= 0'),
    ({'diagnostics_period_s': 100.0}, 'diagnostics_period_s', '<= 10'),
    ({'lockstep': 1}, 'lockstep', 'true or false'),
    ({'no_such_gain': 1.0}, 'no_such_gain', 'unknown parameter'),
])
def test_rejections_name_the_parameter(model, values, parameter, words):
    """An invalid value or combination is rejected with field = the parameter, and a reason."""
    error = _rejected(values, model)
    assert error.field == parameter
    assert words in error.reason
    assert str(error).startswith(f'{parameter}: ')


def test_disabled_adaptive_section_is_still_validated(model):
    """Adaptive parameters are checked while adaptive_enabled is false (enabling cannot fail)."""
    assert _rejected({'adaptive_enabled': False, 'K2': [1.0]}, model).field == 'K2'


def test_coercion_of_values_a_caller_cannot_type():
    """Integers become doubles, an empty list of any type a double array, a number a string."""
    assert coerce_parameter('W', [30, 30, 30, 5]) == [30.0, 30.0, 30.0, 5.0]
    assert coerce_parameter('target', []) == []
    assert coerce_parameter('watchdog_timeout_s', 1) == 1.0
    assert coerce_parameter('integral_start', 1.6) == '1.6'
    with pytest.raises(ConfigTypeError):
        coerce_parameter('lockstep', 'yes')


def test_error_fields_map_back_to_parameters():
    """Error fields of ServoConfig (servo.gains.W, servo.reference.x ...) name the parameter."""
    assert parameter_for_field('servo.gains.Q2') == 'Q2'
    assert parameter_for_field('servo.reference.kind') == 'reference_kind'
    assert parameter_for_field('servo.reference.lead_rad') == 'reference_params'
    assert parameter_for_field('servo.velocity.cutoff_hz') == 'velocity_cutoff_hz'
    assert parameter_for_field('servo.adaptive.gamma_beta') == 'gamma_beta'
    assert parameter_for_field('servo_system.theta4.weights') == 'servo_system'
    assert parameter_for_field('crank_radius_m') == 'servo_system'


@pytest.mark.parametrize('file_name, system, gains', [
    ('jcs_si.yaml', ['theta1', 'theta2', 'theta3', 'theta4'],
     {'W': [0.0, 13.0, 12.5, 8.0], 'Q2': [0.0, 13.5, 8.5, 3.0]}),
    ('cacs_si.yaml', ['x', 'y', 'z', 'theta4'],
     {'W': [30.0, 30.0, 30.0, 5.0], 'Q2': [15.0, 20.0, 15.0, 5.0]}),
    ('cycs_si.yaml', ['r', 'phi', 'z', 'theta4'],
     {'W': [200.0, 5.0, 15.0, 3.0], 'Q2': [200.0, 5.0, 15.0, 3.0]}),
])
def test_shipped_params_files_are_the_thesis_set_ups(model, file_name, system, gains):
    """Each params YAML holds only table parameters and builds the Fig. 6-4/6-5/6-7 servo."""
    with open(os.path.join(PARAMS_DIR, file_name)) as stream:
        document = yaml.safe_load(stream)
    values = document['servo']['ros__parameters']
    assert set(values) <= set(SPECS)
    for name, value in values.items():  # rcl infers types from YAML: doubles must be doubles
        expected = SPECS[name].value_type
        if expected == 'double_array':
            assert all(isinstance(v, float) for v in value), name
        elif expected == 'double':
            assert isinstance(value, float), name
    config = config_from_parameters(values, model)
    from takegaki_control.law.servo import Servo
    assert list(Servo(model, config).names) == system
    assert not np.any(config.gains.Q1)
    for name, diagonal in gains.items():
        np.testing.assert_array_equal(np.diag(getattr(config.gains, name)), diagonal)


def test_cylindrical_set_up_starts_on_its_circle(model):
    """cycs_si.yaml: at theta(0) of Fig. 6-7 the hand is at r = 0.20 m, phi = pi, on target."""
    with open(os.path.join(PARAMS_DIR, 'cycs_si.yaml')) as stream:
        values = yaml.safe_load(stream)['servo']['ros__parameters']
    from takegaki_control.law.servo import Servo
    servo = Servo(model, config_from_parameters(values, model))
    _, record = servo.step(0.0, [0.0, -0.7, 2.2, 0.07], np.zeros(4))
    np.testing.assert_allclose(record.y[[0, 2, 3]], [0.2, -0.494513, 1.57], atol=1e-6)
    assert abs(record.y[1]) == pytest.approx(math.pi, abs=1e-6)
    np.testing.assert_allclose(record.error[[0, 2, 3]], 0.0, atol=1e-6)


def test_markdown_table_in_docs_is_current():
    """docs/servo_node.md holds the table markdown_table() generates (one row per parameter)."""
    table = markdown_table()
    assert table.count('\n') == len(PARAMETERS) + 2
    with open(os.path.join(ROOT, 'docs', 'servo_node.md')) as stream:
        assert table in stream.read()


def test_default_parameters_are_fresh_copies():
    """default_parameters() returns new lists, so callers cannot change the table."""
    values = default_parameters()
    values['W'].append(1.0)
    assert default_parameters()['W'] == []


def test_delta_needs_apply_delta_so_a_restart_never_repeats_the_move(model):
    """A non-zero delta is refused by default; with apply_delta it moves from the first y.

    By default a servo (re)started anywhere holds the y of its first state,
    so a second start at another pose does not move the arm again.
    """
    delta = [0.0, 0.3, 0.0, 0.0]
    with pytest.raises(ConfigError) as error:
        config_from_parameters({'W': [1.0] * 4, 'delta': delta}, model)
    assert error.value.field == 'delta' and 'apply_delta' in error.value.reason
    config = config_from_parameters({'W': [1.0] * 4, 'delta': delta, 'apply_delta': True},
                                    model)
    np.testing.assert_array_equal(config.reference.delta, delta)
    config_from_parameters({'W': [1.0] * 4, 'delta': [0.0] * 4}, model)  # zero: a hold
    default = config_from_parameters({'W': [1.0] * 4}, model)
    for start in (np.zeros(4), np.array([0.0, 0.3, 0.0, 0.0])):  # first start, restart
        _, record = Servo(model, default).step(0.0, start)
        np.testing.assert_array_equal(record.y_ref, start)


def test_scenario_parameters_keep_delta_and_reproduce_the_scenario_servo():
    """The ROS runner's servo parameters for fig6_5 opt into delta and give the same config."""
    from takegaki_control.runners.ros_parameters import servo_node_parameters
    from takegaki_control.runners.scenario import Scenario
    scenario = Scenario.from_file(os.path.join(ROOT, 'config', 'scenarios', 'fig6_5.yaml'))
    parameters = servo_node_parameters(scenario)
    assert parameters['apply_delta'] is True
    values = {name: value for name, value in parameters.items() if name in SPECS}
    again = config_from_parameters(values, scenario.model)
    assert parameters_from_config(again) == parameters_from_config(scenario.servo)
    np.testing.assert_array_equal(again.reference.delta, scenario.servo.reference.delta)


@pytest.mark.parametrize('values, field', [
    ({'W': [1e308, 0.0, 0.0, 0.0]}, 'W'), ({'K2': [-2e6, 0.0, 0.0, 0.0]}, 'K2'),
    ({'alpha': 1e7}, 'alpha'), ({'target': [0.0, 0.0, 0.0, 3e6]}, 'target')])
def test_parameters_beyond_the_plausibility_bounds_are_refused(model, values, field):
    """Gains above GAIN_MAX and unreachable targets are refused naming the parameter."""
    with pytest.raises(ConfigError) as error:
        config_from_parameters(dict(values, servo_system='joint'), model)
    assert error.value.field == field
