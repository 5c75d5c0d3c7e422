"""The servo node's safety paths: faults counted and reported, stamps recovered, inputs refused.

Most tests call the node's callbacks directly (no message flows; its
publishers are wrapped to capture what it sends) on one private context,
domain 120; the flood test sends real states over DDS on domain 140.
"""

from dataclasses import replace
import math
import os
import time

from builtin_interfaces.msg import Time
from conftest import domain_range, SI_URDF
from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from takegaki_control import ConfigError, RobotModel
from takegaki_control.ros.node_runtime import RELIABLE_QOS
from takegaki_control.ros.servo_node import ServoNode

pytestmark = pytest.mark.ros

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
JOINTS = ['joint1', 'joint2', 'joint3', 'joint4']
Q_A = [0.1, -0.3, 1.4, 0.4]
BASE = {'lockstep': False, 'watchdog_timeout_s': 0.0, 'W': [10.0, 20.0, 30.0, 40.0],
        'Q2': [0.5, 0.5, 0.5, 0.5], 'target': [0.1, 0.2, 0.3, 0.4]}
DIRECT_DOMAIN_ID, FLOOD_DOMAIN_ID = domain_range(__file__)
WAIT_S = 10.0


@pytest.fixture(scope='module')
def context():
    """One private context for the direct-call tests (no messages flow in them)."""
    context = Context()
    rclpy.init(context=context, domain_id=DIRECT_DOMAIN_ID,
               signal_handler_options=SignalHandlerOptions.NO)
    yield context
    rclpy.shutdown(context=context)


@pytest.fixture(scope='module')
def model():
    """The S.I model."""
    return RobotModel.from_urdf(SI_URDF)


class Direct:
    """A ServoNode whose callbacks the test calls; its commands captured as (stamp_ns, effort)."""

    def __init__(self, context, parameters):
        self.node = ServoNode(context=context, start_parameter_services=False,
                              parameter_overrides=[Parameter(name, value=value)
                                                   for name, value in parameters.items()])
        self.commands = []
        self.node._command_publisher.publish = self._capture

    def _capture(self, message):
        if isinstance(message, bytes):  # the servo publishes its command pre-serialized
            message = deserialize_message(message, JointState)
        stamp = message.header.stamp
        self.commands.append((stamp.sec * 1_000_000_000 + stamp.nanosec,
                              np.array(message.effort)))

    def state(self, t_s, q=Q_A, q_dot=(0.0, 0.0, 0.0, 0.0), names=JOINTS):
        """Call the state callback with a JointState stamped ``t_s``; return what it answered."""
        message = JointState(name=list(names), position=[float(v) for v in q],
                             velocity=[float(v) for v in q_dot])
        message.header.stamp.sec, nanosec = divmod(int(round(t_s * 1e9)), 1_000_000_000)
        message.header.stamp.nanosec = nanosec
        count = len(self.commands)
        self.node._on_joint_state(serialize_message(message))  # as its raw subscription takes it
        return self.commands[count:]

    def values(self):
        """The diagnostics status values, plus ``level``."""
        status = self.node.diagnostic_status()
        values = {kv.key: kv.value for kv in status.values}
        values['level'] = status.level
        values['message'] = status.message
        return values


@pytest.fixture
def direct(context):
    """Factory of Direct nodes, destroyed after the test."""
    made = []

    def make(parameters=None):
        made.append(Direct(context, BASE if parameters is None else parameters))
        return made[-1]

    yield make
    for item in made:
        item.node.destroy_node()


@pytest.mark.filterwarnings('ignore:invalid value encountered')
def test_non_finite_torque_is_answered_with_the_safe_command_and_reported(direct, model):
    """A cycle whose law torque is not finite sends g(x), counted, diagnostics ERROR."""
    h = direct()
    h.state(1.0)
    servo = h.node.servo
    servo.gains = replace(servo.gains, W=np.full((4, 4), math.inf))  # past validation
    [(stamp_ns, effort)] = h.state(1.001)
    assert stamp_ns == 1_001_000_000
    np.testing.assert_allclose(effort, model.gravity(np.array(Q_A)), rtol=0.0, atol=1e-12)
    values = h.values()
    assert values['level'] == DiagnosticStatus.ERROR
    assert values['nonfinite_torque_cycles'] == '1'
    assert values['nonfinite_torque_cycles_total'] == '1'
    assert 'not finite' in values['message']


@pytest.mark.parametrize('q, q_dot, key', [
    ([0.1, 1e308, 0.2, 0.3], [0.0] * 4, 'rejected.position'),
    ([0.1, 0.2, 0.2, 0.3], [0.0, 1e308, 0.0, 0.0], 'rejected.velocity')])
def test_implausible_states_are_unanswered_and_counted_with_a_reason(direct, q, q_dot, key):
    """States of 1e308 (which published NaN) are rejected with the bound, never answered."""
    h = direct()
    assert h.state(1.0, q, q_dot) == []
    values = h.values()
    assert values[key] == '1' and 'plausible' in values['last_rejection']


def test_unreachable_target_topic_is_rejected_naming_the_reach(direct):
    """A /servo/target 5 m away (accepted before) is rejected; the old target stays."""
    h = direct(dict(BASE, servo_system='cartesian', W=[30.0] * 3, Q2=[1.0] * 3,
                    target=[0.3, 0.2, -0.6]))
    h.node._on_target(Float64MultiArray(data=[5.0, 0.0, 0.0]))
    h.node._on_target(Float64MultiArray(data=[1e308, 0.0, 0.0]))
    values = h.values()
    assert values['rejected.servo/target'] == '2' and 'reach' in values['last_rejection']
    h.state(1.0)
    np.testing.assert_allclose(h.node.servo.reference.target, [0.3, 0.2, -0.6])


def test_use_sim_time_is_refused_mid_run_like_the_read_only_parameters(direct):
    """Setting use_sim_time after start-up fails as read-only; the clock stays the system's."""
    h = direct()
    [result] = h.node.set_parameters([Parameter('use_sim_time', value=True)])
    [lockstep] = h.node.set_parameters([Parameter('lockstep', value=True)])
    assert not result.successful and 'read-only' in result.reason
    assert not lockstep.successful and 'read-only' in lockstep.reason
    assert h.node.get_parameter('use_sim_time').value is False
    assert not h.node.get_clock().ros_time_is_active


LOCKSTEP_SIM_TIME = dict(BASE, lockstep=True, use_sim_time=True)


def _lockstep(direct, parameters):
    """A lock-step Direct node that answers at once (its command writer counts as matched)."""
    h = direct(parameters)
    h.node._command_matched = lambda: True
    return h


@pytest.mark.parametrize('from_states', [True, False])
def test_clock_from_states_sets_the_node_clock_to_each_state_stamp(direct, from_states):
    """clock_from_states: no /clock reader, and each state's stamp becomes the node clock.

    Without it the same node reads /clock, and a state leaves its clock alone.
    """
    h = _lockstep(direct, dict(LOCKSTEP_SIM_TIME, clock_from_states=from_states))
    topics = [subscription.topic_name for subscription in h.node.subscriptions]
    assert ('/clock' in topics) is not from_states
    clock = h.node.get_clock()
    assert clock.ros_time_is_active
    for t_ns in (500_000_000, 501_000_000):  # within max_stamp_lead_s of a clock at 0
        [(stamp_ns, _)] = h.state(t_ns * 1e-9)
        assert stamp_ns == t_ns
        assert clock.now().nanoseconds == (t_ns if from_states else 0)


def test_clock_from_states_advances_on_rejected_states_so_the_watchdog_trips(direct, model):
    """Rejected states still set the clock: their age trips the watchdog to u = g(x_last)."""
    h = _lockstep(direct, dict(LOCKSTEP_SIM_TIME, clock_from_states=True,
                               watchdog_timeout_s=0.5))
    h.state(1.0)
    h.node._check_watchdog()
    assert h.node.watchdog_state() == 'ok'
    assert h.state(1.6, [0.1, 1e308, 0.2, 0.3]) == []  # implausible: rejected, unanswered
    assert h.node.get_clock().now().nanoseconds == 1_600_000_000
    h.node._check_watchdog()
    assert h.node.watchdog_state() == 'tripped'
    stamp_ns, effort = h.commands[-1]
    assert stamp_ns == 1_600_000_000  # the last valid stamp plus the clock's 0.6 s since
    np.testing.assert_allclose(effort, model.gravity(np.array(Q_A)), rtol=0.0, atol=1e-12)


@pytest.mark.parametrize('overrides', [{'lockstep': False}, {'use_sim_time': False}])
def test_clock_from_states_is_refused_without_lockstep_and_sim_time(context, overrides):
    """clock_from_states needs both: anything else is a start-up error naming it."""
    parameters = dict(LOCKSTEP_SIM_TIME, clock_from_states=True, **overrides)
    with pytest.raises(ConfigError) as error:
        ServoNode(node_name='servo_refused', context=context, start_parameter_services=False,
                  parameter_overrides=[Parameter(name, value=value)
                                       for name, value in parameters.items()])
    assert error.value.field == 'clock_from_states'
    assert 'lockstep:=true and use_sim_time:=true' in str(error.value)


def test_one_future_stamp_does_not_blind_the_servo(direct):
    """A state +0.9 s ahead (under max_stamp_lead_s) is an outlier: on-time ones answer."""
    h = direct()
    now_s = time.time()
    for k in range(3):
        assert h.state(now_s + 0.001 * k)
    assert h.state(now_s + 0.9)
    assert h.state(now_s + 0.003)  # was rejected as stale for 0.9 s
    assert h.state(now_s + 0.004)
    values = h.values()
    assert values['stamp_outliers_total'] == '1' and values['rejected_inputs_total'] == '0'


def test_a_restarted_bridge_clock_is_recovered_after_one_state(direct):
    """Stamps starting again from 0: one unanswered, then a new time base holding y."""
    h = direct()
    for k in range(3):
        assert h.state(100.0 + 0.001 * k)
    q_new = [0.2, -0.2, 1.2, 0.3]
    assert h.state(0.0, q_new) == []
    [(stamp_ns, _)] = h.state(0.001, q_new)
    assert stamp_ns == 1_000_000
    np.testing.assert_allclose(h.node.servo.reference.target,
                               h.node.servo.task.value(np.array(q_new)))
    assert h.state(0.002, q_new)
    values = h.values()
    assert values['clock_restarts_total'] == '1' and values['rejected.stamp'] == '1'


def test_states_missing_from_the_stamp_sequence_are_counted(direct):
    """Steps of k periods count k - 1 missing states (window and total), diagnostics WARN."""
    h = direct()
    for k in (0, 1, 2, 3, 10, 11, 30):
        assert h.state(5.0 + 0.001 * k)
    values = h.values()
    assert values['states_missed'] == values['states_missed_total'] == str(6 + 18)
    assert values['level'] == DiagnosticStatus.WARN and 'missing' in values['message']


def test_watchdog_age_restarts_when_the_node_clock_goes_back(direct):
    """A node clock earlier than the last valid state's (a restarted /clock) resets the age."""
    h = direct(dict(BASE, watchdog_timeout_s=0.5))
    h.state(1.0)
    h.node._last_valid_ns = h.node.get_clock().now().nanoseconds + 3_600_000_000_000
    h.node._check_watchdog()
    assert h.node._last_valid_ns <= h.node.get_clock().now().nanoseconds
    assert h.node.watchdog_state() == 'ok'


def test_states_dropped_under_a_lockstep_flood_are_counted():
    """A 10 000-state burst over reliable lock-step QoS: every state is answered or counted.

    rmw_fastrtps raises no message-lost event for these drops (checked), so
    they are counted from the stamp steps: answered + missing = the span.
    """
    context = Context()
    rclpy.init(context=context, domain_id=FLOOD_DOMAIN_ID,
               signal_handler_options=SignalHandlerOptions.NO)
    servo = ServoNode(context=context, parameter_overrides=[
        Parameter(name, value=value) for name, value in dict(BASE, lockstep=True).items()])
    node = rclpy.create_node('flood', context=context)
    answers = []
    subscription = node.create_subscription(JointState, 'joint_commands', answers.append,
                                            RELIABLE_QOS)
    publisher = node.create_publisher(JointState, 'joint_states', RELIABLE_QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(servo)
    executor.add_node(node)

    def spin_until(predicate, timeout_s=WAIT_S):
        deadline = time.monotonic() + timeout_s
        while not predicate() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        return predicate()

    def state(k):
        message = JointState(name=JOINTS, position=Q_A, velocity=[0.0] * 4)
        message.header.stamp.sec, message.header.stamp.nanosec = k // 1000, k % 1000 * 1000000
        publisher.publish(message)

    try:
        assert spin_until(lambda: publisher.get_subscription_count() > 0
                          and subscription.get_publisher_count() > 0), 'no discovery'
        for k in range(3):  # a running bridge: the period is known before the flood
            state(k)
            assert spin_until(lambda: len(answers) > k), 'no answer'
        total = 10_000
        for k in range(3, 3 + total):
            state(k)
        quiet = [time.monotonic(), len(answers)]

        def settled():
            if len(answers) != quiet[1]:
                quiet[:] = [time.monotonic(), len(answers)]
            return time.monotonic() - quiet[0] > 1.0

        assert spin_until(settled, timeout_s=60.0)
        stamps = [a.header.stamp.sec * 1000 + a.header.stamp.nanosec // 1000000 for a in answers]
        values = {kv.key: kv.value for kv in servo.diagnostic_status().values}
        missed = int(values['states_missed_total'])
        assert stamps == sorted(stamps) and stamps[0] == 0
        assert missed + len(stamps) == stamps[-1] + 1
        print(f'flood: {len(stamps) - 3} of {total} answered, {missed} counted missing')
    finally:
        executor.shutdown(timeout_sec=0.0)
        servo.destroy_node()
        node.destroy_node()
        rclpy.shutdown(context=context)


def test_a_w_set_through_the_node_is_validated_once(direct, monkeypatch):
    """``ros2 param set W`` with integers: W checked once, one ServoConfig, nothing re-checked.

    Before, the same set went through check_parameter 4 times (pre-set coercion,
    on-set, then checked_parameters over all 38 parameters twice), built the task
    space twice and validated W again in Gains.updated.
    """
    import takegaki_control.law.servo_config as servo_config
    from takegaki_control.ros.parameter_table import ParameterTable

    h = direct()
    h.state(1.0)
    counts = {}

    def count(label, original):
        def wrapper(*args, **kwargs):
            counts[label(*args)] = counts.get(label(*args), 0) + 1
            return original(*args, **kwargs)
        return wrapper

    monkeypatch.setattr(ParameterTable, 'check', count(
        lambda table, name, value: f'check({name})', ParameterTable.check))
    monkeypatch.setattr(ParameterTable, 'checked', count(
        lambda *args: 'checked', ParameterTable.checked))
    monkeypatch.setattr(servo_config.Gains, 'updated', count(
        lambda *args: 'Gains.updated', servo_config.Gains.updated))
    from_dict = servo_config.ServoConfig.from_dict
    monkeypatch.setattr(servo_config.ServoConfig, 'from_dict', classmethod(
        lambda cls, *args, **kwargs: count(lambda *a: 'ServoConfig.from_dict', from_dict)(
            *args, **kwargs)))
    [result] = h.node.set_parameters([Parameter('W', value=[40, 40, 40, 40])])
    assert result.successful, result.reason
    assert counts == {'check(W)': 1, 'ServoConfig.from_dict': 1}
    np.testing.assert_array_equal(h.node.servo.gains.W, np.diag([40.0] * 4))


def test_adaptive_gains_are_published_with_the_stamp_of_the_state(direct):
    """With adaptation and a reader, /servo/adaptive_gains carries the (raw) state's stamp.

    The stamp stays a builtin_interfaces/Time (rclpy checks no field types by default).
    """
    h = direct(dict(BASE, servo_system='cartesian', W=[30.0] * 3, Q2=[1.0] * 3,
                    target=[0.3, 0.2, -0.6], adaptive_enabled=True, K1=[15.0, 15.0, 15.0],
                    K2=[20.0, 20.0, 20.0], K3=[-1.0, -1.0, -1.0], gamma=[30.0, 30.0, 20.0, 1.0],
                    alpha=10.0, beta=10.0))
    published = []
    publisher = h.node._adaptive_publisher
    publisher.get_subscription_count = lambda: 1
    publisher.publish = published.append
    h.state(2.5)
    [message] = published
    assert isinstance(message.header.stamp, Time)
    assert (message.header.stamp.sec, message.header.stamp.nanosec) == (2, 500_000_000)
    assert len(message.name) == len(message.position) == 3 * 9 + 3
