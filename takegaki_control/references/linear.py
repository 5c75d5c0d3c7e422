"""Linear reference with velocity of Fig. 6-6 (SPEC §2.4)."""

import numpy as np

from takegaki_control.references.base import ReferenceSample, RestToRestReference


class LinearReference(RestToRestReference):
    """ȳ = y₀ + Δy·τ/T, ẏ̄ = Δy/T for 0 ≤ τ < T; ȳ = target, ẏ̄ = 0 for τ ≥ T.

    τ = t − ``start_time_s``. The velocity jumps at τ = 0 and τ = T, as in
    Fig. 6-6; ÿ̄ is 0 throughout.

    Args: those of :class:`~takegaki_control.references.base.RestToRestReference`.
    """

    def _moving(self, elapsed_s):
        velocity = self._delta / self._duration_s
        position = np.multiply(velocity, elapsed_s)
        position += self._start
        return ReferenceSample(position, velocity, np.zeros(self.size))
