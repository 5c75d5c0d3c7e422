"""Common shape of the per-joint device models (amplifier, friction, backlash, sensor)."""

from sim_bridge.devices.device_config import (as_list_or_scalar, check_keys, check_mapping,
                                              common_channel_count)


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
        check_mapping(field, config)
        check_keys(field, config, cls.KEYS)
        return cls(channel_count=channel_count, field=field, **config)

    def to_config(self):
        """Return the parameters as a mapping :meth:`from_config` accepts."""
        return dict(zip(self.KEYS, (as_list_or_scalar(a) for a in self._parameters)))

    def _check_count(self, channel_count):
        keys = self.PARAMETER_KEYS or self.KEYS
        return common_channel_count(
            [(f'{self._field}.{key}', array) for key, array in zip(keys, self._parameters)],
            channel_count)

    @property
    def channel_count(self):
        """Number of channels (int), None until known."""
        return self._count
