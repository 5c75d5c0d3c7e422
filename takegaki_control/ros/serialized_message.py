"""A message published as pre-serialized CDR bytes: :class:`SerializedMessage`.

A node that publishes the same message layout every cycle (the same joint
names, arrays of the same lengths) serializes it once and then writes only
the stamp and the float64 arrays into that buffer; ``Publisher.publish``
takes the bytes as they are (``publish_raw``), skipping rclpy's conversion
of the Python message (its strings and arrays) to C and its serialization.
Measured on this 2-core machine (``bench/bench_servo_roundtrip.py
--publish-options``): a 4-joint ``JointState`` costs several times less CPU
per publish as bytes than as a message.

The offsets are found in the template's own serialization (marker values
written into each field, then searched for), so nothing here knows the CDR
layout rules; :meth:`SerializedMessage.message` deserializes the buffer back.
"""

import struct

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message

#: Marker stamps and the first float64 marker: values a real message never holds.
_MARKER_SEC, _MARKER_NANOSEC = 0x7E5A3C19, 0x3B9AC9F7
_MARKER_FLOAT = float.fromhex('0x1.5a3c19e7b2d4fp+1000')


def _field(message, path):
    for name in path.split('.'):
        message = getattr(message, name)
    return message


def _find_once(buffer, pattern, what):
    offset = buffer.find(pattern)
    if offset < 0 or buffer.find(pattern, offset + 1) >= 0:
        raise ValueError(f'cannot place {what} in the serialized template')
    return offset


class SerializedMessage:
    """A template message serialized once, its stamp and float64 arrays writable in place.

    Args:
        template: The message (its type's class instance) with every field of the
            published layout set: names, and each array of ``arrays`` at its length.
        arrays: Names of the float64 sequence fields to write (e.g. ``('effort',)``
            or ``('position', 'velocity')``); each must be non-empty.
        stamp: Dotted path of the ``builtin_interfaces/Time`` field :meth:`set_stamp`
            writes (``header.stamp``; ``clock`` for ``rosgraph_msgs/Clock``), or None.

    Attributes:
        views: Field name -> numpy float64 view into the buffer (write to publish).

    Raises:
        ValueError: A field cannot be located in the serialization.
    """

    def __init__(self, template, arrays=(), stamp='header.stamp'):
        self._type = type(template)
        original = serialize_message(template)
        if original[:2] != b'\x00\x01':  # CDR little-endian encapsulation
            raise ValueError('the serialization is not little-endian CDR')
        marked = deserialize_message(original, self._type)
        lengths = {}
        marker = _MARKER_FLOAT
        for field in arrays:
            length = len(getattr(marked, field))
            if length == 0:
                raise ValueError(f'{field}: empty in the template')
            values = [marker + i * 2.0 ** 960 for i in range(length)]
            setattr(marked, field, values)
            lengths[field] = (values, length)
            marker += length * 2.0 ** 960
        if stamp is not None:
            time = _field(marked, stamp)
            time.sec, time.nanosec = _MARKER_SEC, _MARKER_NANOSEC
        buffer = bytearray(serialize_message(marked))
        self._stamp_offset = None
        if stamp is not None:
            self._stamp_offset = _find_once(
                buffer, struct.pack('<iI', _MARKER_SEC, _MARKER_NANOSEC), 'header.stamp')
        self.views = {}
        for field, (values, length) in lengths.items():
            offset = _find_once(buffer, struct.pack(f'<{length}d', *values), field)
            self.views[field] = np.frombuffer(buffer, dtype='<f8', count=length, offset=offset)
        if len(buffer) != len(original):
            raise ValueError('the markers changed the serialized layout')
        self._buffer = buffer
        buffer[:] = original  # same layout: the markers only changed values
        if stamp is not None:
            time = _field(template, stamp)
            self.set_stamp(time.sec, time.nanosec)

    def set_stamp(self, sec, nanosec):
        """Write the stamp (``builtin_interfaces/Time`` fields: s, ns)."""
        struct.pack_into('<iI', self._buffer, self._stamp_offset, sec, nanosec)

    def data(self):
        """bytes: The serialized message as it stands (for ``Publisher.publish``)."""
        return bytes(self._buffer)

    def message(self):
        """The message the buffer holds, deserialized (for checks and tests)."""
        return deserialize_message(self.data(), self._type)
