"""Property-based tests (hypothesis, derandomized): no input crashes the servo or the loader.

Random JointState contents, stamps, targets and parameter sets go through
the node's ROS-free input path (``JointStateReader``) and the core servo;
random scenario mappings through ``Scenario.from_dict``. The properties:
only errors of our ``FieldError`` family are raised, and every torque is
finite and within the effort limits. The profile is derandomized (the same
examples on every run) with a modest number of examples, so the suite is
deterministic and quick; ``TAKEGAKI_HYPOTHESIS=explore`` selects a random
profile with 2000 examples per test, to search for new failures by hand.
"""

import copy
import os

from conftest import ROOT, SI_URDF
from hypothesis import given
from hypothesis import HealthCheck, settings, strategies as st
import numpy as np
import pytest
from takegaki_control import RobotModel
from takegaki_control.errors import FieldError
from takegaki_control.law.joint_state_input import JointStateReader
from takegaki_control.law.servo import Servo
from takegaki_control.law.servo_config import ServoConfig
from takegaki_control.ros.servo_parameters import config_from_parameters, PARAMETERS
from takegaki_control.runners.scenario import Scenario
import yaml

settings.register_profile(
    'takegaki', derandomize=True, max_examples=80, deadline=None, database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                           HealthCheck.function_scoped_fixture])
settings.register_profile(
    'explore', derandomize=False, max_examples=2000, deadline=None, database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                           HealthCheck.function_scoped_fixture])
PROFILE = settings.get_profile(os.environ.get('TAKEGAKI_HYPOTHESIS', 'takegaki'))
MODEL = RobotModel.from_urdf(SI_URDF)
JOINTS = list(MODEL.joint_names)
THETA4 = {'name': 'theta4', 'weights': {'joint2': 1, 'joint3': 1, 'joint4': 1}}
SYSTEMS = ['joint', 'cartesian', ['x', 'y', 'z', THETA4], 'cylindrical']
EXTREMES = [0.0, -0.0, 1e-300, 1.0, -1.0, 3.0, 1e3, 1e6, 1e9, 1e154, 1e300, 1e308, -1e308,
            float('inf'), float('-inf'), float('nan')]
NUMBERS = st.one_of(st.sampled_from(EXTREMES), st.floats(allow_nan=True, allow_infinity=True),
                    st.floats(-4.0, 4.0))
PLAUSIBLE = st.floats(-3.0, 3.0, allow_nan=False)


def _assert_safe(servo, torque, record):
    """Finite, within the limits, and a law torque that overflowed is reported as a fault."""
    assert torque.shape == (MODEL.dof,)
    assert np.isfinite(torque).all()
    assert np.all(np.abs(torque) <= servo.effort_limits)
    assert np.isfinite(record.torque_unclamped).all() or record.fault is not None


def _servo(system, gains, **extra):
    return Servo(MODEL, ServoConfig.from_dict(dict(system=system, gains=gains, **extra), MODEL),
                 clock_jump_s=0.5)


@st.composite
def joint_states(draw):
    """Draw the fields of a JointState: names (missing, doubled, extra), values, stamp."""
    names = draw(st.lists(st.sampled_from(JOINTS + ['bogus', 'joint1']), min_size=0,
                          max_size=6) | st.permutations(JOINTS).map(list))
    size = len(names)
    lengths = st.sampled_from([size, size, size, 0, max(size - 1, 0), size + 1])
    position = draw(st.lists(NUMBERS | PLAUSIBLE, min_size=0, max_size=7)
                    .filter(lambda v: True) | lengths.flatmap(
                        lambda n: st.lists(PLAUSIBLE | NUMBERS, min_size=n, max_size=n)))
    velocity = draw(lengths.flatmap(lambda n: st.lists(PLAUSIBLE | NUMBERS, min_size=n,
                                                       max_size=n)))
    stamp = draw(st.floats(-1e12, 1e12) | st.floats(0.0, 10.0) | st.sampled_from(EXTREMES))
    return names, position, velocity, stamp


@PROFILE
@given(st.lists(joint_states(), min_size=1, max_size=8), st.sampled_from(SYSTEMS))
def test_random_joint_states_give_safe_torques_or_field_errors(states, system):
    """Any JointState contents and stamps: a FieldError, or a finite torque within the limits."""
    servo = _servo(system, {'W': 1e3, 'Q1': 10.0, 'Q2': 1e3, 'S': 1e3},
                   integral={'start': 'always'})
    reader = JointStateReader(JOINTS)
    for names, position, velocity, stamp in states:
        try:
            q, q_dot = reader.read(names, position, velocity)
            torque, record = servo.step(stamp, q, q_dot)
        except FieldError:
            continue
        _assert_safe(servo, torque, record)
        assert np.array_equal(record.torque, torque)


@PROFILE
@given(st.lists(st.tuples(st.lists(NUMBERS, min_size=0, max_size=5), PLAUSIBLE),
                min_size=1, max_size=6), st.sampled_from(SYSTEMS))
def test_random_targets_give_safe_torques_or_field_errors(targets, system):
    """Any /servo/target (values, length): refused with a FieldError, or tracked safely."""
    servo = _servo(system, {'W': 1e6, 'Q2': 1e6})
    q = np.array([0.0, -0.3, 1.5, 0.4])
    t_s = 0.0
    for target, wiggle in targets:
        try:
            servo.set_target(target)
        except FieldError:
            pass
        t_s += 0.001
        torque, record = servo.step(t_s, q + 0.01 * wiggle, np.zeros(4))
        _assert_safe(servo, torque, record)


def _parameter_values(spec):
    """A strategy for one parameter's value: typed, wrongly typed, absurd."""
    if spec.value_type == 'bool':
        return st.booleans() | st.sampled_from([0, 'yes'])
    if spec.value_type == 'double':
        return NUMBERS | st.integers(-10, 10) | st.just('1.0')
    if spec.value_type == 'string':
        return st.sampled_from(['', 'joint', 'cartesian', 'cylindrical', '[x, y]', '{a: 1}',
                                'step', 'linear', 'circle', 'never', 'always', '1.6', '[',
                                'current', 'target', 'measured', 'difference', 'si_4dof.urdf',
                                '{angle_index: 1, period_s: 10.0}', '{duration_s: 1}'])
    return (st.lists(NUMBERS | PLAUSIBLE, min_size=0, max_size=16)
            | st.sampled_from([[], [1.0] * 4, [30.0, 30.0, 30.0, 5.0], [1.0] * 16, [1.0] * 3]))


WRITABLE = [spec for spec in PARAMETERS if spec.apply != 'startup' and spec.name not in (
    'watchdog_timeout_s', 'max_stamp_lead_s', 'diagnostics_period_s', 'clock_jump_s')]


@PROFILE
@given(st.data())
def test_random_parameter_sets_validate_or_give_safe_servos(data):
    """Any parameter set: config_from_parameters raises a FieldError, or its servo is safe."""
    chosen = data.draw(st.lists(st.sampled_from(WRITABLE), min_size=1, max_size=8,
                                unique_by=lambda spec: spec.name))
    values = {spec.name: data.draw(_parameter_values(spec), label=spec.name) for spec in chosen}
    try:
        config = config_from_parameters(values, MODEL)
        servo = Servo(MODEL, config, clock_jump_s=0.5)
    except FieldError:
        return
    states = data.draw(st.lists(st.tuples(st.lists(PLAUSIBLE, min_size=4, max_size=4),
                                          st.lists(PLAUSIBLE, min_size=4, max_size=4)),
                                min_size=1, max_size=5))
    for k, (q, q_dot) in enumerate(states):
        torque, record = servo.step(0.001 * k, q, q_dot)
        _assert_safe(servo, torque, record)


with open(os.path.join(ROOT, 'config', 'scenarios', 'fig6_11.yaml'), encoding='utf-8') as _f:
    BASE_SCENARIO = yaml.safe_load(_f)
SCENARIO_VALUES = st.one_of(
    NUMBERS, st.integers(-3, 3), st.none(), st.booleans(), st.text(max_size=5),
    st.sampled_from(['si_4dof.urdf', 'joint', 'step', 'cubic', 'absolute', 'hold', 'x']),
    st.lists(NUMBERS | PLAUSIBLE, max_size=5),
    st.dictionaries(st.text(max_size=3), NUMBERS, max_size=2))


def _paths(value, prefix=()):
    yield prefix
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _paths(item, prefix + (key,))
    elif isinstance(value, list):
        for index, item in enumerate(value):
            yield from _paths(item, prefix + (index,))


PATHS = [path for path in _paths(BASE_SCENARIO) if path]


@PROFILE
@given(st.lists(st.tuples(st.sampled_from(PATHS), st.sampled_from(['set', 'delete', 'add']),
                          SCENARIO_VALUES), min_size=1, max_size=4))
def test_random_scenario_mappings_load_or_give_field_errors(mutations):
    """Scenario.from_dict on a mutated fig6_11 mapping gives a Scenario or a FieldError only."""
    values = copy.deepcopy(BASE_SCENARIO)
    for path, action, value in mutations:
        parent = values
        try:
            for key in path[:-1]:
                parent = parent[key]
            if action == 'set':
                parent[path[-1]] = value
            elif action == 'delete':
                del parent[path[-1]]
            elif isinstance(parent, dict):
                parent[f'{path[-1]}_unknown'] = value
        except (KeyError, IndexError, TypeError):
            continue
    try:
        scenario = Scenario.from_dict(values)
    except FieldError:
        return
    assert scenario.cycles >= 1


@pytest.mark.parametrize('state', [
    ([0.1, 1e308, 0.2, 0.3], [0.0] * 4), ([0.1, 0.2, 0.2, 0.3], [0.0, 1e308, 0.0, 0.0])])
def test_the_issue_inputs_are_field_errors(state):
    """The probe's positions and velocities of 1e308 are refused (they published NaN)."""
    servo = _servo('cartesian', {'W': 30.0, 'Q2': 15.0})
    with pytest.raises(FieldError):
        servo.step(0.0, *state)
