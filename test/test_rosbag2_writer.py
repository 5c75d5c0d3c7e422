"""Tests of takegaki_control.bag.rosbag2_writer and the CDR serializer behind it."""

import array
import json
import os
import struct
import subprocess
import sys
import textwrap
import types

from conftest import domain_range
from mcap.reader import make_reader
from mcap_ros2._dynamic import serialize_dynamic
import numpy as np
import pytest
from takegaki_control.bag import bag_info, CdrSerializer, message_definition, QosProfile
from takegaki_control.bag import read_bag, recover_bag, Rosbag2Writer
from takegaki_control.bag.qos import DURATION_INFINITE_NS
from takegaki_control.errors import ConfigError, ConfigTypeError, InputError
import yaml

#: This file's ROS_DOMAIN_IDs (conftest.TEST_DOMAINS).
DOMAINS = domain_range(__file__)

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

JOINT_STATE = {
    'header': {'stamp': {'sec': 12, 'nanosec': 345678901}, 'frame_id': 'base_link'},
    'name': ['j1', 'joint_2', 'elbow', 'ü'],
    'position': [0.1, -0.2, 0.3, 1e-9],
    'velocity': [],
    'effort': [1.5, -2.5, 3.25, 0.0],
}
FLOAT64_MULTI_ARRAY = {
    'layout': {'dim': [{'label': 'joints', 'size': 3, 'stride': 3}], 'data_offset': 0},
    'data': [1.0, -2.0, 3.5],
}
CLOCK = {'clock': {'sec': 1700000000, 'nanosec': 999999999}}
DIAGNOSTIC_ARRAY = {
    'header': {'stamp': {'sec': 3, 'nanosec': 4}, 'frame_id': ''},
    'status': [
        {'level': 0, 'name': 'servo: cycle', 'message': 'ok', 'hardware_id': 'sim',
         'values': [{'key': 'p99_ms', 'value': '0.42'}, {'key': 'missed', 'value': '0'}]},
        {'level': 2, 'name': 'servo: watchdog', 'message': 'stale', 'hardware_id': '',
         'values': []},
    ],
}
SAMPLES = {
    'sensor_msgs/msg/JointState': JOINT_STATE,
    'std_msgs/msg/Float64MultiArray': FLOAT64_MULTI_ARRAY,
    'rosgraph_msgs/msg/Clock': CLOCK,
    'diagnostic_msgs/msg/DiagnosticArray': DIAGNOSTIC_ARRAY,
}
TOPICS = {
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/effort_controller/commands': 'std_msgs/msg/Float64MultiArray',
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}


def plain(value):
    """Convert decoded messages (slotted namespaces), arrays and tuples to dicts and lists."""
    if hasattr(value, '__slots__') and not isinstance(value, (str, bytes)):
        return {name: plain(getattr(value, name)) for name in value.__slots__}
    if isinstance(value, dict):
        return {key: plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple, array.array, np.ndarray)):
        return [plain(item) for item in value]
    return value


def ros_env(domain_id):
    """Environment for a subprocess that may touch DDS: localhost only, private domain."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['PYTHONPATH'] = REPO + os.pathsep + env.get('PYTHONPATH', '')
    return env


def write_sample_bag(bag_dir, repeats=3, **kwargs):
    """Write every sample on its topic `repeats` times, 1 ms apart; return the writer."""
    with Rosbag2Writer(bag_dir, **kwargs) as writer:
        for topic, type_name in TOPICS.items():
            writer.add_topic(topic, type_name)
        time_ns = 1_700_000_000_000_000_000
        for _ in range(repeats):
            for topic, type_name in TOPICS.items():
                writer.write_message(topic, SAMPLES[type_name], time_ns)
                time_ns += 1_000_000
    return writer


# -- serializer -----------------------------------------------------------------------------


@pytest.mark.parametrize('type_name', sorted(SAMPLES))
def test_serializer_matches_mcap_ros2_byte_for_byte(type_name):
    """The compiled serializer produces exactly mcap_ros2's CDR bytes for each recorded type."""
    reference = serialize_dynamic(type_name, message_definition(type_name))[type_name]
    assert CdrSerializer(type_name).serialize(SAMPLES[type_name]) == reference(
        SAMPLES[type_name])


@pytest.mark.parametrize('type_name', sorted(SAMPLES))
def test_serializer_matches_rosbags_byte_for_byte(type_name):
    """The serializer matches the rosbags CDR serializer (zero padding) when rosbags is there."""
    typesys = pytest.importorskip('rosbags.typesys', reason='rosbags not installed')
    store = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
    ours = CdrSerializer(type_name).serialize(SAMPLES[type_name])
    message = store.deserialize_cdr(ours, type_name)
    assert bytes(store.serialize_cdr(message, type_name)) == ours


def test_serializer_accepts_objects_numpy_and_rclpy_style_values():
    """Dicts, attribute objects, numpy/array.array sequences and 1-byte bytes give equal CDR."""
    serializer = CdrSerializer('sensor_msgs/msg/JointState')
    as_dict = serializer.serialize(JOINT_STATE)
    namespace = types.SimpleNamespace(
        header=types.SimpleNamespace(stamp=types.SimpleNamespace(sec=12, nanosec=345678901),
                                     frame_id='base_link'),
        name=tuple(JOINT_STATE['name']), position=np.array(JOINT_STATE['position']),
        velocity=array.array('d'), effort=np.array(JOINT_STATE['effort'], dtype=np.float32))
    assert serializer.serialize(namespace) == as_dict
    diagnostics = CdrSerializer('diagnostic_msgs/msg/DiagnosticArray')
    with_bytes = json.loads(json.dumps(DIAGNOSTIC_ARRAY))
    for status in with_bytes['status']:
        status['level'] = bytes([status['level']])
    assert diagnostics.serialize(with_bytes) == diagnostics.serialize(DIAGNOSTIC_ARRAY)


def test_missing_fields_take_defaults():
    """An empty message serializes like one with every field at its zero value."""
    serializer = CdrSerializer('sensor_msgs/msg/JointState')
    zero = {'header': {'stamp': {'sec': 0, 'nanosec': 0}, 'frame_id': ''}, 'name': [],
            'position': [], 'velocity': [], 'effort': []}
    assert serializer.serialize({}) == serializer.serialize(zero)
    assert serializer.serialize({}) == bytes.fromhex('00010000' + '00' * 8 + '01000000'
                                                     + '00000000' + '00000000' * 4)


@pytest.mark.parametrize('bad', [
    {'name': 'not-a-list-of-str'.encode()},
    {'position': ['x']},
    {'header': {'stamp': {'sec': 2 ** 40}}},
    {'header': {'frame_id': 5}},
])
def test_unserializable_fields_raise_input_error(bad):
    """A field of the wrong type or range raises InputError, never a bare struct error."""
    with pytest.raises(InputError):
        CdrSerializer('sensor_msgs/msg/JointState').serialize(bad)


RCLPY_SCRIPT = textwrap.dedent("""
    import json, sys
    import rclpy.serialization as ser
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    from rosgraph_msgs.msg import Clock
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    def fill(msg, data):
        for key, value in data.items():
            current = getattr(msg, key)
            if isinstance(value, dict):
                fill(current, value)
            elif isinstance(value, list) and value and isinstance(value[0], dict):
                item_type = {'dim': MultiArrayDimension, 'status': DiagnosticStatus,
                             'values': KeyValue}[key]
                items = []
                for entry in value:
                    item = item_type()
                    fill(item, entry)
                    items.append(item)
                setattr(msg, key, items)
            elif key == 'level':
                setattr(msg, key, bytes([value]))
            else:
                setattr(msg, key, value)
        return msg

    def plain(msg):
        if hasattr(msg, 'get_fields_and_field_types'):
            return {k: plain(getattr(msg, k)) for k in msg.get_fields_and_field_types()}
        if isinstance(msg, bytes):
            return msg[0]
        if isinstance(msg, (list, tuple)) or type(msg).__name__ == 'array':
            return [plain(v) for v in msg]
        return msg

    classes = {'sensor_msgs/msg/JointState': JointState,
               'std_msgs/msg/Float64MultiArray': Float64MultiArray,
               'rosgraph_msgs/msg/Clock': Clock,
               'diagnostic_msgs/msg/DiagnosticArray': DiagnosticArray}
    out = []
    for case in json.load(sys.stdin):
        cls = classes[case['type']]
        rclpy_bytes = ser.serialize_message(fill(cls(), case['message']))
        decoded = ser.deserialize_message(bytes.fromhex(case['ours']), cls)
        out.append({'rclpy': rclpy_bytes.hex(), 'decoded_ours': plain(decoded)})
    json.dump(out, sys.stdout)
""")


def _joint_state_layout(data):
    """Walk a JointState CDR buffer independently; return (padding offsets, payload length)."""
    padding = []
    offset = 4

    def align(size):
        nonlocal offset
        while (offset - 4) % size:
            padding.append(offset)
            offset += 1

    def u32():
        nonlocal offset
        align(4)
        value = struct.unpack_from('<I', data, offset)[0]
        offset += 4
        return value

    def string():
        nonlocal offset
        length = u32()
        offset += length

    u32()
    u32()
    string()
    for _ in range(u32()):
        string()
    for _ in range(3):
        count = u32()
        if count:
            align(8)
            offset += 8 * count
    return padding, offset


def _rclpy_round_trip(cases):
    try:
        result = subprocess.run([sys.executable, '-c', RCLPY_SCRIPT], input=json.dumps(cases),
                                capture_output=True, text=True, env=ros_env(DOMAINS[0]),
                                timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        pytest.skip(f'cannot run rclpy subprocess: {exc}')
    if result.returncode != 0:
        if 'ModuleNotFoundError' in result.stderr or 'ImportError' in result.stderr:
            pytest.skip('rclpy (or the message packages) is not importable: '
                        + result.stderr.strip().splitlines()[-1])
        raise AssertionError(result.stderr)
    return json.loads(result.stdout)


JOINT_STATE_CASES = [
    JOINT_STATE,
    {},
    {'header': {'stamp': {'sec': -5, 'nanosec': 7}, 'frame_id': 'abc'},
     'name': ['a', 'bb', 'ccc', 'dddd', 'eeeee', 'ffffff'],
     'position': [float(i) / 3 for i in range(6)], 'velocity': [1e300, -1e-300, 0.0, 2.0, 3.0,
                                                                4.0],
     'effort': []},
    {'name': ['x'], 'position': [], 'velocity': [1.0], 'effort': [2.0, 3.0]},
]


def test_joint_state_cdr_is_byte_identical_to_rclpy():
    """Our JointState CDR equals rclpy.serialization.serialize_message's on every data byte.

    rclpy (Fast-CDR) leaves alignment padding uninitialised and returns the
    buffer at its estimated size, so padding bytes and the slack after the
    payload are excluded; everything else (header, lengths, strings, doubles,
    alignment positions, payload length) must match exactly, our padding must
    be zero, and rclpy must deserialize our bytes back to the same message.
    """
    serializer = CdrSerializer('sensor_msgs/msg/JointState')
    ours = [serializer.serialize(case) for case in JOINT_STATE_CASES]
    results = _rclpy_round_trip([
        {'type': 'sensor_msgs/msg/JointState', 'message': case, 'ours': data.hex()}
        for case, data in zip(JOINT_STATE_CASES, ours)])
    for case, data, result in zip(JOINT_STATE_CASES, ours, results):
        theirs = bytearray.fromhex(result['rclpy'])
        padding, length = _joint_state_layout(theirs)
        assert len(data) == length <= len(theirs)
        for offset in padding:
            theirs[offset] = 0
        assert data == bytes(theirs[:length])
        expected = plain(case)
        decoded = result['decoded_ours']
        for key in ('name', 'position', 'velocity', 'effort'):
            assert decoded[key] == expected.get(key, [])


@pytest.mark.parametrize('type_name', sorted(set(SAMPLES) - {'sensor_msgs/msg/JointState'}))
def test_rclpy_deserializes_our_cdr_to_the_same_message(type_name):
    """The rclpy decoder turns our Float64MultiArray, Clock, DiagnosticArray into the input."""
    data = CdrSerializer(type_name).serialize(SAMPLES[type_name])
    result = _rclpy_round_trip([{'type': type_name, 'message': SAMPLES[type_name],
                                 'ours': data.hex()}])[0]
    assert result['decoded_ours'] == SAMPLES[type_name]
    assert len(bytes.fromhex(result['rclpy'])) >= len(data)


# -- bag layout -----------------------------------------------------------------------------


def test_round_trip_of_every_recorded_type(tmp_path):
    """Messages written with write_message() decode back equal, in order, on their topics."""
    write_sample_bag(tmp_path / 'bag', repeats=2)
    records = list(read_bag(tmp_path / 'bag'))
    assert [topic for topic, _, _ in records] == list(TOPICS) * 2
    for topic, _, message in records:
        assert plain(message) == SAMPLES[TOPICS[topic]]
    times = [time_ns for _, time_ns, _ in records]
    assert times == sorted(times) and len(set(times)) == len(times)


def test_metadata_counts_match_the_mcap_statistics(tmp_path):
    """metadata.yaml's total, per-topic and per-file counts and times equal the MCAP summary."""
    writer = write_sample_bag(tmp_path / 'bag', repeats=5, chunk_size_bytes=300)
    info = bag_info(tmp_path / 'bag')
    assert info == writer.metadata
    with open(writer.mcap_path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    stats = summary.statistics
    assert info.message_count == stats.message_count == 20
    assert stats.chunk_count > 1
    by_topic = {summary.channels[cid].topic: n for cid, n in stats.channel_message_counts.items()}
    assert info.topic_message_counts == by_topic
    assert info.starting_time_ns == stats.message_start_time
    assert info.duration_ns == stats.message_end_time - stats.message_start_time
    assert info.files[0].message_count == stats.message_count
    assert (info.files[0].starting_time_ns, info.files[0].duration_ns) == (
        info.starting_time_ns, info.duration_ns)


def test_metadata_yaml_has_every_version_9_field(tmp_path):
    """metadata.yaml holds every field rosbag2 Jazzy's decoder reads, with rosbag2's types."""
    writer = write_sample_bag(tmp_path / 'my_run', custom_data={'scenario': 'fig6-5'})
    with open(tmp_path / 'my_run' / 'metadata.yaml', encoding='utf-8') as stream:
        document = yaml.safe_load(stream)
    assert list(document) == ['rosbag2_bagfile_information']
    info = document['rosbag2_bagfile_information']
    assert list(info) == ['version', 'storage_identifier', 'duration', 'starting_time',
                          'message_count', 'topics_with_message_count', 'compression_format',
                          'compression_mode', 'relative_file_paths', 'files', 'custom_data',
                          'ros_distro']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert isinstance(info['duration']['nanoseconds'], int)
    assert isinstance(info['starting_time']['nanoseconds_since_epoch'], int)
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    assert info['relative_file_paths'] == ['my_run_0.mcap']
    assert os.path.isfile(tmp_path / 'my_run' / 'my_run_0.mcap')
    assert info['custom_data'] == {'scenario': 'fig6-5'}
    assert [f['path'] for f in info['files']] == ['my_run_0.mcap']
    assert set(info['files'][0]) == {'path', 'starting_time', 'duration', 'message_count'}
    assert [t['topic_metadata']['name'] for t in info['topics_with_message_count']] == list(TOPICS)
    for entry in info['topics_with_message_count']:
        topic = entry['topic_metadata']
        assert list(topic) == ['name', 'type', 'serialization_format', 'offered_qos_profiles',
                               'type_description_hash']
        assert topic['type'] == TOPICS[topic['name']]
        assert topic['serialization_format'] == 'cdr'
        assert topic['type_description_hash'].startswith('RIHS01_')
        assert isinstance(entry['message_count'], int)
        (qos,) = topic['offered_qos_profiles']
        assert qos == QosProfile().to_dict()
        assert qos['history'] == 'keep_last' and qos['reliability'] == 'reliable'
        assert qos['deadline'] == {'sec': 9223372036, 'nsec': 854775807}
    assert writer.metadata.message_count == sum(
        e['message_count'] for e in info['topics_with_message_count'])


GOLDEN_METADATA = """\
rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 2500
  starting_time:
    nanoseconds_since_epoch: 1000
  message_count: 2
  topics_with_message_count:
    - topic_metadata:
        name: /clock
        type: rosgraph_msgs/msg/Clock
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 1
            reliability: best_effort
            durability: transient_local
            deadline:
              sec: 0
              nsec: 0
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: ""
      message_count: 2
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - golden_0.mcap
  files:
    - path: golden_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1000
      duration:
        nanoseconds: 2500
      message_count: 2
  custom_data: ~
  ros_distro: jazzy"""


def test_metadata_text_is_formatted_like_rosbag2(tmp_path):
    """The metadata.yaml text is exactly what rosbag2 Jazzy's yaml-cpp emitter writes."""
    qos = QosProfile(depth=1, reliability='best_effort', durability='transient_local',
                     deadline_ns=0)
    with Rosbag2Writer(tmp_path / 'golden') as writer:
        writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock', qos=qos, type_hash='')
        writer.write_message('/clock', CLOCK, 3500)
        writer.write_message('/clock', CLOCK, 1000)
    with open(tmp_path / 'golden' / 'metadata.yaml', encoding='utf-8') as stream:
        assert stream.read() == GOLDEN_METADATA


def test_mcap_follows_the_ros2_profile(tmp_path):
    """Header profile ros2; schemas ros2msg with the full definition; channels cdr + QoS YAML."""
    writer = write_sample_bag(tmp_path / 'bag', repeats=1)
    with open(writer.mcap_path, 'rb') as stream:
        reader = make_reader(stream)
        header = reader.get_header()
        summary = reader.get_summary()
    assert header.profile == 'ros2' and 'takegaki_control' in header.library
    assert {s.name for s in summary.schemas.values()} == set(TOPICS.values())
    for schema in summary.schemas.values():
        assert schema.encoding == 'ros2msg'
        assert schema.data.decode() == message_definition(schema.name)
    assert [c.topic for c in summary.channels.values()] == list(TOPICS)
    for channel in summary.channels.values():
        assert channel.message_encoding == 'cdr'
        assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
        profiles = yaml.safe_load(channel.metadata['offered_qos_profiles'])
        assert profiles == [QosProfile().to_dict()]
        assert not channel.metadata['offered_qos_profiles'].endswith('\n')
        assert channel.metadata['topic_type_hash'].startswith('RIHS01_')


def test_qos_from_dicts_and_rclpy_like_profiles(tmp_path):
    """A QoS given as dicts or rclpy-like objects (enum .name, .nanoseconds) is recorded."""
    rclpy_like = types.SimpleNamespace(
        history=types.SimpleNamespace(name='UNKNOWN'), depth=0,
        reliability=types.SimpleNamespace(name='BEST_EFFORT'),
        durability=types.SimpleNamespace(name='VOLATILE'),
        deadline=types.SimpleNamespace(nanoseconds=DURATION_INFINITE_NS),
        lifespan=types.SimpleNamespace(nanoseconds=1_500_000_000),
        liveliness=types.SimpleNamespace(name='AUTOMATIC'),
        liveliness_lease_duration=types.SimpleNamespace(nanoseconds=DURATION_INFINITE_NS),
        avoid_ros_namespace_conventions=False)
    with Rosbag2Writer(tmp_path / 'bag') as writer:
        writer.add_topic('/a', 'rosgraph_msgs/msg/Clock', qos=rclpy_like)
        writer.add_topic('/b', 'rosgraph_msgs/msg/Clock', qos=[{'depth': 5}, {'depth': 7}])
    info = bag_info(tmp_path / 'bag')
    (profile,) = info.topic('/a').offered_qos_profiles
    assert profile.history == 'unknown' and profile.reliability == 'best_effort'
    assert profile.to_dict()['lifespan'] == {'sec': 1, 'nsec': 500_000_000}
    assert [p.depth for p in info.topic('/b').offered_qos_profiles] == [5, 7]
    with pytest.raises(ConfigError):
        QosProfile(reliability='sometimes')


def test_small_chunks_and_flush_bound_what_a_kill_can_lose(tmp_path):
    """Chunks close at the size limit; after flush() everything written is on disk and readable."""
    writer = Rosbag2Writer(tmp_path / 'bag', chunk_size_bytes=1024, chunk_interval_s=None)
    writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    for i in range(100):
        writer.write_message('/joint_states', JOINT_STATE, 1000 + i)
    writer.flush()
    on_disk = sum(1 for _ in read_bag(tmp_path / 'bag'))  # no footer yet: scanned
    assert on_disk == 100
    writer.close()
    with open(writer.mcap_path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary.statistics.chunk_count >= 10
    record = len(writer.serializer('/joint_states').serialize(JOINT_STATE)) + 31
    for index in summary.chunk_indexes[1:]:  # the first one also holds the schema
        assert index.uncompressed_size <= 1024 + record


@pytest.mark.parametrize('compression, module', [('lz4', 'lz4'), ('zstd', 'zstandard')])
def test_compressed_chunks_round_trip(tmp_path, compression, module):
    """A bag with lz4- or zstd-compressed chunks reads back the same messages."""
    pytest.importorskip(module, reason=f'{module} not installed')
    write_sample_bag(tmp_path / 'bag', repeats=2, compression=compression)
    records = list(read_bag(tmp_path / 'bag'))
    assert len(records) == 8
    assert all(plain(m) == SAMPLES[TOPICS[t]] for t, _, m in records)


def test_unavailable_compression_leaves_no_file(tmp_path, monkeypatch):
    """Asking for a compressor that is not installed fails cleanly and the dir stays usable."""
    import mcap.writer
    monkeypatch.setattr(mcap.writer, 'zstandard', None)
    with pytest.raises(ConfigError):
        Rosbag2Writer(tmp_path / 'bag', compression='zstd')
    assert os.listdir(tmp_path / 'bag') == []
    Rosbag2Writer(tmp_path / 'bag').close()


def test_raw_write_keeps_the_bytes(tmp_path):
    """write() stores already-serialized CDR untouched, with its publish time."""
    payload = CdrSerializer('rosgraph_msgs/msg/Clock').serialize(CLOCK)
    with Rosbag2Writer(tmp_path / 'bag') as writer:
        writer.add_topic('/clock', 'rosgraph_msgs/Clock')
        writer.write('/clock', payload, 2000, publish_time_ns=1500)
    with open(writer.mcap_path, 'rb') as stream:
        ((_, channel, message),) = list(make_reader(stream).iter_messages())
    assert (channel.topic, message.data, message.log_time, message.publish_time) == (
        '/clock', payload, 2000, 1500)


def test_misuse_is_rejected_with_reasons(tmp_path):
    """Unknown topics, conflicting types, reuse of a bag dir and writes after close are errors."""
    writer = Rosbag2Writer(tmp_path / 'bag')
    writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    assert writer.add_topic('/clock', 'rosgraph_msgs/Clock') == writer.add_topic(
        '/clock', 'rosgraph_msgs/msg/Clock')
    with pytest.raises(ConfigError):
        writer.add_topic('/clock', 'std_msgs/msg/Float64MultiArray')
    with pytest.raises(InputError):
        writer.write('/undeclared', b'\x00\x01\x00\x00', 1)
    with pytest.raises(InputError):
        writer.write_message('/clock', {'clock': {'sec': 'soon'}}, 1)
    for bad_time in (-1, 1.5, 2 ** 64, None, True):
        with pytest.raises(InputError):
            writer.write_message('/clock', CLOCK, bad_time)
    with pytest.raises(InputError):
        writer.write('/clock', 'not bytes', 1)
    writer.write_message('/clock', CLOCK, np.int64(7), publish_time_ns=np.uint64(6))
    assert writer.message_count == 1
    first = writer.close()
    assert writer.close() is first and writer.closed
    assert [t for _, t, _ in read_bag(tmp_path / 'bag')] == [7]
    with pytest.raises(InputError):
        writer.write_message('/clock', CLOCK, 2)
    with pytest.raises(ConfigError):
        Rosbag2Writer(tmp_path / 'bag')
    for bad in ({'chunk_size_bytes': 0}, {'compression': 'brotli'}, {'chunk_interval_s': -1},
                {'custom_data': {'a': 1}}):
        with pytest.raises((ConfigError, ConfigTypeError)):
            Rosbag2Writer(tmp_path / f'bad{len(os.listdir(tmp_path))}', **bad)


def test_exception_inside_with_block_still_leaves_a_valid_bag(tmp_path):
    """Leaving the with block by an exception closes the bag and keeps what was written."""
    with pytest.raises(RuntimeError):
        with Rosbag2Writer(tmp_path / 'bag') as writer:
            writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
            writer.write_message('/clock', CLOCK, 5)
            raise RuntimeError('boom')
    assert bag_info(tmp_path / 'bag').message_count == 1
    assert len(list(read_bag(tmp_path / 'bag'))) == 1


def test_rosbags_reads_the_bag(tmp_path):
    """The rosbags rosbag2 reader opens the bag and decodes every message (if installed)."""
    rosbag2 = pytest.importorskip('rosbags.rosbag2', reason='rosbags not installed')
    typesys = pytest.importorskip('rosbags.typesys')
    store = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
    write_sample_bag(tmp_path / 'bag', repeats=2)
    with rosbag2.Reader(tmp_path / 'bag') as reader:
        assert reader.message_count == 8
        assert {c.topic: c.msgtype for c in reader.connections} == TOPICS
        for connection in reader.connections:
            assert connection.msgcount == 2
            (qos,) = connection.ext.offered_qos_profiles
            assert qos.depth == 10
            assert connection.digest.startswith('RIHS01_')
        for connection, _, data in reader.messages():
            message = store.deserialize_cdr(data, connection.msgtype)
            assert bytes(store.serialize_cdr(message, connection.msgtype)) == bytes(data)


def _rosbag2_records(mcap_path):
    with open(mcap_path, 'rb') as stream:
        return [record for record in make_reader(stream).iter_metadata()
                if record.name == 'rosbag2']


def test_mcap_holds_the_rosbag2_metadata_record(tmp_path):
    """At close the MCAP gets rosbag2's record 'rosbag2': serialized_metadata = metadata.yaml."""
    writer = write_sample_bag(tmp_path / 'bag', custom_data={'run': 'a=b'})
    (record,) = _rosbag2_records(writer.mcap_path)
    assert set(record.metadata) == {'serialized_metadata'}
    embedded = yaml.safe_load(record.metadata['serialized_metadata'])
    with open(tmp_path / 'bag' / 'metadata.yaml', encoding='utf-8') as stream:
        on_disk = yaml.safe_load(stream)['rosbag2_bagfile_information']
    assert embedded == on_disk
    assert embedded['version'] == 9 and embedded['message_count'] == 12
    assert embedded['custom_data'] == {'run': 'a=b'}


def test_bag_without_metadata_yaml_reads_as_version_9(tmp_path):
    """metadata.yaml deleted: bag_info gives the embedded metadata, read_bag the same messages."""
    bag_dir = tmp_path / 'bag'
    writer = write_sample_bag(bag_dir, custom_data={'takegaki_control.mode': 'lockstep'})
    before = list(read_bag(bag_dir, raw=True))
    os.remove(bag_dir / 'metadata.yaml')
    info = bag_info(bag_dir)
    assert info.version == 9 and info.ros_distro == 'jazzy'
    assert info.to_yaml() == writer.metadata.to_yaml()
    assert info.custom_data == {'takegaki_control.mode': 'lockstep'}
    assert list(read_bag(bag_dir, raw=True)) == before


def test_recover_restores_a_lost_metadata_yaml_that_rosbags_reads(tmp_path):
    """recover_bag writes back the embedded metadata.yaml, byte for byte; rosbags then reads it."""
    rosbag2 = pytest.importorskip('rosbags.rosbag2', reason='rosbags not installed')
    bag_dir = tmp_path / 'bag'
    write_sample_bag(bag_dir, repeats=2, custom_data={'key': 'value'})
    original = (bag_dir / 'metadata.yaml').read_text()
    os.remove(bag_dir / 'metadata.yaml')
    assert recover_bag(bag_dir) == 8
    assert (bag_dir / 'metadata.yaml').read_text() == original
    with rosbag2.Reader(bag_dir) as reader:
        assert reader.message_count == 8
        assert reader.storage.metadata.custom == {'key': 'value'}
        assert reader.ros_distro == 'jazzy'
        assert {c.topic: c.msgtype for c in reader.connections} == TOPICS


def test_embedded_metadata_of_a_rosbags_bag_is_read(tmp_path):
    """A bag written by rosbags (which embeds the same record) reads without metadata.yaml."""
    rosbag2 = pytest.importorskip('rosbags.rosbag2', reason='rosbags not installed')
    typesys = pytest.importorskip('rosbags.typesys')
    store = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
    bag_dir = tmp_path / 'rosbags_bag'
    clock = store.types['rosgraph_msgs/msg/Clock']
    time_type = store.types['builtin_interfaces/msg/Time']
    with rosbag2.Writer(bag_dir, version=9, storage_plugin=rosbag2.StoragePlugin.MCAP) as writer:
        connection = writer.add_connection('/clock', clock.__msgtype__, typestore=store)
        for index in range(3):
            message = clock(clock=time_type(sec=index, nanosec=0))
            writer.write(connection, index, store.serialize_cdr(message, clock.__msgtype__))
    os.remove(bag_dir / 'metadata.yaml')
    info = bag_info(bag_dir)
    assert info.version == 9
    assert info.topic_message_counts == {'/clock': 3}
    assert [t for t, _, _ in read_bag(bag_dir)] == ['/clock'] * 3


def test_bag_package_imports_without_rclpy():
    """Importing takegaki_control.bag (and writing a message) never imports rclpy."""
    code = ('import sys, tempfile, os\n'
            'import takegaki_control.bag as bag\n'
            'd = os.path.join(tempfile.mkdtemp(), "b")\n'
            'with bag.Rosbag2Writer(d) as w:\n'
            '    w.add_topic("/clock", "rosgraph_msgs/msg/Clock")\n'
            '    w.write_message("/clock", {}, 1)\n'
            'list(bag.read_bag(d))\n'
            'assert "rclpy" not in sys.modules, "rclpy imported"\n')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            env=ros_env(DOMAINS[1]), timeout=120)
    assert result.returncode == 0, result.stderr
