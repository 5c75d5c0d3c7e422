"""A serialized ``sensor_msgs/JointState`` read from its CDR bytes: :class:`JointStateDecoder`.

The servo's state and crank subscriptions and the bridge's command
subscription take their messages raw (``create_subscription(..., raw=True)``:
the callback gets the serialized bytes) and read them here, instead of
rclpy's typed take, which converts every message from C to Python (its name
strings and arrays). Measured on this 2-core machine: a 4-joint JointState
costs about 30 us through ``rclpy.serialization.deserialize_message`` and a
few us here (``bench/bench_node_callbacks.py``).

The layout is what rmw_fastrtps writes (Fast-CDR, XCDR version 1, little
endian), as :mod:`takegaki_control.bag.cdr` encodes it: a 4-byte
encapsulation header ``00 01 <options>``, then ``header.stamp`` (int32 s,
uint32 ns), ``header.frame_id`` (uint32 length counting the NUL, the bytes),
``name`` (uint32 count, each string as above, 4-aligned), and ``position``,
``velocity``, ``effort`` (uint32 count, then float64 values 8-aligned
relative to the end of the encapsulation header; no padding when empty).
Padding and trailing bytes are not read (rmw does not zero them).

A stream repeats its names, so the decoder keeps the bytes of the last name
section: a message whose name section is those same bytes reuses the decoded
names without decoding a string. ``header.frame_id`` is skipped, not decoded.
"""

from collections import namedtuple
import struct

import numpy as np

from takegaki_control.errors import InputError

#: ``builtin_interfaces/Time`` as read: s (int32), ns (uint32).
Stamp = namedtuple('Stamp', ('sec', 'nanosec'))
#: The fields of a JointState the nodes read; the arrays are read-only float64.
JointStateFields = namedtuple('JointStateFields',
                              ('stamp', 'name', 'position', 'velocity', 'effort'))

#: Encapsulation identifier of little-endian plain CDR (the options bytes follow).
_CDR_LE = b'\x00\x01'
_BIG_ENDIAN_IDS = (b'\x00\x00', b'\x00\x02', b'\x00\x06', b'\x00\x08', b'\x00\x0a')
#: Offset of header.frame_id's characters: encapsulation, sec, nanosec, its length.
_FRAME_ID_START = 16
_STAMP_AND_FRAME_LENGTH = struct.Struct('<iII').unpack_from
_U32 = struct.Struct('<I').unpack_from
_FLOAT64 = np.dtype('<f8')
_EMPTY = np.empty(0, dtype=np.float64)
_EMPTY.flags.writeable = False
_tuple_new = tuple.__new__


class _Truncated(Exception):
    """The message ends inside ``part`` (which needs ``end`` bytes)."""

    def __init__(self, part, end):
        super().__init__(part, end)
        self.part = part
        self.end = end


def _float64s(data, offset, size, part):
    """Read one ``sequence<float64>`` at ``offset`` (4-aligned); return (values, next offset)."""
    (count,) = _U32(data, offset)
    offset += 4
    if not count:
        return _EMPTY, offset
    offset += (offset - 4) & 4  # 8-aligned relative to the end of the 4-byte header
    end = offset + 8 * count
    if end > size:
        raise _Truncated(f'{part} ({count} values)', end)
    return np.frombuffer(data, _FLOAT64, count, offset), end


def _strings(data, offset, size):
    """Read the ``name`` sequence at ``offset`` (4-aligned); return (names, end of the last)."""
    (count,) = _U32(data, offset)
    offset += 4
    if 4 * count > size - offset:  # each string takes at least its length field
        raise _Truncated(f'name ({count} strings)', offset + 4 * count)
    names = []
    for index in range(count):
        offset += -offset & 3
        (length,) = _U32(data, offset)
        offset += 4
        end = offset + length
        if end > size:
            raise _Truncated(f'name[{index}]', end)
        # Fast-CDR: the length counts a terminating NUL (a length of 0 is an empty string).
        names.append(data[offset:end - 1 if length and data[end - 1] == 0 else end].decode())
        offset = end
    return tuple(names), offset


class JointStateDecoder:
    """Reads serialized JointStates of one stream, the name decoding cached across messages.

    Args:
        field: Name of the input in a rejection (``joint_states``, ``joint_commands``).
    """

    def __init__(self, field='joint_states'):
        self.field = field
        self._name_bytes = None
        self._names = ()

    def decode(self, data):
        """Return the stamp, names and arrays of one serialized JointState.

        Args:
            data: The message's CDR bytes with their encapsulation header (what a
                raw subscription delivers). Arrays are views into ``bytes`` (immutable);
                any other buffer is copied first.

        Returns:
            JointStateFields: ``stamp`` (:class:`Stamp`), ``name`` (tuple of str),
            ``position``, ``velocity``, ``effort`` (read-only float64 arrays).

        Raises:
            InputError: ``data`` is not a little-endian CDR JointState (truncated,
                big-endian, a name not UTF-8, not bytes); ``field`` is :attr:`field`.
        """
        try:
            if type(data) is not bytes:
                data = bytes(data)
            size = len(data)
            if not data.startswith(_CDR_LE):
                raise self._rejection(data, self._encapsulation_reason(data))
            sec, nanosec, frame_length = _STAMP_AND_FRAME_LENGTH(data, 4)
            offset = _FRAME_ID_START + frame_length
            offset += -offset & 3
            cached = self._name_bytes
            if cached is not None and data.startswith(cached, offset):
                names = self._names
                offset += len(cached)
            else:
                names, end = _strings(data, offset, size)
                self._name_bytes = data[offset:end]
                self._names = names
                offset = end
            offset += -offset & 3  # each array ends 4-aligned: no padding between them
            position, offset = _float64s(data, offset, size, 'position')
            velocity, offset = _float64s(data, offset, size, 'velocity')
            effort, _ = _float64s(data, offset, size, 'effort')
        except _Truncated as truncated:
            raise self._rejection(data, f'truncated in {truncated.part}: needs '
                                        f'{truncated.end} bytes') from None
        except struct.error:
            raise self._rejection(data, 'truncated: the stamp, a count or a length lies past '
                                        'its end') from None
        except UnicodeDecodeError as error:
            raise self._rejection(data, f'a name is not UTF-8 ({error.reason})') from None
        except TypeError as error:
            raise InputError(self.field, type(data).__name__,
                             f'expected the serialized message as bytes ({error})') from None
        # tuple.__new__: the namedtuples without their Python-level __new__ (a third of the cost).
        return _tuple_new(JointStateFields,
                          (_tuple_new(Stamp, (sec, nanosec)), names, position, velocity, effort))

    def _rejection(self, data, reason):
        return InputError(self.field, f'{len(data)} bytes',
                          f'not a serialized sensor_msgs/JointState: {reason}')

    @staticmethod
    def _encapsulation_reason(data):
        identifier = data[:2]
        if identifier in _BIG_ENDIAN_IDS:
            return f'big-endian encapsulation {identifier.hex(" ")}; expected 00 01 (CDR_LE)'
        if len(identifier) < 2:
            return 'truncated: no encapsulation header'
        return f'encapsulation {identifier.hex(" ")}; expected 00 01 (CDR_LE)'
