"""Tests of takegaki_control.bag.message_definitions."""

import os
import sys

from mcap_ros2._dynamic import generate_dynamic
import pytest

from takegaki_control.bag import message_definitions as md
from takegaki_control.errors import ConfigError

SEPARATOR = '=' * 80

RECORDED_TYPES = (
    'sensor_msgs/msg/JointState',
    'std_msgs/msg/Float64MultiArray',
    'rosgraph_msgs/msg/Clock',
    'diagnostic_msgs/msg/DiagnosticArray',
    'rcl_interfaces/msg/ParameterEvent',
    'geometry_msgs/msg/WrenchStamped',
)

FALLBACK_FILES = (
    'sensor_msgs/JointState', 'std_msgs/Header', 'builtin_interfaces/Time',
    'builtin_interfaces/Duration', 'std_msgs/Float64MultiArray', 'std_msgs/MultiArrayLayout',
    'std_msgs/MultiArrayDimension', 'rosgraph_msgs/Clock', 'diagnostic_msgs/DiagnosticArray',
    'diagnostic_msgs/DiagnosticStatus', 'diagnostic_msgs/KeyValue',
    'rcl_interfaces/ParameterEvent', 'rcl_interfaces/Parameter',
    'rcl_interfaces/ParameterValue', 'rcl_interfaces/ParameterType',
    'geometry_msgs/WrenchStamped', 'geometry_msgs/Wrench', 'geometry_msgs/Vector3',
)


def _installed_share():
    share = os.path.join(sys.prefix, 'share')
    if os.path.isfile(os.path.join(share, 'sensor_msgs', 'msg', 'JointState.msg')):
        return share
    return None


def _msg_file_text(type_name):
    with open(md.message_definition_path(type_name), encoding='utf-8') as stream:
        return stream.read()


@pytest.fixture
def no_ros(monkeypatch, tmp_path):
    """Hide every ROS installation: only the shipped fallback copies remain."""
    monkeypatch.setenv('AMENT_PREFIX_PATH', '')
    monkeypatch.setattr(sys, 'prefix', str(tmp_path / 'no_prefix'))
    md.clear_caches()
    yield
    md.clear_caches()


@pytest.fixture(autouse=True)
def fresh_caches():
    """Every test starts and ends with empty definition caches."""
    md.clear_caches()
    yield
    md.clear_caches()


def _blocks(definition):
    """Split a complete definition into (MSG name or None, text) blocks."""
    parts = definition.split('\n' + SEPARATOR + '\n')
    blocks = [(None, parts[0])]
    for part in parts[1:]:
        header, _, text = part.partition('\n')
        assert header.startswith('MSG: ')
        blocks.append((header[len('MSG: '):], text))
    return blocks


def test_joint_state_definition_is_rosbag2_concatenation():
    """The JointState definition is its .msg, then Header and Time, each after a delimiter.

    The delimiter is a line of 80 '=' and a line 'MSG: pkg/Name', as in rosbag2.
    """
    expected = (_msg_file_text('sensor_msgs/JointState')
                + '\n' + SEPARATOR + '\nMSG: std_msgs/Header\n'
                + _msg_file_text('std_msgs/Header')
                + '\n' + SEPARATOR + '\nMSG: builtin_interfaces/Time\n'
                + _msg_file_text('builtin_interfaces/Time'))
    assert md.message_definition('sensor_msgs/msg/JointState') == expected


def test_nested_names_have_no_msg_infix_and_each_type_appears_once():
    """Nested types are named pkg/Name (no /msg/), in rosbag2's sorted depth-first order, once."""
    names = [name for name, _ in _blocks(md.message_definition(
        'diagnostic_msgs/msg/DiagnosticArray'))]
    assert names == [None, 'diagnostic_msgs/DiagnosticStatus', 'diagnostic_msgs/KeyValue',
                     'std_msgs/Header', 'builtin_interfaces/Time']
    names = [name for name, _ in _blocks(md.message_definition(
        'rcl_interfaces/msg/ParameterEvent'))]
    assert names == [None, 'builtin_interfaces/Time', 'rcl_interfaces/Parameter',
                     'rcl_interfaces/ParameterValue']
    for type_name in RECORDED_TYPES:
        names = [name for name, _ in _blocks(md.message_definition(type_name))[1:]]
        assert all('/msg/' not in name for name in names)
        assert len(names) == len(set(names))


@pytest.mark.parametrize('type_name', RECORDED_TYPES)
def test_definitions_parse_with_mcap_ros2(type_name):
    """mcap_ros2's dynamic decoder builds a decoder for every recorded type's definition."""
    decoders = generate_dynamic(type_name, md.message_definition(type_name))
    assert type_name in decoders


@pytest.mark.parametrize('type_name', RECORDED_TYPES)
def test_definitions_parse_with_rosbags(type_name):
    """The rosbags type system parses every definition (when rosbags is installed)."""
    typesys = pytest.importorskip('rosbags.typesys', reason='rosbags not installed')
    types = typesys.get_types_from_msg(md.message_definition(type_name), type_name)
    assert type_name in types


def test_short_and_long_names_are_equivalent_and_cached():
    """'pkg/Name' and 'pkg/msg/Name' give the same text; repeated calls return the cached one."""
    first = md.message_definition('sensor_msgs/msg/JointState')
    assert md.message_definition('sensor_msgs/JointState') is first
    assert md.message_definition('sensor_msgs/msg/JointState') is first
    assert md.canonical_type_name('sensor_msgs/JointState') == 'sensor_msgs/msg/JointState'


@pytest.mark.parametrize('bad', ['JointState', 'sensor_msgs/srv/JointState', '', 3,
                                 'sensor_msgs/msg/Joint State', 'a/b/c/d'])
def test_malformed_type_names_are_rejected(bad):
    """A name that is not pkg/[msg/]Name raises ConfigError naming the field."""
    with pytest.raises(ConfigError) as info:
        md.message_definition(bad)
    assert info.value.field == 'type_name'


def test_unknown_type_is_rejected():
    """A type with no .msg anywhere raises ConfigError."""
    with pytest.raises(ConfigError):
        md.message_definition('no_such_msgs/msg/Nothing')


@pytest.mark.parametrize('type_name', RECORDED_TYPES)
def test_fallback_gives_the_same_definitions_without_ros(no_ros, type_name):
    """With no ROS prefix at all, the shipped copies give every recorded type's definition."""
    text = md.message_definition(type_name)
    assert md.message_definition_path(type_name).startswith(md._FALLBACK_DIR)
    md.clear_caches()
    share = _installed_share()
    if share is not None:
        os.environ['AMENT_PREFIX_PATH'] = os.path.dirname(share)
        assert md.message_definition(type_name) == text


def test_fallback_copies_are_verbatim():
    """Every shipped .msg is byte-identical to the installed ROS Jazzy file."""
    share = _installed_share()
    if share is None:
        pytest.skip('no installed ROS message packages to compare with')
    for entry in FALLBACK_FILES:
        package, name = entry.split('/')
        shipped = os.path.join(md._FALLBACK_DIR, package, name + '.msg')
        installed = os.path.join(share, package, 'msg', name + '.msg')
        with open(shipped, 'rb') as a, open(installed, 'rb') as b:
            assert a.read() == b.read(), entry
    with open(os.path.join(md._FALLBACK_DIR, 'NOTICE'), encoding='utf-8') as stream:
        assert 'Apache License' in stream.read()


def test_ament_prefix_path_takes_precedence(monkeypatch, tmp_path):
    """A definition under an AMENT_PREFIX_PATH prefix wins over sys.prefix and the fallback."""
    msg_dir = tmp_path / 'share' / 'rosgraph_msgs' / 'msg'
    msg_dir.mkdir(parents=True)
    (msg_dir / 'Clock.msg').write_text('# overlay\nbuiltin_interfaces/Time clock\n')
    monkeypatch.setenv('AMENT_PREFIX_PATH', os.pathsep.join([str(tmp_path), '/nonexistent']))
    md.clear_caches()
    text = md.message_definition('rosgraph_msgs/msg/Clock')
    assert text.startswith('# overlay\nbuiltin_interfaces/Time clock\n\n' + SEPARATOR)


def test_type_hashes_match_the_rosidl_json_and_the_fallback_table(no_ros):
    """Type hashes are RIHS01 strings; the fallback table agrees with the installed .json files."""
    fallback = {t: md.type_description_hash(t) for t in RECORDED_TYPES}
    assert all(h.startswith('RIHS01_') and len(h) == 71 for h in fallback.values())
    share = _installed_share()
    if share is None:
        return
    os.environ['AMENT_PREFIX_PATH'] = os.path.dirname(share)
    md.clear_caches()
    for type_name, value in fallback.items():
        assert md.type_description_hash(type_name) == value
    assert md.type_description_hash('no_such_msgs/msg/Nothing') == ''
