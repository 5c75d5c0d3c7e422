"""Cubic (smooth rest-to-rest) reference of Fig. 6-9 (SPEC §2.4)."""

import numpy as np

from takegaki_control.references.base import ReferenceSample, RestToRestReference


class CubicReference(RestToRestReference):
    """Cubic polynomial from rest at ``start`` to rest at ``target`` in T.

    With s = τ/T, τ = t − ``start_time_s``, for 0 ≤ τ < T:
    ȳ = y₀ + Δy(3s² − 2s³), ẏ̄ = 6Δy(s − s²)/T, ÿ̄ = 6Δy(1 − 2s)/T².
    For τ ≥ T the reference is constant: ȳ = target, ẏ̄ = ÿ̄ = 0. ÿ̄ jumps
    by ±6Δy/T² at τ = 0 and τ = T.

    Args: those of :class:`~takegaki_control.references.base.RestToRestReference`.
    """

    def _moving(self, elapsed_s):
        duration_s = self._duration_s
        s = elapsed_s / duration_s
        position = np.multiply(self._delta, s * s * (3.0 - 2.0 * s))  # (Fig. 6-9)
        position += self._start
        velocity = np.multiply(self._delta, 6.0 * s * (1.0 - s) / duration_s)
        acceleration = np.multiply(self._delta, 6.0 * (1.0 - 2.0 * s) / duration_s ** 2)
        return ReferenceSample(position, velocity, acceleration)
