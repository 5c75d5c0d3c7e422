"""Tests of takegaki_control.bag.rosbag2_reader: reading, bag_info and recovery."""

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap

from conftest import domain_range
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
import pytest
from takegaki_control.bag import bag_files, bag_info, BagMetadata, CdrSerializer
from takegaki_control.bag import read_bag, recover_bag, Rosbag2Writer
from takegaki_control.bag.rosbag2_reader import has_summary
from takegaki_control.errors import ConfigError
import yaml

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
T0 = 1_700_000_000_000_000_000


def joint_state(i):
    """A JointState whose content encodes its index."""
    return {'header': {'stamp': {'sec': i, 'nanosec': 0}, 'frame_id': 'base'},
            'name': ['j1', 'j2'], 'position': [i * 0.001, -i * 0.001], 'velocity': [],
            'effort': [float(i)]}


def write_bag(bag_dir, count=200, chunk_size_bytes=2048):
    """Record `count` JointStates (1 ms apart) and a Clock every 10 messages."""
    with Rosbag2Writer(bag_dir, chunk_size_bytes=chunk_size_bytes,
                       chunk_interval_s=None) as writer:
        writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        writer.add_topic('/never', 'std_msgs/msg/Float64MultiArray')
        for i in range(count):
            writer.write_message('/joint_states', joint_state(i), T0 + i * 1_000_000)
            if i % 10 == 0:
                writer.write_message('/clock', {'clock': {'sec': i}}, T0 + i * 1_000_000 + 1)
    return writer


def chunk_layout(mcap_path):
    """Return [(chunk end offset, [(topic, log_time)...], chunk start offset)] of an MCAP file."""
    with open(mcap_path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
        layout = []
        for index in summary.chunk_indexes:
            stream.seek(index.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(stream))
            messages = [(summary.channels[r.channel_id].topic, r.log_time)
                        for r in breakup_chunk(chunk) if isinstance(r, Message)]
            layout.append((index.chunk_start_offset + index.chunk_length, messages,
                           index.chunk_start_offset))
    return layout


def test_read_bag_yields_topic_time_and_decoded_message(tmp_path):
    """read_bag yields (topic, log_time_ns, message) in log-time order with attribute access."""
    write_bag(tmp_path / 'bag', count=30)
    records = list(read_bag(tmp_path / 'bag'))
    assert len(records) == 33
    times = [t for _, t, _ in records]
    assert times == sorted(times)
    joint = [(t, m) for topic, t, m in records if topic == '/joint_states']
    for i, (time_ns, message) in enumerate(joint):
        assert time_ns == T0 + i * 1_000_000
        assert message.header.stamp.sec == i and message.header.frame_id == 'base'
        assert message.name == ['j1', 'j2'] and message.effort == [float(i)]


def test_topic_filter_and_raw_mode(tmp_path):
    """A topic filter keeps only those topics; raw mode yields the exact CDR bytes written."""
    write_bag(tmp_path / 'bag', count=30)
    clocks = list(read_bag(tmp_path / 'bag', topics=['/clock']))
    assert [m.clock.sec for _, _, m in clocks] == [0, 10, 20]
    assert list(read_bag(tmp_path / 'bag', topics='/clock', raw=True))[0][2] == CdrSerializer(
        'rosgraph_msgs/msg/Clock').serialize({'clock': {'sec': 0}})


def test_bag_info_parses_what_the_writer_wrote(tmp_path):
    """bag_info returns the writer's metadata, including topics that got no message."""
    writer = write_bag(tmp_path / 'bag', count=30)
    info = bag_info(tmp_path / 'bag')
    assert info == writer.metadata
    assert info.topic_message_counts == {'/joint_states': 30, '/clock': 3, '/never': 0}
    assert info.topic('/never').type_name == 'std_msgs/msg/Float64MultiArray'
    assert BagMetadata.from_yaml(info.to_yaml()) == info


def test_bag_info_reads_a_version_8_metadata_file(tmp_path):
    """A version 8 metadata.yaml (QoS as a YAML string with rmw enum numbers) is understood."""
    qos_v8 = ('- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n'
              '    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n'
              '    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n'
              '    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false')
    text = textwrap.dedent("""\
        rosbag2_bagfile_information:
          version: 8
          storage_identifier: mcap
          duration:
            nanoseconds: 10
          starting_time:
            nanoseconds_since_epoch: 5
          message_count: 1
          topics_with_message_count:
            - topic_metadata:
                name: /chatter
                type: std_msgs/msg/String
                serialization_format: cdr
                offered_qos_profiles: QOS
                type_description_hash: RIHS01_x
              message_count: 1
          compression_format: ""
          compression_mode: ""
          relative_file_paths:
            - b_0.mcap
          files:
            - path: b_0.mcap
              starting_time:
                nanoseconds_since_epoch: 5
              duration:
                nanoseconds: 10
              message_count: 1
          custom_data: ~
          ros_distro: iron
        """).replace('QOS', json.dumps(qos_v8))
    (tmp_path / 'metadata.yaml').write_text(text)
    info = bag_info(tmp_path)
    (qos,) = info.topic('/chatter').offered_qos_profiles
    assert (qos.history, qos.reliability, qos.durability, qos.liveliness) == (
        'unknown', 'reliable', 'volatile', 'automatic')
    assert info.version == 8 and info.ros_distro == 'iron'


def test_missing_or_malformed_metadata_and_non_bags_are_rejected(tmp_path):
    """bag_info without metadata.yaml, bad YAML, and read_bag of a non-bag raise ConfigError."""
    with pytest.raises(ConfigError, match='recover_bag'):
        bag_info(tmp_path)
    (tmp_path / 'metadata.yaml').write_text('just: [a, list')
    with pytest.raises(ConfigError):
        bag_info(tmp_path)
    (tmp_path / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9}')
    with pytest.raises(ConfigError):
        bag_info(tmp_path)
    with pytest.raises(ConfigError):
        list(read_bag(tmp_path / 'nowhere'))
    empty = tmp_path / 'empty'
    empty.mkdir()
    with pytest.raises(ConfigError):
        list(read_bag(empty))


def _killed_copy(source_dir, target_dir, cut):
    """Copy a bag as a killed recorder leaves it: MCAP cut at `cut`, no metadata.yaml."""
    target_dir.mkdir()
    (name,) = [n for n in os.listdir(source_dir) if n.endswith('.mcap')]
    with open(source_dir / name, 'rb') as stream:
        data = stream.read(cut)
    target = target_dir / (target_dir.name + '_0.mcap')
    target.write_bytes(data)
    return target


@pytest.mark.parametrize('where', ['mid_chunk', 'chunk_boundary', 'record_header',
                                   'after_data_end'])
def test_truncated_bag_is_recovered_with_all_complete_chunks(tmp_path, where):
    """A bag cut anywhere keeps exactly the messages of its complete chunks, as a valid bag."""
    writer = write_bag(tmp_path / 'original', count=200)
    layout = chunk_layout(writer.mcap_path)
    assert len(layout) >= 5
    ends = [end for end, _, _ in layout]
    size = os.path.getsize(writer.mcap_path)
    cut = {'mid_chunk': (ends[2] + ends[3]) // 2, 'chunk_boundary': ends[3],
           'record_header': ends[3] + 4, 'after_data_end': size - 100}[where]
    expected = [m for end, messages, _ in layout if end <= cut for m in messages]
    if where == 'after_data_end':
        expected = [m for _, messages, _ in layout for m in messages]
    bag = tmp_path / 'killed'
    mcap_path = _killed_copy(tmp_path / 'original', bag, cut)
    assert not has_summary(mcap_path)
    # Readable as it is (file order), before any repair.
    assert [(t, ts) for t, ts, _ in read_bag(bag)] == expected

    kept = recover_bag(bag)

    assert kept == len(expected) > 0
    assert has_summary(mcap_path)
    assert [(t, ts) for t, ts, _ in read_bag(bag)] == expected
    info = bag_info(bag)
    assert info.message_count == kept == info.files[0].message_count
    counts = info.topic_message_counts
    assert counts['/joint_states'] == sum(1 for t, _ in expected if t == '/joint_states')
    assert counts.get('/clock', 0) == sum(1 for t, _ in expected if t == '/clock')
    assert info.topic('/joint_states').type_name == 'sensor_msgs/msg/JointState'
    assert info.topic('/joint_states').offered_qos_profiles == bag_info(
        tmp_path / 'original').topic('/joint_states').offered_qos_profiles
    assert info.starting_time_ns == expected[0][1]
    assert info.duration_ns == max(ts for _, ts in expected) - expected[0][1]
    for topic, _, message in read_bag(bag, topics=['/joint_states']):
        assert message.position == [message.header.stamp.sec * 0.001,
                                    -message.header.stamp.sec * 0.001]


def test_cut_inside_the_first_chunk_keeps_the_declared_topics(tmp_path):
    """With no complete chunk the recovered bag is valid and empty, not an error."""
    writer = write_bag(tmp_path / 'original', count=200)
    first_end = chunk_layout(writer.mcap_path)[0][0]
    bag = tmp_path / 'killed'
    _killed_copy(tmp_path / 'original', bag, first_end - 10)
    assert recover_bag(bag) == 0
    assert bag_info(bag).message_count == 0
    assert list(read_bag(bag)) == []


def test_corrupted_chunk_stops_recovery_at_the_last_good_chunk(tmp_path):
    """A chunk whose CRC does not match ends the recovered data before it."""
    writer = write_bag(tmp_path / 'original', count=200)
    layout = chunk_layout(writer.mcap_path)
    bag = tmp_path / 'killed'
    mcap_path = _killed_copy(tmp_path / 'original', bag, layout[4][0])
    data = bytearray(mcap_path.read_bytes())
    fourth_start, fourth_end = layout[3][2], layout[3][0]
    data[(fourth_start + fourth_end) // 2] ^= 0xFF  # inside the fourth chunk's records
    mcap_path.write_bytes(bytes(data))
    assert recover_bag(bag) == sum(len(messages) for _, messages, _ in layout[:3])


def test_recover_leaves_a_healthy_bag_untouched(tmp_path):
    """recover_bag on a closed bag keeps the MCAP bytes and regenerates equal metadata."""
    writer = write_bag(tmp_path / 'bag', count=50)
    before = open(writer.mcap_path, 'rb').read()
    original = bag_info(tmp_path / 'bag')
    os.remove(tmp_path / 'bag' / 'metadata.yaml')
    assert recover_bag(tmp_path / 'bag') == 55
    assert open(writer.mcap_path, 'rb').read() == before
    assert bag_info(tmp_path / 'bag') == original
    assert bag_files(tmp_path / 'bag') == [writer.mcap_path]


KILLED_RECORDER = textwrap.dedent("""
    import os, signal, sys
    from takegaki_control.bag import Rosbag2Writer
    writer = Rosbag2Writer(sys.argv[1], chunk_size_bytes=1 << 20, chunk_interval_s=None)
    writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    for i in range(int(sys.argv[2])):
        writer.write_message('/joint_states', {'header': {'stamp': {'sec': i}}}, 1000 + i)
    writer.flush()
    for i in range(50):  # still in memory when the process dies
        writer.write_message('/joint_states', {}, 10 ** 6 + i)
    os.kill(os.getpid(), signal.SIGKILL)
""")


def test_recorder_killed_with_sigkill_loses_only_the_unflushed_chunk(tmp_path):
    """A writer process killed by SIGKILL leaves a bag that recovers to every flushed message."""
    bag = tmp_path / 'killed'
    env = dict(os.environ, PYTHONPATH=REPO + os.pathsep + os.environ.get('PYTHONPATH', ''),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(domain_range(__file__)[0]))
    result = subprocess.run([sys.executable, '-c', KILLED_RECORDER, str(bag), '123'], env=env,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == -signal.SIGKILL, result.stderr
    assert not os.path.exists(bag / 'metadata.yaml')
    assert recover_bag(bag) == 123
    stamps = [m.header.stamp.sec for _, _, m in read_bag(bag)]
    assert stamps == list(range(123))
    with open(bag / 'metadata.yaml', encoding='utf-8') as stream:
        assert yaml.safe_load(stream)['rosbag2_bagfile_information']['message_count'] == 123


def test_recovered_bag_is_readable_by_rosbags(tmp_path):
    """The rosbags reader opens a recovered bag and agrees on its message count (if installed)."""
    rosbag2 = pytest.importorskip('rosbags.rosbag2', reason='rosbags not installed')
    writer = write_bag(tmp_path / 'original', count=200)
    layout = chunk_layout(writer.mcap_path)
    bag = tmp_path / 'killed'
    _killed_copy(tmp_path / 'original', bag, layout[3][0] + 7)
    kept = recover_bag(bag)
    with rosbag2.Reader(bag) as reader:
        assert reader.message_count == kept
        assert sum(1 for _ in reader.messages()) == kept
    shutil.rmtree(bag)
