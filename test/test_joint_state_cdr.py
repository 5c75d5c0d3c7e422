"""Tests of takegaki_control.ros.joint_state_cdr: JointStates read from their CDR bytes.

The reference is rclpy's own serialization (``serialize_message`` /
``deserialize_message``, rmw_fastrtps), so no DDS traffic is needed.
"""

import struct

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from takegaki_control.bag.cdr import CdrSerializer
from takegaki_control.errors import InputError
from takegaki_control.ros.joint_state_cdr import JointStateDecoder
from takegaki_control.ros.serialized_message import SerializedMessage

#: Names of 1 to 4 UTF-8 bytes per character, so string lengths cover every alignment.
ALPHABET = list('abcxyz_019') + ['é', 'ж', '関', '節', '🤖']


def _message(rng, names=None):
    """A JointState of random lengths (0..8), frame_id, stamp and values."""
    if names is None:
        names = [''.join(rng.choice(ALPHABET, size=rng.integers(0, 9)))
                 for _ in range(rng.integers(0, 9))]
    message = JointState(name=list(names))
    message.header.frame_id = ''.join(rng.choice(ALPHABET, size=rng.integers(0, 10)))
    message.header.stamp.sec = int(rng.integers(-2**31, 2**31))
    message.header.stamp.nanosec = int(rng.integers(0, 2**32))
    for field in ('position', 'velocity', 'effort'):
        values = rng.normal(scale=1e3, size=rng.integers(0, 9))
        if values.size and rng.random() < 0.2:
            values[rng.integers(values.size)] = rng.choice([np.nan, np.inf, -np.inf, -0.0])
        setattr(message, field, values.tolist())
    return message


def _assert_same(decoded, data):
    """``decoded`` holds what deserialize_message reads from ``data``, bit for bit."""
    reference = deserialize_message(data, JointState)
    assert decoded.stamp == (reference.header.stamp.sec, reference.header.stamp.nanosec)
    assert decoded.stamp.sec == reference.header.stamp.sec
    assert decoded.stamp.nanosec == reference.header.stamp.nanosec
    assert decoded.name == tuple(reference.name)
    for field in ('position', 'velocity', 'effort'):
        values = getattr(decoded, field)
        expected = np.array(getattr(reference, field), dtype=np.float64)
        assert values.dtype == np.float64 and values.shape == expected.shape, field
        assert values.tobytes() == expected.tobytes(), field


def test_random_joint_states_decode_as_rclpy_deserializes_them():
    """600 JointStates (0..8 names, unicode, any frame_id length, empty arrays) match rclpy.

    Each is read as rclpy serializes it and as the project's CdrSerializer does
    (zero padding). The names repeat or change from one message to the next, as
    in a stream, so the decoder's cached name section is both reused and replaced.
    """
    rng = np.random.default_rng(12)
    serializer = CdrSerializer('sensor_msgs/msg/JointState')
    decoders = {'rclpy': JointStateDecoder(), 'zero padding': JointStateDecoder()}
    previous, reused = None, 0
    for _ in range(600):
        reuse = previous is not None and rng.random() < 0.5
        message = _message(rng, names=list(previous.name) if reuse else None)
        data = serialize_message(message)
        _assert_same(decoders['rclpy'].decode(data), data)
        data = serializer(message)
        decoded = decoders['zero padding'].decode(data)
        _assert_same(decoded, data)
        reused += reuse and decoded.name is previous.name
        previous = decoded
    assert reused > 200  # the cache was used


def test_a_repeated_name_section_reuses_the_decoded_names():
    """A name section of the same bytes returns the last name tuple; other names decode anew.

    rmw does not zero CDR padding, so the stream is written as the nodes publish,
    from one serialized template (SerializedMessage), and with the zero padding
    of the project's CdrSerializer, where a frame_id of another length moves
    the name section in the bytes.
    """
    decoder = JointStateDecoder()
    template = SerializedMessage(JointState(name=['j1', 'j2'], position=[1.0, 2.0]),
                                 ('position',))
    first = decoder.decode(template.data())
    template.views['position'][:] = (3.0, 4.0)
    template.set_stamp(5, 6)
    second = decoder.decode(template.data())
    assert second.name is first.name
    assert list(second.position) == [3.0, 4.0] and second.stamp == (5, 6)
    serializer = CdrSerializer('sensor_msgs/msg/JointState')
    first = decoder.decode(serializer(JointState(name=['j1', 'j2'], position=[1.0, 2.0])))
    moved = JointState(name=['j1', 'j2'], position=[3.0, 4.0])
    moved.header.frame_id = 'base_link'
    data = serializer(moved)
    second = decoder.decode(data)
    assert second.name is first.name
    _assert_same(second, data)
    for names in (['j1', 'j3'], ['j1', 'j2', 'j3'], ['j1'], [], ['j1', 'j2']):
        data = serializer(JointState(name=names, effort=[0.5] * len(names)))
        decoded = decoder.decode(data)
        assert decoded.name == tuple(names)
        _assert_same(decoded, data)


def test_decoded_arrays_are_read_only_and_never_alias_a_mutable_buffer():
    """Arrays from bytes cannot be written; from a bytearray, later writes do not reach them."""
    data = serialize_message(JointState(name=['a'], position=[1.5], velocity=[2.5]))
    decoded = JointStateDecoder().decode(data)
    for values in (decoded.position, decoded.velocity, decoded.effort):
        assert not values.flags.writeable
    with pytest.raises(ValueError):
        decoded.position[0] = 0.0
    buffer = bytearray(data)
    decoded = JointStateDecoder().decode(buffer)
    buffer[:] = bytes(len(buffer))
    assert decoded.position[0] == 1.5 and decoded.velocity[0] == 2.5


def test_every_truncation_is_rejected_or_only_cut_padding():
    """Each prefix of a message raises InputError or, if only padding was cut, decodes the same.

    The prefix one byte short of the last value always raises.
    """
    rng = np.random.default_rng(3)
    for _ in range(20):
        message = _message(rng)
        data = serialize_message(message)
        full = JointStateDecoder().decode(data)
        outcomes = []
        for end in range(len(data)):
            decoder = JointStateDecoder()
            try:
                decoded = decoder.decode(data[:end])
            except InputError as error:
                assert error.field == 'joint_states'
                assert 'not a serialized sensor_msgs/JointState' in error.reason
                outcomes.append(False)
                continue
            _assert_same(decoded, data)
            assert decoded.name == full.name
            outcomes.append(True)
        assert outcomes[0] is False
        assert outcomes == sorted(outcomes), 'a shorter prefix decoded where a longer failed'


def test_garbage_and_absurd_counts_are_rejected_with_input_errors_only():
    """Random bytes, counts of 2**32 - 1 and lengths past the end give InputError, nothing else."""
    rng = np.random.default_rng(5)
    decoder = JointStateDecoder('joint_commands')
    decoded = 0
    for _ in range(3000):
        data = b'\x00\x01\x00\x00' + rng.integers(0, 256, size=rng.integers(0, 80)).astype(
            np.uint8).tobytes()
        try:
            decoder.decode(data)
            decoded += 1
        except InputError as error:
            assert error.field == 'joint_commands'
    assert decoded < 3000
    header = b'\x00\x01\x00\x00' + struct.pack('<iII', 1, 2, 1) + b'\x00\x00\x00\x00'
    for tail in (struct.pack('<I', 2**32 - 1),  # names
                 struct.pack('<II', 1, 2**32 - 1) + b'ab',  # a name's length
                 struct.pack('<II', 0, 2**32 - 1) + bytes(64)):  # position count
        with pytest.raises(InputError, match='truncated'):
            decoder.decode(header + tail)


def test_big_endian_and_foreign_encapsulations_are_rejected_by_name():
    """A big-endian (00 00) or other encapsulation header is refused, naming it."""
    data = serialize_message(JointState(name=['a'], position=[1.0]))
    decoder = JointStateDecoder()
    with pytest.raises(InputError, match='big-endian encapsulation 00 00'):
        decoder.decode(b'\x00\x00' + data[2:])
    with pytest.raises(InputError, match='encapsulation 00 07'):
        decoder.decode(b'\x00\x07' + data[2:])
    with pytest.raises(InputError, match='no encapsulation header'):
        decoder.decode(b'\x00')
    assert decoder.decode(data[:2] + b'\x00\x03' + data[4:]).name == ('a',)  # options bytes


def test_names_that_are_not_utf8_and_non_bytes_are_input_errors():
    """A name of invalid UTF-8 and a message object instead of bytes raise InputError."""
    data = bytearray(serialize_message(JointState(name=['ab'], position=[1.0])))
    data[data.index(b'ab')] = 0xFF
    with pytest.raises(InputError, match='not UTF-8'):
        JointStateDecoder().decode(bytes(data))
    with pytest.raises(InputError, match='expected the serialized message as bytes'):
        JointStateDecoder().decode(JointState())
