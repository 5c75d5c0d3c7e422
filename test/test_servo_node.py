"""The servo node over real DDS (loopback, a private ROS_DOMAIN_ID per test).

In-process tests spin the node and a test node in one SingleThreadedExecutor
with reliable (lock-step) QoS, so no message is dropped and every wait is
for an event, bounded by a timeout; the executable tests run it as a
subprocess. Expected torques come from a core Servo stepped on the same input.
"""

import math
import os
import selectors
import signal
import subprocess
import sys
import time

from conftest import domain_range, ROOT, SI_URDF
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMessage
from rcl_interfaces.msg import ParameterValue
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.serialization import serialize_message
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from takegaki_control import ConfigError, RobotModel
from takegaki_control.law.servo import Servo
from takegaki_control.ros.node_runtime import RELIABLE_QOS
from takegaki_control.ros.servo_node import ServoNode
from takegaki_control.ros.servo_parameters import config_from_parameters
import yaml

pytestmark = pytest.mark.ros

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
PARAMS_DIR = os.path.join(ROOT, 'config', 'params')
JOINTS = ['joint1', 'joint2', 'joint3', 'joint4']
THETA4 = '{name: theta4, weights: {joint2: 1.0, joint3: 1.0, joint4: 1.0}}'
CARTESIAN = f'[x, y, z, {THETA4}]'
WAIT_S = 10.0
#: This file's ROS_DOMAIN_IDs (conftest.TEST_DOMAINS): the in-process tests take the
#: first 15 in order, the subprocess tests the next two, the message-budget tests the rest.
DOMAINS = domain_range(__file__)
HARNESS_DOMAIN_IDS = iter(list(DOMAINS[:15]) + list(DOMAINS[17:]))
BASE = {'lockstep': True, 'watchdog_timeout_s': 0.0, 'diagnostics_period_s': 0.1,
        'W': [10.0, 20.0, 30.0, 40.0], 'Q1': [1.0, 2.0, 3.0, 4.0], 'Q2': [0.5, 0.5, 0.5, 0.5],
        'target': [0.1, 0.2, 0.3, 0.4]}
Q_A = np.array([0.1, -0.3, 1.4, 0.4])
Q_DOT_A = np.array([0.2, 0.5, -0.4, 0.3])


def _file_parameters(name):
    with open(os.path.join(PARAMS_DIR, name)) as stream:
        return yaml.safe_load(stream)['servo']['ros__parameters']


class Harness:
    """A ServoNode and a test node on a private domain, spun by one executor.

    Args:
        parameters: Overrides of the servo node's parameters.
        args: rclpy command-line arguments (e.g. ``--params-file``).
    """

    def __init__(self, parameters, args=None, listen=True):
        self.domain_id = next(HARNESS_DOMAIN_IDS, None)
        assert self.domain_id is not None, 'more harnesses than domains for them'
        self.context = Context()
        rclpy.init(args=args, context=self.context, domain_id=self.domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.values = dict(parameters)
        self.servo_node = ServoNode(context=self.context, parameter_overrides=[
            Parameter(name, value=value) for name, value in parameters.items()])
        self.node = rclpy.create_node('servo_test', context=self.context)
        self.commands, self.efforts, self.tasks, self.references, self.diagnostics = (
            [], [], [], [], [])
        subscriptions = [
            self.node.create_subscription(JointState, 'joint_commands', self.commands.append,
                                          RELIABLE_QOS),
            self.node.create_subscription(DiagnosticArray, 'diagnostics',
                                          self.diagnostics.append, 10),
        ]
        if listen:  # else only the commands and diagnostics are read
            subscriptions += [
                self.node.create_subscription(Float64MultiArray, 'effort_controller/commands',
                                              self.efforts.append, RELIABLE_QOS),
                self.node.create_subscription(JointState, 'servo/task_state',
                                              self.tasks.append, RELIABLE_QOS),
                self.node.create_subscription(JointState, 'servo/reference',
                                              self.references.append, RELIABLE_QOS),
            ]
        self.state_publisher = self.node.create_publisher(JointState, 'joint_states',
                                                          RELIABLE_QOS)
        self.target_publisher = self.node.create_publisher(Float64MultiArray, 'servo/target', 10)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.servo_node)
        self.executor.add_node(self.node)
        self.client = AsyncParameterClient(self.node, 'servo')
        assert self.spin_until(lambda: (
            all(s.get_publisher_count() > 0 for s in subscriptions)
            and self.state_publisher.get_subscription_count() > 0
            and self.target_publisher.get_subscription_count() > 0)), 'no discovery'
        assert self.client.wait_for_services(timeout_sec=WAIT_S)

    def spin_until(self, predicate, timeout_s=WAIT_S):
        """Spin until ``predicate()`` holds or ``timeout_s`` passes; return whether it held."""
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def publish_state(self, t_s, q=Q_A, q_dot=Q_DOT_A, names=JOINTS):
        """Publish a JointState with ``names``; q and q_dot are given in ``names`` order."""
        message = JointState()
        message.header.stamp.sec = int(t_s)
        message.header.stamp.nanosec = int(round((t_s - int(t_s)) * 1e9))
        message.name = list(names)
        message.position = [float(v) for v in q]
        message.velocity = [float(v) for v in q_dot]
        self.state_publisher.publish(message)
        return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9

    def step(self, t_s, q=Q_A, q_dot=Q_DOT_A, names=JOINTS):
        """Publish a state and wait for the command answering it; return (stamp_s, command)."""
        first = [len(self.efforts), len(self.tasks), len(self.references)]
        first_command = len(self.commands)
        stamp_s = self.publish_state(t_s, q, q_dot, names)
        stamp = (int(t_s), int(round((t_s - int(t_s)) * 1e9)))

        def answers():
            return [c for c in self.commands[first_command:]
                    if (c.header.stamp.sec, c.header.stamp.nanosec) == stamp]

        outputs = (self.efforts, self.tasks, self.references)
        assert self.spin_until(lambda: answers() and all(
            len(received) > count for received, count in zip(outputs, first))), 'no command'
        return stamp_s, answers()[0]

    def answer(self, t_s, q=Q_A):
        """Publish a state and wait for its command only; return the stamp (sec, nanosec)."""
        first = len(self.commands)
        self.publish_state(t_s, q)
        stamp = (int(t_s), int(round((t_s - int(t_s)) * 1e9)))
        assert self.spin_until(lambda: any(
            (c.header.stamp.sec, c.header.stamp.nanosec) == stamp
            for c in self.commands[first:])), 'no command'
        return stamp

    def wait_future(self, future):
        """Spin until ``future`` is done and return its result."""
        assert self.spin_until(future.done), 'no parameter service response'
        return future.result()

    def latest_diagnostics(self, predicate):
        """Wait for a diagnostics status whose values satisfy ``predicate``; return them."""
        found = []

        def match():
            for message in self.diagnostics:
                for status in message.status:
                    values = {kv.key: kv.value for kv in status.values}
                    values['level'] = status.level
                    values['status_name'] = status.name
                    if predicate(values):
                        found.append(values)
                        return True
            return False

        assert self.spin_until(match), 'no matching diagnostics'
        return found[0]

    def close(self):
        """Destroy the nodes and shut the private context down."""
        self.executor.shutdown(timeout_sec=0.0)
        self.servo_node.destroy_node()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture(scope='module')
def model():
    """The S.I model."""
    return RobotModel.from_urdf(SI_URDF)


@pytest.fixture
def harness():
    """Factory of Harness objects, closed after the test."""
    made = []

    def make(parameters=None, args=None, listen=True):
        made.append(Harness(BASE if parameters is None else parameters, args, listen))
        return made[-1]

    yield make
    for item in made:
        item.close()


def _servo(model, values):
    return Servo(model, config_from_parameters(values, model))


def test_command_equals_servo_step_with_stamp_echoed(harness, model):
    """A JointState in gives effort out equal to Servo.step on it; stamp echoed; URDF order."""
    values = dict(_file_parameters('cacs_si.yaml'), lockstep=True, watchdog_timeout_s=0.0,
                  Q1=[0.5, 0.5, 0.5, 0.5])
    h = harness(values)
    expected = _servo(model, values)
    for t_s, q, q_dot in ((1.25, Q_A, Q_DOT_A), (1.26, Q_A + 0.01, Q_DOT_A * 0.9)):
        stamp_s, command = h.step(t_s, q, q_dot)
        torque, record = expected.step(stamp_s, q, q_dot)
        assert command.header.stamp.sec == 1
        assert command.header.stamp.nanosec == int(round((t_s - 1) * 1e9))
        assert list(command.name) == JOINTS
        np.testing.assert_allclose(command.effort, torque, rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(h.efforts[-1].data, torque, rtol=0.0, atol=1e-12)
        task, reference = h.tasks[-1], h.references[-1]
        assert list(task.name) == ['x', 'y', 'z', 'theta4'] == list(reference.name)
        np.testing.assert_allclose(task.position, record.y, atol=1e-12)
        np.testing.assert_allclose(task.velocity, record.y_dot, atol=1e-12)
        np.testing.assert_allclose(reference.position, record.y_ref, atol=1e-12)
        np.testing.assert_allclose(reference.velocity, record.y_ref_dot, atol=1e-12)
        np.testing.assert_allclose(reference.effort, record.y_ref_ddot, atol=1e-12)
        assert task.header.stamp == command.header.stamp == reference.header.stamp
    assert np.any(np.abs(torque) > 1.0)


def test_shuffled_joint_order_and_extra_joints_map_by_name(harness, model):
    """States in any name order, with extra joints, map onto the URDF order every message."""
    h = harness()
    expected = _servo(model, BASE)
    orders = [[3, 1, 0, 2], [0, 1, 2, 3], [2, 0, 3, 1]]
    for cycle, order in enumerate(orders):
        q, q_dot = Q_A + 0.01 * cycle, Q_DOT_A
        names = [JOINTS[i] for i in order] + ['gripper']
        stamp_s, command = h.step(2.0 + 0.01 * cycle, np.append(q[order], 9.9),
                                  np.append(q_dot[order], -9.9), names)
        torque, _ = expected.step(stamp_s, q, q_dot)
        np.testing.assert_allclose(command.effort, torque, rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(h.efforts[-1].data, torque, rtol=0.0, atol=1e-12)


def test_bad_inputs_are_rejected_counted_and_unanswered(harness):
    """NaN, missing or doubled joint, bad lengths, stale/reordered stamps: unanswered, counted.

    So are bytes that are no JointState, published raw: a message cut inside its
    velocities and one with a big-endian header (rejected, not a crash of the node).
    """
    h = harness()
    h.step(5.0)
    data = serialize_message(JointState(name=JOINTS, position=list(Q_A),
                                        velocity=list(Q_DOT_A)))
    h.state_publisher.publish(data[:len(data) - 24])  # the effort count and velocity cut
    h.state_publisher.publish(b'\x00\x00' + data[2:])
    bad = [(5.1, np.array([0.1, math.nan, 0.2, 0.3]), Q_DOT_A, JOINTS),
           (5.2, Q_A[:3], Q_DOT_A[:3], JOINTS[:3]),
           (5.25, np.append(Q_A, 0.0), np.append(Q_DOT_A, 0.0), list(JOINTS) + [JOINTS[0]]),
           (5.3, Q_A, Q_DOT_A[:2], JOINTS),
           (5.0, Q_A, Q_DOT_A, JOINTS),
           (4.9, Q_A, Q_DOT_A, JOINTS)]
    for t_s, q, q_dot, names in bad:
        message = JointState()
        message.header.stamp.sec = int(t_s)
        message.header.stamp.nanosec = int(round((t_s - int(t_s)) * 1e9))
        message.name, message.position, message.velocity = list(names), list(q), list(q_dot)
        h.state_publisher.publish(message)
    _, command = h.step(6.0)  # reliable and in order: the bad ones were handled before it
    assert [c.header.stamp.sec for c in h.commands] == [5, 6]
    assert command.header.stamp.nanosec == 0
    values = h.latest_diagnostics(lambda v: v.get('rejected_inputs_total') == '8')
    assert values['status_name'] == 'servo: control loop'   # '<node name>: <task>'
    assert values['rejected.joint_states'] == '2'  # not a JointState's bytes
    assert values['rejected.position'] == '1'
    assert values['rejected.joint_states.name'] == '2'  # a missing joint, a joint twice
    assert values['rejected.joint_states.velocity'] == '1'
    assert values['rejected.stamp'] == '2'
    assert 'stamp' in values['last_rejection']


def test_future_stamp_and_malformed_parameter_neither_lock_out_nor_stop_the_servo(harness):
    """A state 100 s in the future is rejected; a parameter of unknown type is refused.

    Later states are still answered, and the node keeps serving after the
    malformed request (its reason names the value's type).
    """
    h = harness()
    h.step(5.0)
    h.publish_state(time.time() + 100.0)
    client = h.node.create_client(SetParameters, '/servo/set_parameters')
    assert client.wait_for_service(timeout_sec=WAIT_S)
    malformed = ParameterMessage(name='W', value=ParameterValue(type=77))
    result = h.wait_future(client.call_async(SetParameters.Request(parameters=[malformed])))
    assert not result.results[0].successful and '77' in result.results[0].reason
    _, command = h.step(6.0)
    assert [c.header.stamp.sec for c in h.commands] == [5, 6]
    values = h.latest_diagnostics(
        lambda v: v.get('rejected.joint_states.header.stamp') == '1')
    assert 'ahead of this node' in values['last_rejection']


def _first_step(h, expected):
    """Step the node and the expected servo with the state at t = 1 s, q = Q_A."""
    stamp_s, _ = h.step(1.0)
    expected.step(stamp_s, Q_A, Q_DOT_A)


def _assert_next_command(h, expected, t_s):
    """The node's command for the state at ``t_s``, q = Q_A + 0.02 is the expected servo's."""
    stamp_s, command = h.step(t_s, Q_A + 0.02)
    np.testing.assert_allclose(command.effort, expected.step(stamp_s, Q_A + 0.02, Q_DOT_A)[0],
                               rtol=0.0, atol=1e-12)


def test_parameter_client_gain_set_takes_effect_at_the_next_state(harness, model):
    """AsyncParameterClient.set_parameters of W applies from the next state on (as doubles)."""
    h = harness()
    expected = _servo(model, BASE)
    stamp_s, command = h.step(1.0)
    np.testing.assert_allclose(command.effort, expected.step(stamp_s, Q_A, Q_DOT_A)[0],
                               atol=1e-12)
    new_w = [30.0, 30.0, 30.0, 5.0]
    # Integers, as `ros2 param set /servo W "[30, 30, 30, 5]"` sends them, are taken as doubles.
    response = h.wait_future(h.client.set_parameters([Parameter('W', value=[30, 30, 30, 5])]))
    assert response.results[0].successful
    expected.update_gains({'W': new_w})
    _assert_next_command(h, expected, 1.01)
    assert list(h.servo_node.get_parameter('W').value) == new_w
    marker = h.latest_diagnostics(lambda v: v.get('changed') == 'W')
    assert marker['status_name'] == 'servo: parameters'


@pytest.mark.parametrize('bad_w, words', [([-1.0, 0.0, 0.0, 0.0], 'negative'),
                                          ([1.0, 2.0], 'expected 4')])
def test_invalid_set_is_rejected_naming_the_parameter(harness, model, bad_w, words):
    """A negative or wrong-length W is rejected with a reason naming W; old gains keep running."""
    h = harness()
    expected = _servo(model, BASE)
    _first_step(h, expected)
    response = h.wait_future(h.client.set_parameters([Parameter('W', value=bad_w)]))
    result = response.results[0]
    assert not result.successful
    assert result.reason.startswith('W: ') and words in result.reason
    assert list(h.servo_node.get_parameter('W').value) == BASE['W']
    _assert_next_command(h, expected, 1.01)


def test_atomic_set_of_w_and_q2(harness, model):
    """set_parameters_atomically applies W and Q2 together; with one invalid, neither applies."""
    h = harness()
    expected = _servo(model, BASE)
    _first_step(h, expected)
    bad = h.wait_future(h.client.set_parameters_atomically([
        Parameter('W', value=[1.0, 1.0, 1.0, 1.0]), Parameter('Q2', value=[1.0, -1.0, 1.0, 1.0])]))
    assert not bad.result.successful and bad.result.reason.startswith('Q2: ')
    assert list(h.servo_node.get_parameter('W').value) == BASE['W']
    gains = {'W': [40.0, 40.0, 40.0, 5.0], 'Q2': [20.0, 25.0, 20.0, 5.0]}
    good = h.wait_future(h.client.set_parameters_atomically(
        [Parameter(name, value=value) for name, value in gains.items()]))
    assert good.result.successful
    expected.update_gains(gains)
    _assert_next_command(h, expected, 1.01)


def test_target_topic_switches_the_target(harness, model):
    """/servo/target restarts the reference towards the new target (step: y_ref = target)."""
    h = harness()
    expected = _servo(model, BASE)
    _first_step(h, expected)
    new_target = [0.5, -0.2, 0.1, 0.0]
    h.target_publisher.publish(Float64MultiArray(data=new_target))
    h.target_publisher.publish(Float64MultiArray(data=[1.0, 2.0]))  # wrong length: rejected
    switched = False
    last_old_stamp_s = 1.0
    for cycle in range(1, 200):
        stamp_s, command = h.step(1.0 + 0.01 * cycle)
        if np.allclose(h.references[-1].position, new_target, rtol=0.0, atol=1e-15):
            expected.set_target(new_target)
            switched = True
        else:
            last_old_stamp_s = stamp_s
        torque, record = expected.step(stamp_s, Q_A, Q_DOT_A)
        np.testing.assert_allclose(command.effort, torque, rtol=0.0, atol=1e-12)
        if switched:
            break
    assert switched
    np.testing.assert_array_equal(record.y_ref, new_target)
    h.latest_diagnostics(lambda v: v.get('rejected.servo/target') == '1')
    # For bag replay: the target taken, exactly, and the last stamp before it acts.
    status = h.latest_diagnostics(lambda v: v['status_name'] == 'servo: target')
    assert [float(v) for v in status['target'].split()] == new_target
    assert int(status['applies_after_stamp_ns']) == round(last_old_stamp_s * 1e9)


def test_switching_servo_system_at_run_time(harness, model):
    """servo_system set live rebuilds the servo; its reference starts from the current y."""
    h = harness()
    h.step(1.0)
    response = h.wait_future(h.client.set_parameters([Parameter('servo_system',
                                                                value=CARTESIAN)]))
    assert response.results[0].successful
    stamp_s, command = h.step(1.01, Q_A + 0.02)
    fresh = _servo(model, dict(BASE, servo_system=CARTESIAN))
    torque, record = fresh.step(stamp_s, Q_A + 0.02, Q_DOT_A)
    assert list(h.tasks[-1].name) == ['x', 'y', 'z', 'theta4']
    np.testing.assert_allclose(command.effort, torque, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(h.references[-1].position, BASE['target'], atol=1e-15)


def test_set_parameters_validates_the_combination(harness, model):
    """One set_parameters call may change the system's size and W with it: both apply.

    A read-only parameter in the same request fails alone, as in ``ros2 param load``.
    """
    h = harness()
    h.step(1.0)
    alone = h.wait_future(h.client.set_parameters([Parameter('servo_system',
                                                             value='cartesian')]))
    assert not alone.results[0].successful and alone.results[0].reason.startswith('W: ')
    change = {'servo_system': 'cartesian', 'W': [30.0, 30.0, 30.0], 'Q2': [],
              'target': []}
    request = [Parameter(name, Parameter.Type.STRING if name == 'servo_system'
                         else Parameter.Type.DOUBLE_ARRAY, value)
               for name, value in change.items()]
    request.insert(1, Parameter('lockstep', value=True))  # read-only, as in a loaded file
    response = h.wait_future(h.client.set_parameters(request))
    assert [result.successful for result in response.results] == [True, False, True, True, True]
    assert 'read-only' in response.results[1].reason
    stamp_s, command = h.step(1.01, Q_A + 0.02)
    torque, record = _servo(model, dict(BASE, **change)).step(stamp_s, Q_A + 0.02, Q_DOT_A)
    assert list(h.tasks[-1].name) == ['x', 'y', 'z']
    np.testing.assert_allclose(command.effort, torque, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(h.references[-1].position, record.y, atol=1e-15)


def test_parameters_are_described_with_units_and_ranges(harness):
    """describe_parameters gives each scalar double a FloatingPointRange; types are declared."""
    h = harness()
    names = ['watchdog_timeout_s', 'W', 'lockstep']
    response = h.wait_future(h.client.describe_parameters(names))
    watchdog, gains, lockstep = response.descriptors
    assert watchdog.floating_point_range[0].from_value == 0.0 and '[s]' in watchdog.description
    assert gains.type == Parameter.Type.DOUBLE_ARRAY.value and 'stiffness' in gains.description
    assert lockstep.read_only
    response = h.wait_future(h.client.set_parameters([
        Parameter('watchdog_timeout_s', value=-1.0), Parameter('lockstep', value=False)]))
    assert [r.successful for r in response.results] == [False, False]


def test_watchdog_publishes_gravity_compensation_at_the_last_position(harness, model):
    """With no valid state for watchdog_timeout_s: ERROR and u = g(x_last); a state resumes.

    The safe command is stamped on the states' time base (the last state's
    stamp plus the node-clock time since), not with the node's system time.
    """
    h = harness(dict(BASE, watchdog_timeout_s=0.2))
    before_s = time.monotonic()
    h.step(1.0)
    assert h.spin_until(lambda: len(h.commands) > 1 and len(h.efforts) > 1), 'no safe command'
    elapsed_s = time.monotonic() - before_s
    safe = h.commands[1]
    safe_s = safe.header.stamp.sec + safe.header.stamp.nanosec * 1e-9
    assert 1.0 + 0.2 <= safe_s <= 1.0 + elapsed_s + 0.05
    np.testing.assert_allclose(safe.effort, model.gravity(Q_A), rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(h.efforts[1].data, model.gravity(Q_A), rtol=0.0, atol=1e-12)
    values = h.latest_diagnostics(lambda v: v['watchdog'] == 'tripped')
    assert values['level'] == b'\x02'
    expected = _servo(model, BASE)
    expected.step(1.0, Q_A, Q_DOT_A)
    _assert_next_command(h, expected, 2.0)


def test_params_file_through_rcl_and_startup_error(harness, model):
    """jcs_si.yaml loads via --params-file (rcl's parser); a bad override names its parameter."""
    params_file = os.path.join(PARAMS_DIR, 'jcs_si.yaml')
    h = harness({}, args=['--ros-args', '--params-file', params_file,
                          '-p', 'lockstep:=true', '-p', 'watchdog_timeout_s:=0.0'])
    values = dict(_file_parameters('jcs_si.yaml'), lockstep=True, watchdog_timeout_s=0.0)
    assert list(h.servo_node.get_parameter('W').value) == values['W']
    stamp_s, command = h.step(1.0)
    torque, _ = _servo(model, values).step(stamp_s, Q_A, Q_DOT_A)
    np.testing.assert_allclose(command.effort, torque, rtol=0.0, atol=1e-12)
    with pytest.raises(ConfigError) as error:
        ServoNode(node_name='servo_bad', context=h.context,
                  parameter_overrides=[Parameter('W', value=[1.0, -1.0, 0.0, 0.0])])
    assert error.value.field == 'W'


def test_crank_component_steps_each_state_with_the_crank_reading_of_its_stamp(harness, model):
    """Lock-step: a state waits for /crank/joint_states of its stamp, then steps with it.

    A reading of another stamp does not release it (never a stale reading, issue 10);
    the reading of its stamp, arriving after the state, does.
    """
    values = dict(BASE, servo_system='[x, y, z, crank]', target=[])
    h = harness(values)
    crank = h.node.create_publisher(JointState, 'crank/joint_states', RELIABLE_QOS)
    assert h.spin_until(lambda: crank.get_subscription_count() > 0)

    def reading(t_s, angle):
        message = JointState(name=['crank'], position=[angle])
        message.header.stamp.sec, message.header.stamp.nanosec = int(t_s), 0
        crank.publish(message)

    crank.publish(b'\x00\x01\x00\x00\x01\x00')  # truncated, raw: rejected, counted
    reading(0.0, 0.3)
    h.publish_state(1.0)
    reading(2.0, 0.5)  # another stamp: the state stays held
    assert not h.spin_until(lambda: bool(h.commands), timeout_s=0.5)
    reading(1.0, 0.7)
    assert h.spin_until(lambda: bool(h.commands) and bool(h.tasks))
    expected = _servo(model, values)
    torque, _ = expected.step(1.0, Q_A, Q_DOT_A, {'crank': 0.7})
    assert h.commands[0].header.stamp.sec == 1 and h.commands[0].header.stamp.nanosec == 0
    np.testing.assert_allclose(h.commands[0].effort, torque, rtol=0.0, atol=1e-12)
    assert list(h.tasks[-1].name) == ['x', 'y', 'z', 'crank']
    assert h.tasks[-1].position[3] == 0.7
    stamp_s, command = h.step(2.0)  # its reading came first: answered at once
    torque, _ = expected.step(2.0, Q_A, Q_DOT_A, {'crank': 0.5})
    np.testing.assert_allclose(command.effort, torque, rtol=0.0, atol=1e-12)
    values = h.latest_diagnostics(lambda v: 'rejected.crank/joint_states' in v)
    assert values['rejected.crank/joint_states'] == '1' and values['rejected_inputs_total'] == '1'


def _run_until_ready(params_file, domain_id):
    environment = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), PYTHONPATH=ROOT,
                       ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                       RCUTILS_LOGGING_BUFFERED_STREAM='0')
    process = subprocess.Popen(
        [sys.executable, '-m', 'takegaki_control.ros.servo_node', '--ros-args', '--params-file',
         os.path.join(PARAMS_DIR, params_file)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=environment, cwd=ROOT)
    output = b''
    deadline = time.monotonic() + 30.0
    with selectors.DefaultSelector() as selector:
        selector.register(process.stdout, selectors.EVENT_READ)
        while b'servo ready' not in output and time.monotonic() < deadline:
            if process.poll() is not None:
                break
            if selector.select(timeout=0.5):
                output += os.read(process.stdout.fileno(), 65536)
    return process, output


@pytest.mark.parametrize('signum, params_file, domain_id', [
    (signal.SIGTERM, 'cacs_si.yaml', DOMAINS[15]), (signal.SIGINT, 'cycs_si.yaml', DOMAINS[16])])
def test_executable_exits_cleanly_on_signal(signum, params_file, domain_id):
    """The executable (-m takegaki_control.ros.servo_node) exits 0 on the signal, no traceback."""
    process, output = _run_until_ready(params_file, domain_id)
    try:
        assert b'servo ready' in output, output.decode(errors='replace')
        process.send_signal(signum)
        rest, _ = process.communicate(timeout=20.0)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    output += rest
    assert process.returncode == 0, output.decode(errors='replace')
    assert b'Traceback' not in output


# -- the message budget: the command every cycle, the rest for matched readers -----------------

class _CountingPublisher:
    """A node's publisher that counts what the node publishes through it."""

    def __init__(self, publisher):
        self.publisher = publisher
        self.published = 0

    def publish(self, message):
        self.published += 1
        self.publisher.publish(message)

    def get_subscription_count(self):
        return self.publisher.get_subscription_count()


def _stamps(messages):
    return [(m.header.stamp.sec, m.header.stamp.nanosec) for m in messages]


def test_unread_outputs_are_not_published_until_a_reader_matches(harness):
    """Unread outputs are not published; a matched reader gets every answered cycle.

    Read on /joint_commands only, the servo publishes no task state, reference
    or effort array; once a /servo/task_state reader is matched, every answered
    cycle goes to it.
    """
    h = harness(listen=False)
    node = h.servo_node
    counting = {name: _CountingPublisher(getattr(node, name)) for name in
                ('_task_publisher', '_reference_publisher', '_effort_publisher')}
    for name, publisher in counting.items():
        setattr(node, name, publisher)
    for cycle in range(5):
        h.answer(1.0 + 0.01 * cycle)
    assert {name: c.published for name, c in counting.items()} == dict.fromkeys(counting, 0)
    tasks = []
    h.node.create_subscription(JointState, 'servo/task_state', tasks.append, RELIABLE_QOS)
    assert h.spin_until(lambda: counting['_task_publisher'].get_subscription_count() > 0)
    stamps = [h.answer(1.1 + 0.01 * cycle) for cycle in range(3)]
    assert h.spin_until(lambda: len(tasks) == 3), 'no task state'
    assert _stamps(tasks) == stamps
    assert counting['_reference_publisher'].published == 0
    assert counting['_effort_publisher'].published == 0


def test_monitor_decimation_publishes_every_nth_cycle_and_is_validated(harness):
    """monitor_decimation N publishes task state and reference every N-th cycle; 0 is refused.

    With 3: cycles 1, 4, 7; the command and the effort array every cycle. 0 is
    refused with a reason naming the parameter; 1 then publishes every cycle.
    """
    h = harness(dict(BASE, monitor_decimation=3))
    stamps = [h.answer(1.0 + 0.01 * cycle) for cycle in range(7)]
    assert h.spin_until(lambda: len(h.tasks) == 3 and len(h.references) == 3
                        and len(h.efforts) == 7), (len(h.tasks), len(h.efforts))
    assert _stamps(h.tasks) == _stamps(h.references) == [stamps[0], stamps[3], stamps[6]]
    result = h.wait_future(h.client.set_parameters(
        [Parameter('monitor_decimation', value=0)])).results[0]
    assert not result.successful and 'monitor_decimation' in result.reason
    assert h.wait_future(h.client.set_parameters(
        [Parameter('monitor_decimation', value=1)])).results[0].successful
    more = [h.answer(1.1 + 0.01 * cycle) for cycle in range(2)]
    assert h.spin_until(lambda: len(h.tasks) == 5), len(h.tasks)
    assert _stamps(h.tasks)[3:] == more
