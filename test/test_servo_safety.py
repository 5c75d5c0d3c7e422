"""Servo core safety: plausibility bounds, the safe torque, and the time base's recovery rules."""

from dataclasses import replace
import math

from conftest import SI_URDF
import numpy as np
import pytest
from takegaki_control import ConfigError, InputError, RobotModel
from takegaki_control.law.plausibility import GAIN_MAX, StateBounds, TargetBounds
from takegaki_control.law.servo import FAULT_TORQUE_NOT_FINITE, Servo
from takegaki_control.law.servo_config import ServoConfig
from takegaki_control.law.time_base import TimeBase

THETA4 = {'name': 'theta4', 'weights': {'joint2': 1, 'joint3': 1, 'joint4': 1}}
CARTESIAN = ['x', 'y', 'z', THETA4]
Q = np.array([0.1, -0.3, 1.4, 0.4])
LIMITED = """<robot name="limited"><link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>
    <limit lower="-1.0" upper="2.0" effort="5" velocity="2"/></joint>
  <link name="l1"><inertial><origin xyz="0 0 -0.2"/><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j2" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 -0.4"/><axis xyz="0 0 1"/>
    <limit lower="-0.2" upper="0.3" effort="50" velocity="0.5"/></joint>
  <link name="l2"><inertial><mass value="0.5"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
</robot>"""


@pytest.fixture(scope='module')
def model():
    """Return the S.I arm: continuous joints, velocity limit 10 rad/s, effort limit 200 N m."""
    return RobotModel.from_urdf(SI_URDF)


def _servo(model, clock_jump_s=None, **servo):
    return Servo(model, ServoConfig.from_dict(servo, model), clock_jump_s=clock_jump_s)


@pytest.mark.parametrize('q, q_dot, field, words', [
    ([0.1, 1e308, 0.2, 0.3], [0.0] * 4, 'position', 'joint2 = 1e+308'),
    ([0.1, 1e300, 0.2, 0.3], [0.0] * 4, 'position', 'far outside'),
    ([0.1, 0.2, 0.2, 0.3], [0.0, 1e308, 0.0, 0.0], 'velocity', '10 x the URDF'),
    ([0.1, 0.2, 0.2, 0.3], [0.0, 101.0, 0.0, 0.0], 'velocity', 'exceeds the plausible 100'),
])
def test_implausible_states_are_rejected_naming_the_bound(model, q, q_dot, field, words):
    """Positions and velocities far beyond the URDF's limits raise InputError with the bound."""
    servo = _servo(model, system='cartesian', gains={'W': 30.0, 'Q2': 1.0})
    with pytest.raises(InputError) as error:
        servo.step(0.0, q, q_dot)
    assert error.value.field == field and words in error.value.reason
    torque, _ = servo.step(0.0, Q, np.zeros(4))  # nothing was taken from the rejected state
    assert np.isfinite(torque).all()


def test_limited_joints_are_bounded_one_range_beyond_their_limits():
    """A revolute [-1, 2] rad accepts [-4, 5] rad; a prismatic [-0.2, 0.3] m [-0.7, 0.8] m."""
    bounds = StateBounds(RobotModel.from_urdf(LIMITED))
    np.testing.assert_allclose(bounds.position_low, [-4.0, -0.7])
    np.testing.assert_allclose(bounds.position_high, [5.0, 0.8])
    np.testing.assert_allclose(bounds.velocity_max, [20.0, 5.0])
    bounds.check_position([4.99, -0.69])
    with pytest.raises(InputError):
        bounds.check_position([5.01, 0.0])


def test_reach_bounds_the_hand_position_targets(model):
    """The S.I arm (0.6 + 0.5 + 0.3 m links) reaches 1.4 m; a 5 m target is refused."""
    assert model.reach_m == pytest.approx(1.4)
    with pytest.raises(ConfigError) as error:
        ServoConfig.from_dict({'system': CARTESIAN, 'gains': {'W': 30.0},
                               'reference': {'target': [5.0, 0.0, 0.0, 0.0]}}, model)
    assert error.value.field == 'servo.reference.target'
    assert 'outside what the arm can reach' in error.value.reason
    with pytest.raises(ConfigError) as error:
        ServoConfig.from_dict({'system': CARTESIAN,
                               'reference': {'target': [1.0, 1.0, 0.5, 0.0]}}, model)
    assert "beyond the arm's reach of 1.4 m" in error.value.reason
    servo = _servo(model, system=CARTESIAN, gains={'W': 30.0})
    for target in ([5.0, 0.0, 0.0, 0.0], [1e308, 0.0, 0.0, 0.0], [0.1, 0.1, 0.1, 4e6]):
        with pytest.raises(InputError) as error:
            servo.set_target(target)
        assert error.value.field == 'target'
    servo.set_target([0.3, 0.2, -0.6, 1.0])


def test_joint_targets_within_limits_and_delta_within_the_range():
    """On limited joints a target beyond a limit, or a delta wider than the range, is refused."""
    limited = RobotModel.from_urdf(LIMITED)
    bounds = TargetBounds(Servo(limited, ServoConfig.from_dict({'system': 'joint'},
                                                               limited)).task)
    assert bounds.problem(np.array([2.0, 0.3])) is None
    assert 'j1 = 2.1' in bounds.problem(np.array([2.1, 0.0]))
    with pytest.raises(ConfigError) as error:
        ServoConfig.from_dict({'system': 'joint', 'reference': {'delta': [0.0, 0.6]}}, limited)
    assert error.value.field == 'servo.reference.delta'


@pytest.mark.parametrize('gains, field', [
    ({'W': [1e308, 30, 30, 5]}, 'servo.gains.W'), ({'Q2': 2e6}, 'servo.gains.Q2'),
    ({'S': [0, 0, 0, 1.1e6]}, 'servo.gains.S')])
def test_gains_above_the_documented_bound_are_refused(model, gains, field):
    """Any gain entry above GAIN_MAX (1e6) is a ConfigError naming the gain and the bound."""
    with pytest.raises(ConfigError) as error:
        ServoConfig.from_dict({'system': CARTESIAN, 'gains': gains}, model)
    assert error.value.field == field and f'{GAIN_MAX:g}' in error.value.reason
    servo = _servo(model, system=CARTESIAN, gains={'W': 30.0})
    with pytest.raises(ConfigError):
        servo.update_gains({'W': [GAIN_MAX * 2] * 4})


def test_adaptive_rates_and_effort_limits_are_bounded(model):
    """Rates gamma*alpha over GAIN_MAX and effort limits above the URDF's are refused."""
    with pytest.raises(ConfigError) as error:
        ServoConfig.from_dict({'system': 'joint', 'adaptive': {
            'gamma': [1e4] * 4, 'alpha': 1e3}}, model)
    assert error.value.field == 'servo.adaptive.gamma'
    with pytest.raises(ConfigError) as error:
        ServoConfig.from_dict({'system': 'joint', 'effort_limits': [200, 201, 200, 200]}, model)
    assert error.value.field == 'servo.effort_limits' and 'URDF' in error.value.reason


@pytest.mark.filterwarnings('ignore:invalid value encountered')
def test_non_finite_law_torque_commands_the_safe_gravity_torque(model):
    """A law torque that is not finite gives g(x) within the limits, flagged; nothing integrates.

    (Gains are forced past validation: the bounds make this path unreachable otherwise.)
    """
    servo = _servo(model, system='joint', gains={'W': 1.0, 'S': 1.0},
                   integral={'start': 'always'}, reference={'target': [0.0, 0.5, 0.5, 0.5]})
    servo.step(0.0, Q, np.zeros(4))
    integral = servo.integral.value.copy()
    servo.gains = replace(servo.gains, W=np.full((4, 4), math.inf))
    torque, record = servo.step(0.01, Q, np.zeros(4))
    assert record.fault == FAULT_TORQUE_NOT_FINITE
    assert not np.isfinite(record.torque_unclamped).all()
    np.testing.assert_allclose(torque, model.gravity(Q), rtol=0.0, atol=1e-12)
    np.testing.assert_array_equal(servo.integral.value, integral)
    servo.gains = replace(servo.gains, W=np.eye(4))
    torque, record = servo.step(0.02, Q, np.zeros(4))
    assert record.fault is None and np.all(np.abs(torque) <= servo.effort_limits)


def test_a_stamp_from_the_future_is_an_outlier_not_a_blindfold(model):
    """After a state stamped +0.9 s, the next on-time state is taken (outlier), not stale."""
    servo = _servo(model, system='joint', gains={'W': 1.0})
    for t_s in (10.0, 10.001, 10.002):
        servo.step(t_s, Q, np.zeros(4))
    _, rogue = servo.step(10.902, Q, np.zeros(4))
    assert rogue.time_event == 'next'
    _, record = servo.step(10.003, Q, np.zeros(4))
    assert record.time_event == 'outlier'
    _, record = servo.step(10.004, Q, np.zeros(4))
    assert record.time_event == 'next'
    with pytest.raises(InputError) as error:  # a true reorder stays stale
        servo.step(10.0035, Q, np.zeros(4))
    assert error.value.field == 'stamp'


def test_a_restarted_clock_is_taken_at_its_second_state_and_holds(model):
    """Stamps restarting from 0 after 100 s: one rejected, then a fresh time base holding y."""
    servo = _servo(model, clock_jump_s=0.5, system='joint', gains={'W': 1.0, 'S': 1.0},
                   integral={'start': 'always'},
                   reference={'kind': 'linear', 'duration_s': 2.0,
                              'target': [0.0, 0.5, 0.5, 0.5]})
    for k in range(3):
        servo.step(100.0 + 0.01 * k, Q, np.zeros(4))
    with pytest.raises(InputError) as error:
        servo.step(0.0, Q + 0.1, np.zeros(4))
    assert error.value.field == 'stamp' and 'restarted clock' in error.value.reason
    integral = servo.integral.value.copy()
    _, record = servo.step(0.01, Q + 0.1, np.zeros(4))
    assert record.time_event == 'restart'
    np.testing.assert_allclose(record.y_ref, Q + 0.1)  # holds the y of the new first state
    np.testing.assert_array_equal(record.integral, integral)  # nothing integrated across
    _, record = servo.step(1.0, Q + 0.1, np.zeros(4))
    np.testing.assert_allclose(record.y_ref, Q + 0.1)


def test_without_a_clock_jump_stamps_must_increase(model):
    """clock_jump_s None (the core default): an earlier stamp is always stale."""
    servo = _servo(model, system='joint', gains={'W': 1.0})
    servo.step(100.0, Q)
    for t_s in (0.0, 0.01):
        with pytest.raises(InputError):
            servo.step(t_s, Q)


def test_a_gap_over_the_clock_jump_is_not_integrated(model):
    """A state 2 s after the previous (J = 0.5 s) is a gap: the integral does not grow."""
    servo = _servo(model, clock_jump_s=0.5, system='joint', gains={'W': 1.0, 'S': 1.0},
                   integral={'start': 'always'}, reference={'target': [0.0, 0.5, 0.5, 0.5]})
    servo.step(0.0, Q)
    _, before = servo.step(0.01, Q)
    _, record = servo.step(2.01, Q)
    assert record.time_event == 'gap'
    np.testing.assert_array_equal(record.integral, before.integral)
    _, record = servo.step(2.02, Q)
    assert not np.array_equal(record.integral, before.integral)


def test_missing_states_are_counted_from_the_stamp_steps():
    """With P learnt from two equal steps, a step of k P counts k - 1 missing states."""
    base = TimeBase(jump_s=0.5)
    missed = [base.advance(k * 1e-3).missed for k in (0, 1, 2, 3, 7, 8, 20)]
    assert base.period_s == pytest.approx(1e-3)
    assert missed == [0, 0, 0, 0, 3, 0, 11]
    assert base.advance(0.5205).missed == 499  # a rogue step, counted ...
    assert base.advance(0.021).missed == -499  # ... and undone when found an outlier
