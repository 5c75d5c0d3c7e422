"""Staircase ramp of §7.3: ȳ advances by Δy/n every n_c servo cycles (SPEC §2.4)."""

import math
from typing import Optional

import numpy as np
from numpy.typing import ArrayLike

from takegaki_control.references.base import (
    as_positive_float, as_positive_int, check_time, Reference, ReferenceSample)

# Servo stamps that sit within this fraction of a cycle below a cycle
# boundary count as on it, so accumulated floating-point time does not
# delay a jump by a whole cycle.
_CYCLE_TOLERANCE = 1e-6


class RampReference(Reference):
    """ȳ = y₀ + Δy·k/n after k·n_c servo cycles; no velocity reference.

    The cycle count since ``start_time_s`` is ``floor((t − t₀)/Δt + 1e-6)``:
    a servo stepping at exactly ``period_s`` sees step k at cycle k·n_c,
    whether its stamps are computed as t₀ + i·Δt or accumulated. ȳ equals
    ``target`` exactly from cycle n·n_c on, i.e. T = n·n_c·Δt.

    Args:
        start: ȳ at ``start_time_s``, shape (m,).
        target: Final value, shape (m,).
        steps_n: Number n of increments.
        cycles_per_step: Servo cycles n_c between increments.
        period_s: Servo period Δt, s.
        start_time_s: Servo time of cycle 0, s.
    """

    def __init__(self, start: ArrayLike, target: ArrayLike, steps_n: int, cycles_per_step: int,
                 period_s: float, start_time_s: float = 0.0) -> None:
        super().__init__(start, target, start_time_s)
        self._steps_n = as_positive_int('reference.steps_n', steps_n)
        self._cycles_per_step = as_positive_int('reference.cycles_per_step', cycles_per_step)
        self._period_s = as_positive_float('reference.period_s', period_s)

    @property
    def steps_n(self) -> int:
        """int: Number n of increments."""
        return self._steps_n

    @property
    def cycles_per_step(self) -> int:
        """int: Servo cycles n_c between increments."""
        return self._cycles_per_step

    @property
    def period_s(self) -> float:
        """float: Servo period Δt, s."""
        return self._period_s

    @property
    def duration_s(self) -> float:
        """float: T = n·n_c·Δt, s."""
        return self._steps_n * self._cycles_per_step * self._period_s

    def steps_done(self, t_s: float) -> int:
        """Return the number of increments applied at servo time ``t_s`` (0…n)."""
        elapsed_s = check_time(t_s) - self._start_time_s
        if elapsed_s < 0.0:
            return 0
        cycles = math.floor(elapsed_s / self._period_s + _CYCLE_TOLERANCE)
        return min(cycles // self._cycles_per_step, self._steps_n)

    def sample(self, t_s: float, measured: Optional[ArrayLike] = None) -> ReferenceSample:
        """Return the staircase value at ``t_s`` with zero velocity and acceleration."""
        steps = self.steps_done(t_s)
        if steps == 0:
            return self._held(self._start)
        if steps == self._steps_n:
            return self._held(self._target)
        position = np.multiply(self._delta, steps / self._steps_n)
        position += self._start
        return ReferenceSample(position, np.zeros(self.size), np.zeros(self.size))

    def _with_start(self, start, target, start_time_s):
        return RampReference(start, target, self._steps_n, self._cycles_per_step,
                             self._period_s, start_time_s)
