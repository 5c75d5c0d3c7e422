"""Circle reference of Fig. 6-7: constant r, z and φ̄ = φ₀ ± 2πt/period (SPEC §2.4).

Optionally the turn starts and stops smoothly: the angular rate rises from
zero over ``ramp_s`` and falls back to zero over the last ``ramp_s``, which
removes the step in ẏ̄ at the start (the thesis's remedy for the overshoot
of a discontinuous ẏ̄, §6.2(2)a) without changing the angle turned.
"""

import math

import numpy as np
from numpy.typing import ArrayLike

from takegaki_control.errors import ConfigError
from takegaki_control.references.base import (
    as_component_index, as_finite_float, as_positive_float, ReferenceSample, TimedReference)


class CircleReference(TimedReference):
    """Turn one angle component at constant rate, hold every other component.

    Meant for cylindrical task coordinates (r, φ, z): for
    0 ≤ τ < T (τ = t − ``start_time_s``, T = ``turns``·``period_s``)

    - ȳ_i = target_i for every i ≠ ``angle_index`` (start_i is not used
      from ``start_time_s`` on);
    - ȳ_φ = start_φ + direction·2π·τ/period, ẏ̄_φ = direction·2π/period;
    - ÿ̄ = 0.

    For τ ≥ T the angle is held at start_φ + direction·turns·2π. The angle is
    unwrapped (not reduced modulo 2π). ``target[angle_index]`` is ignored:
    the final angle follows from ``turns`` and ``direction``, and the
    :attr:`target` property reports it.

    With ``ramp_s`` = T_r > 0 the rate is ω·h(τ/T_r) for τ < T_r and
    ω·h((T − τ)/T_r) for τ > T − T_r, h(s) = 3s² − 2s³, and T grows to
    turns·period + T_r so that the same angle is turned; ÿ̄_φ is the rate's
    derivative there and 0 elsewhere.

    Args:
        start: ȳ before ``start_time_s``; start_φ = start[angle_index], rad.
        target: Held components; target[angle_index] is ignored.
        angle_index: Index of the angle component φ.
        period_s: Time for one turn, s (10 s in Fig. 6-7).
        turns: Number of turns, > 0 (fractions allowed).
        direction: +1 (φ increasing) or −1.
        ramp_s: Duration of the smooth start and of the smooth stop, s;
            0 (the thesis's reference) starts and stops at full rate. At
            most turns·period.
        start_time_s: Servo time at which the motion starts, s.
    """

    def __init__(self, start: ArrayLike, target: ArrayLike, angle_index: int,
                 period_s: float = 10.0, turns: float = 1.0, direction: int = 1,
                 ramp_s: float = 0.0, start_time_s: float = 0.0) -> None:
        super().__init__(start, target, start_time_s)
        self._angle_index = as_component_index('reference.angle_index', angle_index, self.size)
        self._period_s = as_positive_float('reference.period_s', period_s)
        self._turns = as_positive_float('reference.turns', turns)
        direction_value = as_finite_float('reference.direction', direction)
        if direction_value not in (1.0, -1.0):
            raise ConfigError('reference.direction', direction, 'expected +1 or -1')
        self._direction = int(direction_value)
        self._ramp_s = as_finite_float('reference.ramp_s', ramp_s)
        if not 0.0 <= self._ramp_s <= self._turns * self._period_s:
            raise ConfigError('reference.ramp_s', ramp_s,
                              f'expected 0 <= ramp_s <= turns*period_s = '
                              f'{self._turns * self._period_s:g} s')
        self._angular_rate = self._direction * 2.0 * math.pi / self._period_s
        start_angle = self._start[self._angle_index]
        self._held_start = self._target.copy()
        self._held_start[self._angle_index] = start_angle
        self._target[self._angle_index] = (
            start_angle + self._direction * self._turns * 2.0 * math.pi)
        self._delta = self._target - self._start

    @property
    def angle_index(self) -> int:
        """int: Index of the angle component."""
        return self._angle_index

    @property
    def period_s(self) -> float:
        """float: Time for one turn, s."""
        return self._period_s

    @property
    def turns(self) -> float:
        """float: Number of turns."""
        return self._turns

    @property
    def direction(self) -> int:
        """int: +1 or −1, the sense of rotation."""
        return self._direction

    @property
    def ramp_s(self) -> float:
        """float: Duration of the smooth start and of the smooth stop, s."""
        return self._ramp_s

    @property
    def duration_s(self) -> float:
        """float: T = turns·period + ramp_s, s."""
        return self._turns * self._period_s + self._ramp_s

    def _moving(self, elapsed_s):
        angle, rate, acceleration = self._angle_profile(elapsed_s)
        index = self._angle_index
        position = self._held_start.copy()
        position[index] += angle
        velocity = np.zeros(self.size)
        velocity[index] = rate
        accelerations = np.zeros(self.size)
        accelerations[index] = acceleration
        return ReferenceSample(position, velocity, accelerations)

    def _angle_profile(self, elapsed_s):
        """Return the angle turned, its rate and its acceleration at 0 ≤ τ < T."""
        rate = self._angular_rate
        ramp_s = self._ramp_s
        if elapsed_s < ramp_s:
            s = elapsed_s / ramp_s
            return (rate * ramp_s * (s ** 3 - 0.5 * s ** 4), rate * (3.0 - 2.0 * s) * s * s,
                    6.0 * rate * s * (1.0 - s) / ramp_s)
        remaining_s = self.duration_s - elapsed_s
        if remaining_s < ramp_s:
            s = remaining_s / ramp_s
            return (self._delta[self._angle_index] - rate * ramp_s * (s ** 3 - 0.5 * s ** 4),
                    rate * (3.0 - 2.0 * s) * s * s, -6.0 * rate * s * (1.0 - s) / ramp_s)
        return rate * (elapsed_s - 0.5 * ramp_s), rate, 0.0  # (Fig. 6-7)

    def _with_start(self, start, target, start_time_s):
        return CircleReference(start, target, self._angle_index, self._period_s, self._turns,
                               self._direction, self._ramp_s, start_time_s)
