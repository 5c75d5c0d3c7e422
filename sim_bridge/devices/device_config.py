"""Validated configuration of the emulated devices (SPEC §2.6, §3.4).

A device configuration is a nested mapping, as it comes from a scenario YAML
or from the bridge's parameters::

    {'amplifier': {'torque_constant_nm_per_a': 0.5, 'current_limit_a': 8.0,
                   'time_constant_s': 0.002},
     'friction': {'coulomb_nm': 0.3, 'viscous_nm_s_per_rad': 0.05},
     'backlash': {'gap_rad': 0.005},
     'potentiometer': {'resolution_rad': 0.0015339807878856412},
     'crank_potentiometer': {'noise_std_rad': 0.001}}

A section that is absent, ``None`` or has ``enabled: false`` is off: the
device is ideal (pass-through). Per-joint parameters take a scalar (the same
for every joint) or a list with one entry per joint. The crank
potentiometer's noise ``seed`` defaults to 1 (the joints' to 0), so the two
sensors do not draw the same noise.

This module also holds the small validators the device classes share. The
device classes import them, so :class:`DeviceConfig` imports the device
classes lazily (inside its methods) to keep the import graph acyclic.
"""

from dataclasses import dataclass
import math
import numbers

import numpy as np

from takegaki_control.errors import ConfigError, ConfigTypeError

SECTIONS = ('amplifier', 'friction', 'backlash', 'potentiometer', 'crank_potentiometer')
#: Default noise seed of the crank potentiometer (the joint potentiometers' is 0).
CRANK_POTENTIOMETER_SEED = 1


def check_mapping(field, value):
    """Return ``value`` as a dict, or raise ``ConfigTypeError`` naming ``field``."""
    if not isinstance(value, dict):
        raise ConfigTypeError(field, value, 'a mapping')
    return value


def check_keys(field, mapping, allowed):
    """Raise ``ConfigError`` naming the first key of ``mapping`` not in ``allowed``."""
    for key in mapping:
        if key not in allowed:
            raise ConfigError(f'{field}.{key}', mapping[key],
                              f'unknown key; expected one of {sorted(allowed)}')


def as_real(field, value, minimum=None, strict=False):
    """Return ``value`` as a finite float, optionally bounded below.

    Args:
        field: Dotted field name reported in an error.
        value: The value to check.
        minimum: Lower bound, or None for none.
        strict: True if ``value`` must exceed ``minimum`` (not equal it).

    Raises:
        ConfigTypeError: ``value`` is not a real number (bools are rejected).
        ConfigError: ``value`` is not finite or violates the bound.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigTypeError(field, value, 'a real number')
    result = float(value)
    if not math.isfinite(result):
        raise ConfigError(field, value, 'expected a finite number')
    if minimum is not None:
        if strict and not result > minimum:
            raise ConfigError(field, value, f'expected a number > {minimum}')
        if not strict and not result >= minimum:
            raise ConfigError(field, value, f'expected a number >= {minimum}')
    return result


def as_int(field, value, minimum=0):
    """Return ``value`` as an int >= ``minimum`` (bools are rejected)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ConfigTypeError(field, value, 'an integer')
    if int(value) < minimum:
        raise ConfigError(field, value, f'expected an integer >= {minimum}')
    return int(value)


def as_bool(field, value):
    """Return ``value`` if it is a bool, else raise ``ConfigTypeError``."""
    if not isinstance(value, bool):
        raise ConfigTypeError(field, value, 'a bool')
    return value


def as_channel_array(field, value, channel_count=None, minimum=None, strict=False):
    """Return a per-channel parameter as a fresh float64 array.

    Args:
        field: Dotted field name reported in an error.
        value: A real number (the same for every channel) or a sequence with
            one real number per channel.
        channel_count: Required number of channels, or None if not known
            yet (a scalar then gives shape (1,)).
        minimum: Lower bound of every entry, or None.
        strict: True if every entry must exceed ``minimum``.

    Returns:
        np.ndarray: Shape (channel_count,), or (1,) / (k,) when
        ``channel_count`` is None.

    Raises:
        ConfigTypeError, ConfigError: As :func:`as_real`, or a wrong length.
    """
    if isinstance(value, (list, tuple, np.ndarray)):
        entries = [as_real(f'{field}[{i}]', v, minimum, strict) for i, v in enumerate(value)]
        if not entries:
            raise ConfigError(field, value, 'expected a number or a non-empty list')
        if channel_count is not None and len(entries) != channel_count:
            raise ConfigError(field, value,
                              f'expected {channel_count} entries, one per joint')
        return np.array(entries, dtype=np.float64)
    scalar = as_real(field, value, minimum, strict)
    return np.full(1 if channel_count is None else channel_count, scalar, dtype=np.float64)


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


def _device_classes():
    """Map each section to its device class (imported here: they import this module)."""
    from sim_bridge.devices.backlash import Backlash
    from sim_bridge.devices.dc_amplifier import DcAmplifier
    from sim_bridge.devices.friction import Friction
    from sim_bridge.devices.potentiometer import Potentiometer
    return {'amplifier': DcAmplifier, 'friction': Friction, 'backlash': Backlash,
            'potentiometer': Potentiometer, 'crank_potentiometer': Potentiometer}


@dataclass(frozen=True)
class DeviceConfig:
    """Which devices are emulated, with validated, normalised parameters.

    Each attribute is None (device off: ideal) or a dict of the device's
    constructor parameters, normalised (floats, lists of floats, ints).
    Build stateful devices for an arm with :meth:`build`; the configuration
    itself holds no state, so one configuration serves any number of runs.

    Attributes:
        amplifier: :class:`~sim_bridge.devices.dc_amplifier.DcAmplifier` parameters.
        friction: :class:`~sim_bridge.devices.friction.Friction` parameters.
        backlash: :class:`~sim_bridge.devices.backlash.Backlash` parameters.
        potentiometer: Joint :class:`~sim_bridge.devices.potentiometer.Potentiometer`.
        crank_potentiometer: The crank's potentiometer (one channel).
        field: Dotted prefix used in errors (``devices``).
    """

    amplifier: dict = None
    friction: dict = None
    backlash: dict = None
    potentiometer: dict = None
    crank_potentiometer: dict = None
    field: str = 'devices'

    @classmethod
    def ideal(cls):
        """Return the configuration with every device off (an ideal arm)."""
        return cls()

    @classmethod
    def from_dict(cls, config, joint_count=None, field='devices'):
        """Validate a nested device mapping.

        Args:
            config: Mapping of section name to a section mapping (or None);
                None or an empty mapping gives :meth:`ideal`.
            joint_count: Number of arm joints if known; per-joint lists are
                then checked against it (they are checked again by
                :meth:`build` in any case).
            field: Dotted prefix of error fields.

        Returns:
            DeviceConfig: The validated configuration.

        Raises:
            ConfigError: Unknown key, non-finite or out-of-range value, wrong
                list length; ``field`` names it, e.g.
                ``devices.amplifier.current_limit_a``.
            ConfigTypeError: A value of the wrong type.
        """
        if config is None:
            return cls(field=field)
        check_mapping(field, config)
        check_keys(field, config, SECTIONS)
        classes = _device_classes()
        sections = {}
        for name in SECTIONS:
            section_field = f'{field}.{name}'
            section = config.get(name)
            if section is None:
                continue
            check_mapping(section_field, section)
            section = dict(section)
            enabled = as_bool(f'{section_field}.enabled', section.pop('enabled', True))
            count = joint_count
            if name == 'crank_potentiometer':
                count = 1
                section.setdefault('seed', CRANK_POTENTIOMETER_SEED)
            device = classes[name].from_config(section, channel_count=count,
                                               field=section_field)
            if enabled:
                sections[name] = device.to_config()
        return cls(field=field, **sections)

    def to_dict(self):
        """Return the configuration as a nested mapping :meth:`from_dict` accepts."""
        return {name: dict(getattr(self, name)) for name in SECTIONS
                if getattr(self, name) is not None}

    def enabled(self, name):
        """Return True if the device of section ``name`` is emulated."""
        return getattr(self, name) is not None

    def build(self, name, channel_count):
        """Build a fresh, stateful device of section ``name``.

        Args:
            name: One of :data:`SECTIONS`.
            channel_count: Number of channels (joints; 1 for the crank).

        Returns:
            The device, or None if the section is off.

        Raises:
            ConfigError: A per-joint list does not have ``channel_count`` entries.
        """
        parameters = getattr(self, name)
        if parameters is None:
            return None
        return _device_classes()[name].from_config(parameters, channel_count=channel_count,
                                                   field=f'{self.field}.{name}')
