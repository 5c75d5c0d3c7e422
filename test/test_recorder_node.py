"""End-to-end tests of takegaki_control.ros.recorder_node: a recorder process and a publisher node.

Each test runs the recorder as a subprocess on its own ``ROS_DOMAIN_ID``
(``DOMAINS``) with localhost discovery; the publishers live in a private rclpy
context of the test process. Every wait has a timeout; no test asserts a
wall-clock duration.
"""

import os
import signal
import time

from conftest import call_until_answered, domain_range
from node_processes import finish as finish_node, ros_node, start_node, stop
import pytest

rclpy = pytest.importorskip('rclpy')

from rcl_interfaces.msg import Parameter as ParameterMessage  # noqa: E402
from rcl_interfaces.msg import ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension  # noqa: E402
from takegaki_control.bag import bag_info, read_bag, recover_bag  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STATE_TOPIC = '/joint_states'
COMMAND_TOPIC = '/effort_controller/commands'
BEST_EFFORT_TOPIC = '/servo/task_state'
COUNT = 40
MATCH_TIMEOUT_S = 15.0
EXIT_TIMEOUT_S = 20.0
#: This file's ROS_DOMAIN_IDs (conftest.TEST_DOMAINS).
DOMAINS = domain_range(__file__)


def start_recorder(tmp_path, domain_id, *params):
    """Start ``python -m takegaki_control.ros.recorder_node`` with ``-p`` overrides."""
    return start_node('takegaki_control.ros.recorder_node', tmp_path, domain_id, *params)


def finish(process):
    """Wait for the node to exit; return (exit code, its stderr)."""
    return finish_node(process, EXIT_TIMEOUT_S)


def wait_matched(node, publishers, process):
    """Wait until the recorder's subscription matched every publisher (graph and DDS)."""
    deadline = time.monotonic() + MATCH_TIMEOUT_S
    while not all(node.count_subscribers(p.topic_name) >= 1 and p.get_subscription_count() >= 1
                  for p in publishers):
        assert process.poll() is None, 'recorder exited early'
        assert time.monotonic() < deadline, 'recorder never subscribed'
        time.sleep(0.02)


def recorder_readers(node, topic):
    """The recorder's readers of ``topic`` in the graph, once the graph names their node.

    A reader can be in the graph (counted) before its node's entity list has
    arrived, and until then it carries no node name; wait for the name.
    """
    deadline = time.monotonic() + MATCH_TIMEOUT_S
    while True:
        infos = node.get_subscriptions_info_by_topic(topic)
        named = [info for info in infos if info.node_name == 'recorder']
        if named or time.monotonic() > deadline:
            return named
        time.sleep(0.02)


def joint_state(i):
    """A JointState whose content encodes ``i``."""
    message = JointState(name=['j1', 'j2'], position=[0.1 * i, -0.2 * i],
                         velocity=[float(i), 0.5], effort=[1e-3 * i, -1e-3 * i])
    message.header.stamp.sec = i
    message.header.stamp.nanosec = 1000 * i
    message.header.frame_id = f'frame{i}'
    return message


def command(i):
    """A Float64MultiArray whose content encodes ``i``."""
    message = Float64MultiArray(data=[float(i), i + 0.25, -i * 1e6])
    message.layout.dim = [MultiArrayDimension(label='joint', size=3, stride=3)]
    message.layout.data_offset = i % 7
    return message


def state_key(message):
    """Everything a JointState carries, from an rclpy or a decoded message."""
    return (message.header.stamp.sec, message.header.stamp.nanosec, message.header.frame_id,
            list(message.name), list(message.position), list(message.velocity),
            list(message.effort))


def command_key(message):
    """Everything a Float64MultiArray carries, from an rclpy or a decoded message."""
    return ([(d.label, d.size, d.stride) for d in message.layout.dim],
            message.layout.data_offset, list(message.data))


def recorded(bag_dir):
    """Return {topic: [key of each message in bag order]} for the two reliable topics."""
    keys = {STATE_TOPIC: [], COMMAND_TOPIC: [], BEST_EFFORT_TOPIC: []}
    for topic, _, message in read_bag(bag_dir, topics=list(keys)):
        keys[topic].append(state_key(message) if topic != COMMAND_TOPIC
                           else command_key(message))
    return keys


def make_publishers(node, depth=2 * COUNT):
    """RELIABLE publishers of the state and command topics, deep enough to lose nothing."""
    qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
    return (node.create_publisher(JointState, STATE_TOPIC, qos),
            node.create_publisher(Float64MultiArray, COMMAND_TOPIC, qos))


def publish_batch(state_publisher, command_publisher, indices):
    """Publish ``joint_state(i)`` and ``command(i)`` for each index."""
    for i in indices:
        state_publisher.publish(joint_state(i))
        command_publisher.publish(command(i))


def all_acked(*publishers):
    """True once every matched reader acknowledged everything published."""
    return all(p.wait_for_all_acked(Duration(seconds=10)) for p in publishers)


@pytest.mark.parametrize('signal_number, domain_id',
                         [(signal.SIGINT, DOMAINS[0]), (signal.SIGTERM, DOMAINS[1])],
                         ids=['SIGINT', 'SIGTERM'])
def test_signal_finalises_bag_with_every_message(tmp_path, signal_number, domain_id):
    """SIGINT/SIGTERM: exit 0, no traceback, metadata counts = published, content round-trips.

    Also: a BEST_EFFORT publisher is matched (the subscription adapts to the
    offered QoS) and ``offered_qos_profiles`` records what each publisher offered.
    """
    bag_dir = tmp_path / 'bag'
    process = start_recorder(tmp_path, domain_id, f'output_dir:={bag_dir}')
    try:
        with ros_node(domain_id) as (node, executor):
            states, commands = make_publishers(node)
            best_effort = node.create_publisher(
                JointState, BEST_EFFORT_TOPIC,
                QoSProfile(depth=COUNT, reliability=ReliabilityPolicy.BEST_EFFORT))
            wait_matched(node, [states, commands, best_effort], process)
            publish_batch(states, commands, range(COUNT))
            for i in range(COUNT):
                best_effort.publish(joint_state(1000 + i))
            assert all_acked(states, commands)
            process.send_signal(signal_number)
            code, stderr = finish(process)
    finally:
        stop(process)

    assert code == 0, stderr
    assert 'Traceback' not in stderr
    info = bag_info(bag_dir)
    counts = {t.name: t.message_count for t in info.topics}
    assert counts[STATE_TOPIC] == COUNT
    assert counts[COMMAND_TOPIC] == COUNT
    assert info.message_count == sum(counts.values())
    qos = {t.name: t.offered_qos_profiles for t in info.topics}
    assert [(p.reliability, p.durability) for p in qos[STATE_TOPIC]] == [('reliable', 'volatile')]
    assert [p.reliability for p in qos[BEST_EFFORT_TOPIC]] == ['best_effort']
    assert {t.name: t.type_name for t in info.topics}[COMMAND_TOPIC] == \
        'std_msgs/msg/Float64MultiArray'

    keys = recorded(bag_dir)
    assert keys[STATE_TOPIC] == [state_key(joint_state(i)) for i in range(COUNT)]
    assert keys[COMMAND_TOPIC] == [command_key(command(i)) for i in range(COUNT)]
    sent_best_effort = [state_key(joint_state(1000 + i)) for i in range(COUNT)]
    assert all(key in sent_best_effort for key in keys[BEST_EFFORT_TOPIC])
    assert counts[BEST_EFFORT_TOPIC] == len(keys[BEST_EFFORT_TOPIC])


def test_sigkill_bag_recovers_everything_flushed(tmp_path):
    """SIGKILL: recover_bag keeps every message received a flush period before the kill.

    The first batch reaches the file with no later write and no shutdown (only
    the flush timer can put it there); a second batch published right before
    the kill may be lost, but only as a suffix, and the recovered bag is valid.
    """
    bag_dir = tmp_path / 'bag'
    domain_id = DOMAINS[2]
    process = start_recorder(tmp_path, domain_id, f'output_dir:={bag_dir}',
                             'flush_period_s:=0.5')
    try:
        with ros_node(domain_id) as (node, executor):
            states, commands = make_publishers(node, depth=4 * COUNT)
            wait_matched(node, [states, commands], process)
            publish_batch(states, commands, range(COUNT))
            assert all_acked(states, commands)
            deadline = time.monotonic() + 15.0
            while True:  # read the live file as a crash would leave it
                keys = recorded(bag_dir)
                if len(keys[STATE_TOPIC]) == COUNT and len(keys[COMMAND_TOPIC]) == COUNT:
                    break
                assert process.poll() is None, 'recorder exited early'
                assert time.monotonic() < deadline, f'first batch never flushed: {keys}'
                time.sleep(0.05)
            publish_batch(states, commands, range(COUNT, 2 * COUNT))
            process.send_signal(signal.SIGKILL)
            code, _ = finish(process)
    finally:
        stop(process)

    assert code == -signal.SIGKILL
    assert not (bag_dir / 'metadata.yaml').exists()
    kept = recover_bag(bag_dir)
    info = bag_info(bag_dir)
    assert info.message_count == kept
    keys = recorded(bag_dir)
    sent_states = [state_key(joint_state(i)) for i in range(2 * COUNT)]
    sent_commands = [command_key(command(i)) for i in range(2 * COUNT)]
    assert COUNT <= len(keys[STATE_TOPIC]) and keys[STATE_TOPIC] == \
        sent_states[:len(keys[STATE_TOPIC])]
    assert COUNT <= len(keys[COMMAND_TOPIC]) and keys[COMMAND_TOPIC] == \
        sent_commands[:len(keys[COMMAND_TOPIC])]
    counts = {t.name: t.message_count for t in info.topics}
    assert counts[STATE_TOPIC] == len(keys[STATE_TOPIC])
    assert counts[COMMAND_TOPIC] == len(keys[COMMAND_TOPIC])


def test_existing_output_dir_is_refused(tmp_path):
    """A non-empty output_dir: exit 2, an error naming output_dir, the directory untouched."""
    bag_dir = tmp_path / 'old_bag'
    bag_dir.mkdir()
    (bag_dir / 'keep.txt').write_text('previous run')
    process = start_recorder(tmp_path, DOMAINS[3], f'output_dir:={bag_dir}')
    code, stderr = finish(process)
    assert code == 2, stderr
    assert 'output_dir' in stderr and str(bag_dir) in stderr
    assert 'Traceback' not in stderr
    assert sorted(os.listdir(bag_dir)) == ['keep.txt']
    assert (bag_dir / 'keep.txt').read_text() == 'previous run'


def test_missing_output_dir_is_refused(tmp_path):
    """No output_dir parameter: exit 2 with an error naming output_dir, nothing written."""
    process = start_recorder(tmp_path, DOMAINS[4], 'flush_period_s:=1')
    code, stderr = finish(process)
    assert code == 2, stderr
    assert 'output_dir' in stderr
    assert 'Traceback' not in stderr


def test_use_sim_time_set_mid_run_is_refused_and_the_bag_keeps_one_time_base(tmp_path):
    """Setting use_sim_time on a running recorder fails with a reason; log times stay system time.

    Accepted, it switched the clock to a /clock nobody publishes: later
    messages were logged at t = 0 and the bag claimed to span 57 years.
    """
    bag_dir = tmp_path / 'bag'
    domain_id = DOMAINS[5]
    process = start_recorder(tmp_path, domain_id, f'output_dir:={bag_dir}')
    try:
        with ros_node(domain_id) as (node, executor):
            states, commands = make_publishers(node)
            wait_matched(node, [states, commands], process)
            publish_batch(states, commands, range(COUNT))
            client = node.create_client(SetParameters, '/recorder/set_parameters')
            assert client.wait_for_service(timeout_sec=MATCH_TIMEOUT_S)
            value = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=True)
            response = call_until_answered(executor, client, SetParameters.Request(
                parameters=[ParameterMessage(name='use_sim_time', value=value)]),
                MATCH_TIMEOUT_S)
            assert response is not None, 'no answer from /recorder/set_parameters'
            result = response.results[0]
            assert not result.successful
            assert 'read-only' in result.reason and 'use_sim_time' in result.reason
            publish_batch(states, commands, range(COUNT, 2 * COUNT))
            assert all_acked(states, commands)
            process.send_signal(signal.SIGINT)
            code, stderr = finish(process)
    finally:
        stop(process)
    assert code == 0, stderr
    log_times = [log_time for _, log_time, _ in read_bag(bag_dir, topics=[STATE_TOPIC])]
    assert len(log_times) == 2 * COUNT
    started_ns = time.time_ns() - 3600 * 10**9  # within the last hour: system time throughout
    assert min(log_times) > started_ns


CLOCK_BASE_S = 1000  # clock times no system clock can give


def clock_message(i):
    """A rosgraph_msgs/Clock at ``CLOCK_BASE_S + i`` s (+ i µs)."""
    from rosgraph_msgs.msg import Clock
    message = Clock()
    message.clock.sec = CLOCK_BASE_S + i
    message.clock.nanosec = 1000 * i
    return message


def clock_ns(i):
    """The time of ``clock_message(i)``, ns."""
    return (CLOCK_BASE_S + i) * 10**9 + 1000 * i


def test_sim_time_recorder_takes_its_time_from_the_recorded_clock_and_writes_raw_cdr(tmp_path):
    """With use_sim_time the recorder's only /clock subscription is the recording one.

    rclpy's time source subscribed /clock a second time (a message per cycle
    for the recorder alone). Log times are sim time from the recorded /clock:
    each /clock message is logged at its own time, each state at one of the
    clock times published; the MCAP payload of each state is byte for byte the
    CDR that went over the wire (what a raw subscription of the test receives,
    padding included).
    """
    from mcap.reader import make_reader
    from rosgraph_msgs.msg import Clock

    bag_dir = tmp_path / 'bag'
    domain_id = DOMAINS[3]  # its other test ends before any DDS traffic
    process = start_recorder(tmp_path, domain_id, f'output_dir:={bag_dir}',
                             'use_sim_time:=true', 'topics:=[/clock, /joint_states]')
    qos = QoSProfile(depth=2 * COUNT, reliability=ReliabilityPolicy.RELIABLE)
    try:
        with ros_node(domain_id) as (node, executor):
            clock = node.create_publisher(Clock, '/clock', qos)
            states = node.create_publisher(JointState, STATE_TOPIC, qos)
            wait_matched(node, [clock, states], process)
            wire = []  # the bytes on the wire, taken by a raw subscription of the test
            node.create_subscription(JointState, STATE_TOPIC, wire.append, qos, raw=True)
            deadline = time.monotonic() + MATCH_TIMEOUT_S
            while states.get_subscription_count() < 2:
                assert time.monotonic() < deadline, 'the raw subscription never matched'
                time.sleep(0.02)
            time.sleep(1.0)  # let the graph show every subscription the recorder holds
            clock_readers = [info for info in node.get_subscriptions_info_by_topic('/clock')
                             if info.node_name == 'recorder']
            for i in range(COUNT):
                clock.publish(clock_message(i))
                assert clock.wait_for_all_acked(Duration(seconds=10))
                states.publish(joint_state(i))
            assert all_acked(clock, states)
            deadline = time.monotonic() + MATCH_TIMEOUT_S
            while len(wire) < COUNT and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            process.send_signal(signal.SIGINT)
            code, stderr = finish(process)
    finally:
        stop(process)
    assert code == 0, stderr
    assert len(clock_readers) == 1, clock_readers
    logged = {'/clock': [], STATE_TOPIC: []}
    for topic, log_time, _ in read_bag(bag_dir, topics=list(logged)):
        logged[topic].append(log_time)
    assert logged['/clock'] == [clock_ns(i) for i in range(COUNT)]
    assert len(logged[STATE_TOPIC]) == COUNT
    assert set(logged[STATE_TOPIC]) <= {clock_ns(i) for i in range(COUNT)}
    payloads = []
    with open(bag_dir / 'bag_0.mcap', 'rb') as stream:
        for _, channel, message in make_reader(stream).iter_messages(topics=[STATE_TOPIC]):
            payloads.append(message.data)
    assert len(wire) == COUNT
    assert payloads == [bytes(payload) for payload in wire]


def test_best_effort_topics_are_read_best_effort_from_reliable_publishers(tmp_path):
    """A topic in best_effort_topics is subscribed best effort (volatile), the others as offered.

    The graph shows the recorder's readers: best effort for the listed
    /joint_states, reliable for /effort_controller/commands, both offered
    reliable; the bag still records both, with the offered QoS.
    """
    from rclpy.qos import DurabilityPolicy

    bag_dir = tmp_path / 'bag'
    domain_id = DOMAINS[4]  # its other test ends before any DDS traffic
    process = start_recorder(tmp_path, domain_id, f'output_dir:={bag_dir}',
                             f'best_effort_topics:=[{STATE_TOPIC}]')
    try:
        with ros_node(domain_id) as (node, executor):
            states, commands = make_publishers(node)
            wait_matched(node, [states, commands], process)
            readers = {}
            for topic in (STATE_TOPIC, COMMAND_TOPIC):
                infos = recorder_readers(node, topic)
                assert len(infos) == 1, (topic, infos)
                readers[topic] = infos[0].qos_profile
            publish_batch(states, commands, range(COUNT))
            assert all_acked(states, commands)
            time.sleep(0.5)  # the best-effort reader acknowledges nothing: let it take them
            process.send_signal(signal.SIGINT)
            code, stderr = finish(process)
    finally:
        stop(process)
    assert code == 0, stderr
    assert readers[STATE_TOPIC].reliability == ReliabilityPolicy.BEST_EFFORT
    assert readers[STATE_TOPIC].durability == DurabilityPolicy.VOLATILE
    assert readers[COMMAND_TOPIC].reliability == ReliabilityPolicy.RELIABLE
    qos = {topic.name: topic.offered_qos_profiles for topic in bag_info(bag_dir).topics}
    assert [p.reliability for p in qos[STATE_TOPIC]] == ['reliable']
    assert len(recorded(bag_dir)[COMMAND_TOPIC]) == COUNT


def test_stamp_log_times_need_no_clock_and_are_the_messages_own_stamps(tmp_path):
    """log_time:=stamp logs each stamped message at its header.stamp, holding no /clock reader.

    A type without a stamp (Float64MultiArray) is logged at the latest stamp
    seen; the recorder (use_sim_time false) subscribes nothing on /clock.
    """
    bag_dir = tmp_path / 'bag'
    domain_id = DOMAINS[2]  # its other test ends with the recorder killed and reaped
    process = start_recorder(tmp_path, domain_id, f'output_dir:={bag_dir}', 'log_time:=stamp',
                             f'topics:=[{STATE_TOPIC}, {COMMAND_TOPIC}]')
    try:
        with ros_node(domain_id) as (node, executor):
            states, commands = make_publishers(node)
            wait_matched(node, [states, commands], process)
            publish_batch(states, commands, range(1, COUNT + 1))
            assert all_acked(states, commands)
            time.sleep(1.0)  # let the graph show every subscription the recorder holds
            clock_readers = [info for info in node.get_subscriptions_info_by_topic('/clock')
                             if info.node_name == 'recorder']
            process.send_signal(signal.SIGINT)
            code, stderr = finish(process)
    finally:
        stop(process)
    assert code == 0, stderr
    assert clock_readers == []
    logged = {STATE_TOPIC: [], COMMAND_TOPIC: []}
    for topic, log_time, _ in read_bag(bag_dir, topics=list(logged)):
        logged[topic].append(log_time)
    stamps = [i * 10**9 + 1000 * i for i in range(1, COUNT + 1)]
    assert logged[STATE_TOPIC] == stamps
    assert len(logged[COMMAND_TOPIC]) == COUNT
    assert set(logged[COMMAND_TOPIC]) <= set(stamps) | {0}


def test_an_unknown_log_time_source_is_refused(tmp_path):
    """log_time other than clock or stamp: exit 2 naming log_time, no bag written."""
    bag_dir = tmp_path / 'bag'
    process = start_recorder(tmp_path, DOMAINS[4], f'output_dir:={bag_dir}', 'log_time:=wall')
    code, stderr = finish(process)
    assert code == 2, stderr
    assert 'log_time' in stderr and 'Traceback' not in stderr
    assert not bag_dir.exists()


def test_leading_stamps_are_found_in_message_definitions():
    """Header- and Time-first types lead with a stamp (after constants); others do not."""
    from takegaki_control.bag import message_definition
    from takegaki_control.ros.recorder_node import leads_with_stamp

    expected = {'sensor_msgs/msg/JointState': True, 'rcl_interfaces/msg/ParameterEvent': True,
                'diagnostic_msgs/msg/DiagnosticArray': True, 'rosgraph_msgs/msg/Clock': True,
                'geometry_msgs/msg/WrenchStamped': True, 'std_msgs/msg/Float64MultiArray': False}
    assert {name: leads_with_stamp(message_definition(name)) for name in expected} == expected
    assert leads_with_stamp('# a comment\nint8 FIRST=1\n\nbuiltin_interfaces/Time stamp\n')
    assert not leads_with_stamp('int8 FIRST = 1\nfloat64 x\nstd_msgs/Header header\n')
    assert not leads_with_stamp('')
