"""Velocity from differenced positions, optionally low-pass filtered.

The thesis's servo estimated joint velocity by differencing the
potentiometer readings every servo cycle; this is that estimator, using the
actual time between readings, with an optional first-order low-pass.
"""

import math
import numbers
from typing import Optional

import numpy as np
from numpy.typing import ArrayLike

from takegaki_control.errors import ConfigError, ConfigTypeError, InputError


class VelocityEstimator:
    """Backward finite difference of positions, optionally low-pass filtered.

    For consecutive calls at t_{k−1}, t_k (Δt = t_k − t_{k−1} > 0):
    raw = (p_k − p_{k−1})/Δt; without a filter the estimate is raw, with one
    v_k = v_{k−1} + α (raw − v_{k−1}), α = 1 − exp(−2π f_c Δt), the exact
    discretisation of a first-order low-pass for a raw value held over Δt.
    The filter starts from v = 0 (the first call returns zeros: at rest).

    Args:
        size: Number of coordinates (> 0).
        cutoff_hz: Low-pass cut-off f_c, Hz, or None for no filter.

    Raises:
        ConfigError, ConfigTypeError: ``size`` or ``cutoff_hz`` is invalid
            (fields ``velocity_estimator.size``, ``velocity_estimator.cutoff_hz``).
    """

    def __init__(self, size: int, cutoff_hz: Optional[float] = None) -> None:
        if isinstance(size, bool) or not isinstance(size, numbers.Integral):
            raise ConfigTypeError('velocity_estimator.size', size, 'an integer')
        if size <= 0:
            raise ConfigError('velocity_estimator.size', size, 'expected an integer > 0')
        if cutoff_hz is not None:
            if isinstance(cutoff_hz, bool) or not isinstance(cutoff_hz, numbers.Real):
                raise ConfigTypeError('velocity_estimator.cutoff_hz', cutoff_hz,
                                      'a real number or None')
            if not (math.isfinite(cutoff_hz) and cutoff_hz > 0.0):
                raise ConfigError('velocity_estimator.cutoff_hz', cutoff_hz,
                                  'expected None or a finite number > 0')
            cutoff_hz = float(cutoff_hz)
        self._size: int = int(size)
        self._cutoff_hz: Optional[float] = cutoff_hz
        self._last_position: np.ndarray = np.zeros(self._size)
        self._velocity: np.ndarray = np.zeros(self._size)
        self._scratch: np.ndarray = np.zeros(self._size)
        self._last_stamp_s: Optional[float] = None

    @property
    def size(self) -> int:
        """int: Number of coordinates."""
        return self._size

    @property
    def cutoff_hz(self) -> Optional[float]:
        """Low-pass cut-off f_c in Hz, or None without a filter."""
        return self._cutoff_hz

    @property
    def last_stamp_s(self) -> Optional[float]:
        """Stamp of the last accepted position in s, or None before the first."""
        return self._last_stamp_s

    def reset(self) -> None:
        """Forget the last position and the filter state; the next call returns zeros."""
        self._last_stamp_s = None
        self._velocity.fill(0.0)

    def observe(self, t_s: float, position: ArrayLike, velocity: ArrayLike) -> None:
        """Record a state whose velocity was measured, so a later ``update`` differences from it.

        The inputs are trusted (the servo has validated them); the filter
        state takes the measured velocity.
        """
        self._last_stamp_s = t_s
        self._last_position[:] = position
        self._velocity[:] = velocity

    def update(self, t_s: float, position: ArrayLike) -> np.ndarray:
        """Add a position reading and return the velocity estimate.

        Args:
            t_s: Stamp of the reading, s.
            position: Reading, shape (size,), position units.

        Returns:
            np.ndarray: Velocity estimate, shape (size,), units per second (a
            fresh array); zeros on the first call after construction or reset.

        Raises:
            InputError: ``t_s`` is not finite or not later than the previous
                stamp (field ``stamp``), or ``position`` is mis-shaped or not
                finite (field ``position``). The state is then unchanged.
        """
        try:
            t_s = float(t_s)
        except (TypeError, ValueError):
            raise InputError('stamp', t_s, 'expected a finite time in seconds') from None
        if not math.isfinite(t_s):
            raise InputError('stamp', t_s, 'expected a finite time in seconds')
        try:
            position = np.asarray(position, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError('position', position, 'expected a sequence of floats') from None
        if position.shape != (self._size,):
            raise InputError('position', position, f'expected shape ({self._size},)')
        if not np.all(np.isfinite(position)):
            raise InputError('position', position, 'expected finite entries')
        if self._last_stamp_s is None:
            self._last_stamp_s = t_s
            self._last_position[:] = position
            return self._velocity.copy()
        dt_s = t_s - self._last_stamp_s
        if dt_s <= 0.0:
            raise InputError('stamp', t_s,
                             f'expected a stamp later than the previous {self._last_stamp_s!r} s')
        raw = np.subtract(position, self._last_position, out=self._scratch)
        raw /= dt_s
        if self._cutoff_hz is None:
            self._velocity[:] = raw
        else:
            alpha = -math.expm1(-2.0 * math.pi * self._cutoff_hz * dt_s)
            raw -= self._velocity
            raw *= alpha
            self._velocity += raw
        self._last_stamp_s = t_s
        self._last_position[:] = position
        return self._velocity.copy()
