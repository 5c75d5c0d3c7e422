"""Validated configuration of the emulated devices (SPEC §2.6, §3.4).

A device configuration is a nested mapping, as it comes from a scenario YAML
or from the bridge's parameters::

    {'amplifier': {'torque_constant_nm_per_a': 0.5, 'current_limit_a': 8.0,
                   'time_constant_s': 0.002},
     'friction': {'coulomb_nm': 0.3, 'viscous_nm_s_per_rad': 0.05},
     'backlash': {'gap_rad': 0.005},
     'potentiometer': {'resolution_rad': 0.0015339807878856412},
     'crank_potentiometer': {'noise_std_rad': 0.001},
     'rotor_inertia': {'inertia_kg_m2': [0.5, 0.5, 0.1, 0.1, 0.01, 0.01]}}

A section that is absent, ``None`` or has ``enabled: false`` is off: the
device is ideal (pass-through). Per-joint parameters take a scalar (the same
for every joint) or a list with one entry per joint. The crank
potentiometer's noise ``seed`` defaults to 1 (the joints' to 0), so the two
sensors do not draw the same noise.

Each device class parses its own section (``from_config``, with the
validators of :mod:`takegaki_control.validation` and the channel helpers of
:mod:`sim_bridge.devices.channel_device`); this module only composes them, so
the import graph of ``sim_bridge.devices`` is a tree with this module at its
root (``test/test_devices_imports.py``).
"""

from dataclasses import dataclass

from sim_bridge.devices.backlash import Backlash
from sim_bridge.devices.dc_amplifier import DcAmplifier
from sim_bridge.devices.friction import Friction
from sim_bridge.devices.potentiometer import Potentiometer
from sim_bridge.devices.rotor_inertia import RotorInertia
from takegaki_control.validation import boolean, mapping

SECTIONS = ('amplifier', 'friction', 'backlash', 'potentiometer', 'crank_potentiometer',
            'rotor_inertia')
#: Sections that model the arm itself, not an imperfection of its hardware: an
#: "ideal hardware" comparison keeps them (the reflected rotor inertia).
ARM_SECTIONS = ('rotor_inertia',)
#: Sections of the hardware's imperfections (what "ideal hardware" switches off).
HARDWARE_SECTIONS = tuple(name for name in SECTIONS if name not in ARM_SECTIONS)
#: Default noise seed of the crank potentiometer (the joint potentiometers' is 0).
CRANK_POTENTIOMETER_SEED = 1
#: The device class of each section.
DEVICE_CLASSES = {'amplifier': DcAmplifier, 'friction': Friction, 'backlash': Backlash,
                  'potentiometer': Potentiometer, 'crank_potentiometer': Potentiometer,
                  'rotor_inertia': RotorInertia}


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
        rotor_inertia: :class:`~sim_bridge.devices.rotor_inertia.RotorInertia`
            (reflected rotor inertia of the drives; part of the arm).
        field: Dotted prefix used in errors (``devices``).
    """

    amplifier: dict = None
    friction: dict = None
    backlash: dict = None
    potentiometer: dict = None
    crank_potentiometer: dict = None
    rotor_inertia: dict = None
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
        config = mapping(field, config, SECTIONS, required=True)
        sections = {}
        for name in SECTIONS:
            section_field = f'{field}.{name}'
            section = config.get(name)
            if section is None:
                continue
            section = mapping(section_field, section, required=True)
            enabled = boolean(f'{section_field}.enabled', section.pop('enabled', True))
            count = joint_count
            if name == 'crank_potentiometer':
                count = 1
                section.setdefault('seed', CRANK_POTENTIOMETER_SEED)
            device = DEVICE_CLASSES[name].from_config(section, channel_count=count,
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
        return DEVICE_CLASSES[name].from_config(parameters, channel_count=channel_count,
                                                field=f'{self.field}.{name}')
