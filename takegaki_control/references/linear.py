"""Linear reference with velocity of Fig. 6-6 (SPEC §2.4)."""

import numpy as np
from numpy.typing import ArrayLike

from takegaki_control.references.base import ReferenceSample, RestToRestReference


class LinearReference(RestToRestReference):
    """ȳ = y₀ + Δy·τ/T, ẏ̄ = Δy/T for 0 ≤ τ < T; ȳ = target, ẏ̄ = 0 for τ ≥ T.

    τ = t − ``start_time_s``. The velocity jumps at τ = 0 and τ = T, as in
    Fig. 6-6; ÿ̄ is 0 throughout.

    Args:
        start: ȳ at ``start_time_s``, shape (m,).
        target: Final value, shape (m,).
        duration_s: T, s.
        start_time_s: Servo time at which the motion starts, s.
    """

    def __init__(self, start: ArrayLike, target: ArrayLike, duration_s: float,
                 start_time_s: float = 0.0) -> None:
        super().__init__(start, target, duration_s, start_time_s)
        self._velocity = self._delta / self._duration_s

    def _moving(self, elapsed_s):
        position = np.multiply(self._velocity, elapsed_s)
        position += self._start
        return ReferenceSample(position, self._velocity.copy(), np.zeros(self.size))
