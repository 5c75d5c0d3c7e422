"""Benchmark: CPU time of the servo's state callback and the bridge's state publishing, in process.

Load-robust where the round trip is not: CPU time (``time.process_time_ns``)
of this process only, no peer, no scheduling of another process in the
measurement.

(a) the servo node (``config/params/cacs_si.yaml``, real time) built in a
    private context; ``_on_joint_state`` is called directly with S.I states
    (positions swaying) as its raw subscription delivers them, CDR bytes
    (written into one serialized template per call, as the bridge publishes),
    so a cycle is: reading the bytes
    (:class:`~takegaki_control.ros.joint_state_cdr.JointStateDecoder`), the
    stamp checks, ``Servo.step``, the answer and the message budget. Once with
    no reader, once with readers of ``/servo/task_state``, ``/servo/reference``
    and ``/effort_controller/commands`` (a second, unspun context). For
    comparison with a typed subscription (whose callback got a message rclpy
    had already converted): rclpy's ``deserialize_message`` of the same state,
    what that conversion costs, and the decoder alone;
(b) the bridge node with fig6_5's parameters: ``_publish_state`` (read the
    sensors, publish ``/clock`` and ``/joint_states``), no reader;
(c) the same bridge stepping in lock-step: ``_on_command`` with the awaited
    answer (parse it, integrate one period, publish the next state, restart
    the timeout), no reader.

Prints min and median over --repeat windows of --count calls, us per call.
Domains 96 (servo) and 97 (bridge).

Run: ``.venv/bin/python bench/bench_node_callbacks.py [--count 4000] [--repeat 5]``
"""

import argparse
import contextlib
import gc
import math
import os
import sys
import time

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
import yaml  # noqa: E402

SERVO_DOMAIN_ID, BRIDGE_DOMAIN_ID = 96, 97
START_POSITIONS = (0.0, -0.3, 1.2, 1.57)
READERS = (('servo/task_state', JointState), ('servo/reference', JointState),
           ('effort_controller/commands', Float64MultiArray))


def _context(domain_id):
    context = Context()
    rclpy.init(context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    return context


def _windows(call, count, repeat):
    """(min, median) CPU us per call over ``repeat`` windows of ``count`` calls."""
    for _ in range(300):
        call()
    samples = []
    for _ in range(repeat):
        gc.disable()
        started = time.process_time_ns()
        for _ in range(count):
            call()
        samples.append((time.process_time_ns() - started) / count * 1e-3)
        gc.enable()
    samples.sort()
    return samples[0], samples[len(samples) // 2]


def servo_callback(count, repeat, readers):
    """(a): CPU us per ``_on_joint_state``, with or without the monitoring readers."""
    from takegaki_control.ros.servo_node import ServoNode
    with open(os.path.join(ROOT, 'config', 'params', 'cacs_si.yaml')) as stream:
        values = yaml.safe_load(stream)['servo']['ros__parameters']
    values['lockstep'] = False
    context, reader_context = _context(SERVO_DOMAIN_ID), _context(SERVO_DOMAIN_ID)
    node = ServoNode(context=context, parameter_overrides=[
        Parameter(name, value=value) for name, value in values.items()])
    reader = rclpy.create_node('bench_reader', context=reader_context)
    try:
        if readers:
            for topic, message_type in READERS:
                reader.create_subscription(message_type, topic, lambda message: None, 10)
            deadline = time.monotonic() + 10.0
            while (node._task_publisher.get_subscription_count() < 1
                   or node._reference_publisher.get_subscription_count() < 1
                   or node._effort_publisher.get_subscription_count() < 1):
                if time.monotonic() > deadline:
                    raise RuntimeError('the readers never matched')
                time.sleep(0.05)
        message = _state_template()
        position, velocity = message.views['position'], message.views['velocity']
        index = [0]

        def cycle():
            k = index[0]
            index[0] += 1
            message.set_stamp(*divmod(1_000_000_000 + k * 1_000_000, 1_000_000_000))
            sway = 0.01 * math.sin(k * 1e-3)
            position[:] = [q + sway for q in START_POSITIONS]
            velocity[:] = 0.01
            node._on_joint_state(message.data())

        return _windows(cycle, count, repeat)
    finally:
        node.destroy_node()
        reader.destroy_node()
        context.try_shutdown()
        reader_context.try_shutdown()


def _state_template():
    """The 4-joint S.I state (position, velocity) serialized once, writable in place."""
    from takegaki_control.ros.serialized_message import SerializedMessage
    return SerializedMessage(JointState(name=['joint1', 'joint2', 'joint3', 'joint4'],
                                        position=list(START_POSITIONS), velocity=[0.01] * 4),
                             ('position', 'velocity'))


def state_reading(count, repeat):
    """CPU us per read of the serialized state: rclpy's deserialize_message, the decoder."""
    from rclpy.serialization import deserialize_message
    from takegaki_control.ros.joint_state_cdr import JointStateDecoder
    data = _state_template().data()
    decoder = JointStateDecoder()
    return (_windows(lambda: deserialize_message(data, JointState), count, repeat),
            _windows(lambda: decoder.decode(data), count, repeat))


@contextlib.contextmanager
def _bridge_node(**overrides):
    """The bridge node with fig6_5's parameters (and ``overrides``), in a private context."""
    from sim_bridge.bridge_node import BridgeNode
    from takegaki_control.runners.ros_parameters import bridge_parameters
    from takegaki_control.runners.scenario import Scenario
    scenario = Scenario.from_file(os.path.join(ROOT, 'config', 'scenarios', 'fig6_5.yaml'))
    values = dict(bridge_parameters(scenario), **overrides)
    context = _context(BRIDGE_DOMAIN_ID)
    node = BridgeNode(context=context, parameter_overrides=[
        Parameter(name, value=value) for name, value in values.items()])
    try:
        yield node
    finally:
        node.close()
        node.destroy_node()
        context.try_shutdown()


def bridge_publish(count, repeat):
    """(b): CPU us per ``_publish_state`` of the bridge with fig6_5's parameters."""
    with _bridge_node() as node:
        return _windows(node._publish_state, count, repeat)


def bridge_command(count, repeat):
    """(c): CPU us per lock-step ``_on_command``: take the answer, step, publish the next state."""
    from takegaki_control.ros import wire
    from takegaki_control.ros.serialized_message import SerializedMessage
    with _bridge_node(duration_s=0.0, start_delay_s=0.0) as node:
        node._start_conditions = lambda: None  # no servo here: start at once
        node._try_start()
        hold = node._plant.gravity_torque()
        command = SerializedMessage(JointState(name=list(node._plant.joint_names),
                                               effort=hold.tolist()), ('effort',))

        def cycle():  # the command as its raw subscription delivers it: CDR bytes
            command.set_stamp(*wire.stamp_parts(node._stepper.awaiting_ns))
            node._on_command(command.data())

        return _windows(cycle, count, repeat)


def main(args=None):
    """Run (a), the state reads, and (b); print the CPU time per call; return 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--count', type=int, default=4000, help='calls per window')
    parser.add_argument('--repeat', type=int, default=5, help='windows')
    arguments = parser.parse_args(args)
    print(f'bench_node_callbacks: {arguments.repeat} x {arguments.count} calls, '
          f'load average {os.getloadavg()[0]:.2f}, CPU us per call (min, median):')
    for label, readers in (('servo state callback, no reader', False),
                           ('servo state callback, monitoring readers', True)):
        low, median = servo_callback(arguments.count, arguments.repeat, readers)
        print(f'  {label:<44} {low:7.1f} {median:7.1f}')
    typed, raw = state_reading(arguments.count, arguments.repeat)
    for label, (low, median) in (('state read: rclpy deserialize_message', typed),
                                 ('state read: JointStateDecoder.decode', raw)):
        print(f'  {label:<44} {low:7.1f} {median:7.1f}')
    low, median = bridge_publish(arguments.count, arguments.repeat)
    print(f'  {"bridge _publish_state (/clock, /joint_states)":<44} {low:7.1f} {median:7.1f}')
    low, median = bridge_command(arguments.count, arguments.repeat)
    print(f'  {"bridge lock-step command callback":<44} {low:7.1f} {median:7.1f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
