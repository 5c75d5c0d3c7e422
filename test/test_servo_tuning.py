"""Tests of takegaki_control.ros.servo_tuning: a parameter change validated once (ROS-free)."""

from conftest import SI_URDF
import numpy as np
import pytest
from takegaki_control import RobotModel
from takegaki_control.errors import ConfigError
from takegaki_control.law.servo import Servo
import takegaki_control.law.servo_config as servo_config
from takegaki_control.ros.parameter_table import ParameterTable
from takegaki_control.ros.servo_tuning import ServoTuning
from takegaki_control.task import TaskSpace

BASE = {'servo_system': 'cartesian', 'W': [30.0, 30.0, 30.0], 'Q1': [1.0] * 4,
        'target': [0.3, 0.0, 0.5]}


@pytest.fixture(scope='module')
def model():
    """The S.I model."""
    return RobotModel.from_urdf(SI_URDF)


@pytest.fixture
def spies(monkeypatch):
    """Counts of the validators a change can go through, by name."""
    counts = {}

    def spy(owner, name, key=None):
        original = getattr(owner, name)
        is_class = isinstance(owner, type) and isinstance(owner.__dict__.get(name), classmethod)

        def wrapper(*args, **kwargs):
            label = key(*args) if key else name
            counts[label] = counts.get(label, 0) + 1
            return original(*args, **kwargs)

        if is_class:
            monkeypatch.setattr(owner, name, classmethod(
                lambda cls, *args, **kwargs: wrapper(*args, **kwargs)))
        else:
            monkeypatch.setattr(owner, name, wrapper)

    spy(ParameterTable, 'check', key=lambda table, name, value: f'check({name})')
    spy(ParameterTable, 'checked')
    spy(servo_config, 'gain_matrix', key=lambda field, *rest: f'gain_matrix({field})')
    spy(servo_config.Gains, 'updated')
    spy(TaskSpace, 'from_spec')
    spy(servo_config.ServoConfig, 'from_dict', key=lambda *args: 'ServoConfig.from_dict')
    return counts


def test_a_w_change_is_validated_once_from_proposal_to_the_servo(model, spies):
    """One W change: its value checked once, one ServoConfig, no re-check as it applies.

    Before, a ``ros2 param set W`` was checked 3 times (4 for integers), all 38
    parameters twice, the task space built twice and W validated again by
    ``Gains.updated`` as the servo took it.
    """
    tuning = ServoTuning(BASE, model)
    servo = Servo(model, tuning.config)
    spies.clear()
    change = tuning.propose({'W': [40.0, 50.0, 60.0]})
    assert tuning.commit(['W']) is change
    change.apply_to(servo)
    assert spies.get('check(W)') == 1
    assert spies.get('ServoConfig.from_dict') == 1
    assert spies.get('gain_matrix(servo.gains.W)') == 1
    assert 'checked' not in spies and 'updated' not in spies
    assert spies.get('from_spec') == 1  # inside ServoConfig.from_dict
    assert sum(count for label, count in spies.items() if label.startswith('check(')) == 1
    np.testing.assert_array_equal(servo.gains.W, np.diag([40.0, 50.0, 60.0]))


def test_an_invalid_change_names_the_parameter_and_changes_nothing(model):
    """A negative-definite W and an unknown servo system are refused naming their parameter."""
    tuning = ServoTuning(BASE, model)
    with pytest.raises(ConfigError) as error:
        tuning.propose({'W': [1.0, -1.0, 1.0]})
    assert error.value.field == 'W'
    with pytest.raises(ConfigError) as error:
        tuning.propose({'servo_system': 'nonsense'})
    assert error.value.field == 'servo_system'
    assert tuning.commit(['servo_system']) is None
    assert tuning.values['W'] == BASE['W']


def test_only_the_proposed_change_commits(model):
    """commit() takes the last proposal only for the same names; else nothing changes."""
    tuning = ServoTuning(BASE, model)
    tuning.propose({'W': [5.0, 5.0, 5.0]})
    assert tuning.commit(['Q1']) is None
    assert tuning.values['W'] == BASE['W']
    assert tuning.commit(['W']) is None  # consumed by the mismatched commit


def test_a_new_servo_system_and_gains_of_its_size_validate_together(model):
    """servo_system joint with a 4-entry W is one valid change that rebuilds the servo."""
    tuning = ServoTuning(BASE, model)
    with pytest.raises(ConfigError):
        tuning.propose({'servo_system': 'joint'})  # the 3-entry W no longer fits
    change = tuning.propose({'servo_system': 'joint', 'W': [1.0] * 4, 'target': []})
    assert change.rebuilds and change.changes_law
    assert change.task_names == ('joint1', 'joint2', 'joint3', 'joint4')
    assert tuning.commit(['servo_system', 'W', 'target']) is change
    assert tuning.config.gains.W.shape == (4, 4)


def test_the_kinds_of_a_change_say_how_it_applies(model):
    """Gains apply in place, a node setting changes no law, an empty target rebuilds."""
    tuning = ServoTuning(BASE, model)
    gains = tuning.propose({'Q2': [1.0, 1.0, 1.0]})
    assert not gains.rebuilds and gains.changes_law and not gains.changes_node
    node = tuning.propose({'watchdog_timeout_s': 2.0})
    assert node.changes_node and not node.changes_law and node.config is tuning.config
    held = tuning.propose({'target': []})
    assert held.rebuilds
    with pytest.raises(ValueError):
        held.apply_to(Servo(model, tuning.config))
    same = tuning.propose({'W': list(BASE['W'])})
    assert same.changed == () and not same.changes_law
