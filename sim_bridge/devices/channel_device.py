"""Common shape of the per-joint device models (amplifier, friction, backlash, sensor).

Also the helpers for per-channel parameter arrays the device classes share.
"""

import numpy as np

from takegaki_control.errors import ConfigError, InputError
from takegaki_control.validation import mapping


def common_channel_count(fields_and_arrays, channel_count=None):
    """Check that per-channel arrays agree in length and return that length.

    Arrays of length 1 broadcast. Used by the device constructors, which may be
    built before the joint count is known.

    Args:
        fields_and_arrays: Sequence of (field name, array) pairs.
        channel_count: The known channel count, or None.

    Returns:
        int or None: The common length (>1), ``channel_count``, or None if all
        arrays are scalars and the count is not known.

    Raises:
        ConfigError: Two arrays disagree in length, naming the later field.
    """
    count = channel_count
    for field, array in fields_and_arrays:
        if array.size == 1:
            continue
        if count is None:
            count = array.size
        elif array.size != count:
            raise ConfigError(field, array.tolist(),
                              f'expected {count} entries, one per joint')
    return count


def broadcast(array, channel_count):
    """Return ``array`` (shape (1,) or (channel_count,)) as shape (channel_count,)."""
    if array.size == channel_count:
        return array.copy()
    return np.full(channel_count, array[0], dtype=np.float64)


def as_list_or_scalar(array):
    """Return a per-channel array as a float (one entry) or a list of floats.

    Equal entries stay a list, so a list of the wrong length is still caught
    when the joint count becomes known.
    """
    if array.size == 1:
        return float(array[0])
    return array.tolist()


class ChannelDevice:
    """A device model with one channel per joint, configured from a mapping.

    Subclasses set ``KEYS`` (the configuration keys), ``DEFAULT_FIELD`` (the
    error prefix) and, where the array parameters are not all of ``KEYS``,
    ``PARAMETER_KEYS``; they keep their array parameters in
    ``self._parameters`` (in ``PARAMETER_KEYS`` order), their error prefix in
    ``self._field`` and their channel count in ``self._count``.
    """

    KEYS = ()
    PARAMETER_KEYS = None
    DEFAULT_FIELD = 'device'

    @classmethod
    def from_config(cls, config, channel_count=None, field=None):
        """Build from a mapping with keys :attr:`KEYS` (all optional).

        Raises:
            ConfigError: An unknown key or an invalid value, naming the field.
            ConfigTypeError: A value of the wrong type.
        """
        field = field or cls.DEFAULT_FIELD
        config = mapping(field, config, cls.KEYS, required=True)
        return cls(channel_count=channel_count, field=field, **config)

    def to_config(self):
        """Return the parameters as a mapping :meth:`from_config` accepts."""
        return dict(zip(self.KEYS, (as_list_or_scalar(a) for a in self._parameters)))

    def _set_parameters(self, parameters, channel_count):
        """Keep the per-channel ``parameters``; size the device now if the count is known."""
        self._parameters = parameters
        self._count = None
        count = self._check_count(channel_count)
        if count is not None:
            self.reset(count)

    def _check_count(self, channel_count):
        keys = self.PARAMETER_KEYS or self.KEYS
        return common_channel_count(
            [(f'{self._field}.{key}', array) for key, array in zip(keys, self._parameters)],
            channel_count)

    def _channel_input(self, field, value, what):
        """``value`` as a float64 array of one finite entry per channel (fixing the count).

        Args:
            field: Name in the error (``torque_command``).
            value: The per-channel input.
            what: What is expected per channel, with units (``torques in N·m``).

        Raises:
            InputError: Wrong length or a non-finite entry.
        """
        array = np.asarray(value, dtype=np.float64)
        if self._count is None:
            self.reset(array.size)
        if array.shape != (self._count,) or not np.all(np.isfinite(array)):
            raise InputError(field, value, f'expected {self._count} finite {what}')
        return array

    @property
    def channel_count(self):
        """Number of channels (int), None until known."""
        return self._count
