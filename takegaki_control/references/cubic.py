"""Cubic (smooth rest-to-rest) reference of Fig. 6-9 (SPEC §2.4)."""

import numpy as np
from numpy.typing import ArrayLike

from takegaki_control.references.base import (
    as_positive_float, ReferenceSample, TimedReference)


class CubicReference(TimedReference):
    """Cubic polynomial from rest at ``start`` to rest at ``target`` in T.

    With s = τ/T, τ = t − ``start_time_s``, for 0 ≤ τ < T:
    ȳ = y₀ + Δy(3s² − 2s³), ẏ̄ = 6Δy(s − s²)/T, ÿ̄ = 6Δy(1 − 2s)/T².
    For τ ≥ T the reference is constant: ȳ = target, ẏ̄ = ÿ̄ = 0. ÿ̄ jumps
    by ±6Δy/T² at τ = 0 and τ = T.

    Args:
        start: ȳ at ``start_time_s``, shape (m,).
        target: Final value, shape (m,).
        duration_s: T, s.
        start_time_s: Servo time at which the motion starts, s.
    """

    def __init__(self, start: ArrayLike, target: ArrayLike, duration_s: float,
                 start_time_s: float = 0.0) -> None:
        super().__init__(start, target, start_time_s)
        self._duration_s = as_positive_float('reference.duration_s', duration_s)

    @property
    def duration_s(self) -> float:
        """float: T, s."""
        return self._duration_s

    def _moving(self, elapsed_s):
        duration_s = self._duration_s
        s = elapsed_s / duration_s
        position = np.multiply(self._delta, s * s * (3.0 - 2.0 * s))  # (Fig. 6-9)
        position += self._start
        velocity = np.multiply(self._delta, 6.0 * s * (1.0 - s) / duration_s)
        acceleration = np.multiply(self._delta, 6.0 * (1.0 - 2.0 * s) / duration_s ** 2)
        return ReferenceSample(position, velocity, acceleration)

    def _with_start(self, start, target, start_time_s):
        return CubicReference(start, target, self._duration_s, start_time_s)
