"""Tests of takegaki_control.law.servo_loop: one servo cycle without ROS."""

from conftest import SI_URDF
import numpy as np
import pytest
from takegaki_control import RobotModel
from takegaki_control.law.servo import Servo
from takegaki_control.law.servo_loop import ServoLoop
from takegaki_control.ros.servo_parameters import config_from_parameters

JOINTS = ('joint1', 'joint2', 'joint3', 'joint4')
Q = [0.1, -0.3, 1.4, 0.4]
S = 1_000_000_000


@pytest.fixture(scope='module')
def model():
    """The S.I model."""
    return RobotModel.from_urdf(SI_URDF)


def _loop(model, max_stamp_lead_s=1.0, **values):
    values = dict({'W': [10.0] * 4, 'target': [0.1, 0.2, 0.3, 0.4]}, **values)
    servo = Servo(model, config_from_parameters(values, model))
    return ServoLoop(servo, JOINTS, watchdog_timeout_s=0.5, max_stamp_lead_s=max_stamp_lead_s)


def test_a_state_in_any_joint_order_steps_the_servo_and_is_counted(model):
    """The torque is Servo.step's for the state in model order; finish counts the cycle."""
    loop = _loop(model)
    reference = Servo(model, loop.servo.config)
    names, position = list(reversed(JOINTS)), list(reversed(Q))
    torque, record = loop.step(1.0, 1 * S, names, position, [], clock_ns=1 * S)
    expected, _ = reference.step(1.0, np.array(Q), None)
    np.testing.assert_allclose(torque, expected)
    assert loop.safe_command() is None  # no answered state yet
    assert loop.finish(record, 1 * S, clock_ns=1 * S + 2_000, compute_ns=500) is False
    assert loop.statistics.cycles == 1 and loop.statistics.latency_max_ns == 2_000
    assert loop.watchdog.last_stamp_ns == 1 * S
    np.testing.assert_allclose(loop.safe_command(), loop.servo.safe_torque(np.array(Q)))


def test_an_unusable_state_is_rejected_with_a_reason_and_counted(model):
    """A missing joint and a stamp far ahead of the clock: None, counted by field."""
    loop = _loop(model)
    assert loop.step(1.0, 1 * S, list(JOINTS[:3]), Q[:3], [], clock_ns=1 * S) is None
    assert 'missing joint' in loop.last_rejection
    assert loop.step(9.0, 9 * S, list(JOINTS), Q, [], clock_ns=1 * S) is None
    assert 'ahead of' in loop.last_rejection
    assert loop.statistics.rejected_by_field == {'joint_states.name': 1,
                                                 'joint_states.header.stamp': 1}
    assert _loop(model, max_stamp_lead_s=0.0).step(9.0, 9 * S, list(JOINTS), Q, [],
                                                   clock_ns=1 * S) is not None


def test_crank_readings_are_taken_by_component_crank_or_only_joint(model):
    """A crank servo system reads its component by name, else 'crank', else the only joint."""
    loop = _loop(model, servo_system='[crank]', W=[1.0], target=[0.5])
    assert loop.needs
    assert loop.crank_reading(['crank'], [0.25]) and loop.measured == {'crank': 0.25}
    assert loop.crank_reading(['other'], [0.5]) and loop.measured == {'crank': 0.5}
    assert not loop.crank_reading(['a', 'b'], [0.1, 0.2])
    assert not loop.crank_reading(['crank'], [float('nan')])
    assert loop.statistics.rejected == 2


def test_lockstep_steps_each_state_with_the_crank_reading_of_its_stamp(model):
    """Lock-step, a state before its crank reading (either order): stepped with crank(t_k).

    The in-process runner's sequence Servo.step(t_k, q_k, crank_k): the first state
    is not rejected for want of a reading, and no cycle uses crank(k-1) (issue 10).
    """
    values = {'servo_system': '[crank]', 'W': [1.0], 'target': [0.5]}
    loop = _loop(model, **values)
    loop = ServoLoop(loop.servo, JOINTS, watchdog_timeout_s=0.5, max_stamp_lead_s=1.0,
                     lockstep=True)
    reference = Servo(model, loop.servo.config)
    crank = [0.0, 0.1, 0.25, 0.4]
    for k, angle in enumerate(crank):
        stamp_ns = k * 50_000_000
        state = (k * 0.05, stamp_ns, list(JOINTS), Q, [])
        if k % 2 == 0:  # the old bridge order: the state first, held
            assert loop.hold(stamp_ns, state)
            assert loop.crank_reading(['crank'], [angle], stamp_ns)
            assert loop.released == state
        else:  # the reading first: the state steps at once
            assert loop.crank_reading(['crank'], [angle], stamp_ns)
            assert loop.released is None
            assert not loop.hold(stamp_ns, state)
        torque, record = loop.step(*state, clock_ns=stamp_ns)
        expected, _ = reference.step(k * 0.05, np.array(Q), None, {'crank': angle})
        np.testing.assert_allclose(torque, expected, rtol=0.0, atol=0.0)
        assert record.y[0] == angle
    assert loop.statistics.rejected == 0


def test_lockstep_never_steps_with_a_stale_crank_reading(model):
    """Lock-step: a state stepped without its stamp's reading is rejected, naming the stamp."""
    loop = _loop(model, servo_system='[crank]', W=[1.0], target=[0.5])
    loop = ServoLoop(loop.servo, JOINTS, 0.5, 1.0, lockstep=True)
    assert loop.crank_reading(['crank'], [0.1], 0)
    assert loop.step(0.05, 50_000_000, list(JOINTS), Q, [], clock_ns=0) is None
    assert 'no crank reading stamped 0.05 s' in loop.last_rejection
    assert loop.hold(100_000_000, 'state 2') and loop.hold(150_000_000, 'state 3')
    assert loop.statistics.rejected_by_field['crank/joint_states.header.stamp'] == 1


def test_realtime_steps_with_the_latest_crank_reading_and_counts_a_mismatch(model):
    """Real time: no hold; the latest reading is used and a stamp mismatch counted."""
    loop = _loop(model, servo_system='[crank]', W=[1.0], target=[0.5])
    assert loop.step(0.0, 0, list(JOINTS), Q, [], clock_ns=0) is None  # no reading yet
    assert 'no reading yet' in loop.last_rejection
    assert loop.crank_reading(['crank'], [0.1], 0)
    assert not loop.hold(50_000_000, 'state')
    _, record = loop.step(0.05, 50_000_000, list(JOINTS), Q, [], clock_ns=50_000_000)
    assert record.y[0] == 0.1 and loop.pairing.mismatches_total == 1
