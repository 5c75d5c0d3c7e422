"""Potentiometer angle sensing (SPEC §2.6: resolution π/2048 rad, noise).

A reading is the true angle plus a fixed offset plus Gaussian noise, then
quantised by the converter to the nearest multiple of the resolution (round
half up): the noise is analog, before the converter, so every reading lies
on the grid. Noise comes from a private, seeded generator (PCG64): the same
seed and the same sequence of reads give bit-identical readings.

Angles are not wrapped: a continuous joint or the crank reads its
accumulated angle, like a multi-turn potentiometer.
"""

import math

import numpy as np

from sim_bridge.devices.channel_device import as_list_or_scalar, broadcast, ChannelDevice
from takegaki_control.validation import channel_array, integer


class Potentiometer(ChannelDevice):
    """Quantised, noisy angle sensor for one or more channels.

    Args:
        resolution_rad: Quantisation step, rad, ≥ 0 (0 = no quantisation);
            scalar or one per channel.
        noise_std_rad: Standard deviation of the analog noise, rad, ≥ 0.
        seed: Seed of the noise generator, integer ≥ 0.
        offset_rad: Fixed calibration offset added to the true angle, rad.
        channel_count: Number of channels, or None to take it from the first read.
        field: Dotted prefix of error fields.

    Raises:
        ConfigError, ConfigTypeError: A parameter is invalid; ``field`` names it.
    """

    KEYS = ('resolution_rad', 'noise_std_rad', 'seed', 'offset_rad')
    DEFAULT_FIELD = 'potentiometer'
    PARAMETER_KEYS = ('resolution_rad', 'noise_std_rad', 'offset_rad')

    def __init__(self, resolution_rad=math.pi / 2048, noise_std_rad=0.0, seed=0, offset_rad=0.0,
                 channel_count=None, field='potentiometer'):
        self._field = field
        resolution = channel_array(f'{field}.resolution_rad', resolution_rad, channel_count,
                                   minimum=0.0)
        noise = channel_array(f'{field}.noise_std_rad', noise_std_rad, channel_count,
                              minimum=0.0)
        offset = channel_array(f'{field}.offset_rad', offset_rad, channel_count)
        self._seed = integer(f'{field}.seed', seed, minimum=0)
        self._set_parameters((resolution, noise, offset), channel_count)

    def to_config(self):
        """Return the parameters as a mapping :meth:`from_config` accepts."""
        resolution, noise, offset = self._parameters
        return {'resolution_rad': as_list_or_scalar(resolution),
                'noise_std_rad': as_list_or_scalar(noise), 'seed': self._seed,
                'offset_rad': as_list_or_scalar(offset)}

    def reset(self, channel_count):
        """Size the sensor for ``channel_count`` channels and reseed the noise."""
        self._check_count(channel_count)
        resolution, noise, offset = self._parameters
        self._count = channel_count
        self._resolution = broadcast(resolution, channel_count)
        self._quantised = self._resolution > 0.0
        self._inverse_resolution = np.divide(1.0, self._resolution,
                                             out=np.ones(channel_count), where=self._quantised)
        self._grid = np.where(self._quantised, self._resolution, 1.0)
        self._any_quantised = bool(np.any(self._quantised))
        self._all_quantised = bool(np.all(self._quantised))
        self._noise_std = broadcast(noise, channel_count)
        self._noisy = bool(np.any(self._noise_std > 0.0))
        self._offset = broadcast(offset, channel_count)
        self._rng = np.random.Generator(np.random.PCG64(self._seed))
        self._noise = np.zeros(channel_count)

    @property
    def resolution_rad(self):
        """np.ndarray: Quantisation step per channel, rad (0 = none)."""
        return self._resolution.copy()

    def read(self, true_angles_rad, out=None):
        """Return one reading of every channel.

        Args:
            true_angles_rad: True angles, rad, shape (n,).
            out: Optional array of shape (n,) to write into.

        Returns:
            np.ndarray: Readings, rad; multiples of the resolution where quantised.

        Raises:
            InputError: Wrong length or a non-finite angle.
        """
        angles = self._channel_input('true_angles_rad', true_angles_rad, 'angles in rad')
        if out is None:
            out = np.empty(self._count)
        np.add(angles, self._offset, out=out)
        if self._noisy:
            self._rng.standard_normal(out=self._noise)
            self._noise *= self._noise_std
            out += self._noise
        if self._any_quantised:
            quantised = out * self._inverse_resolution
            np.floor(quantised + 0.5, out=quantised)
            quantised *= self._grid
            if self._all_quantised:
                out[:] = quantised
            else:
                np.copyto(out, quantised, where=self._quantised)
        return out
