"""Circle reference of Fig. 6-7: constant r, z and φ̄ = φ₀ ± 2πt/period (SPEC §2.4)."""

import math

import numpy as np

from takegaki_control.errors import ConfigError
from takegaki_control.references.base import (
    as_component_index, as_finite_float, as_positive_float, check_time, Reference,
    ReferenceSample)


class CircleReference(Reference):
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

    Args:
        start: ȳ before ``start_time_s``; start_φ = start[angle_index], rad.
        target: Held components; target[angle_index] is ignored.
        angle_index: Index of the angle component φ.
        period_s: Time for one turn, s (10 s in Fig. 6-7).
        turns: Number of turns, > 0 (fractions allowed).
        direction: +1 (φ increasing) or −1.
        start_time_s: Servo time at which the motion starts, s.
    """

    def __init__(self, start, target, angle_index, period_s=10.0, turns=1.0, direction=1,
                 start_time_s=0.0):
        super().__init__(start, target, start_time_s)
        self._angle_index = as_component_index('reference.angle_index', angle_index, self.size)
        self._period_s = as_positive_float('reference.period_s', period_s)
        self._turns = as_positive_float('reference.turns', turns)
        direction_value = as_finite_float('reference.direction', direction)
        if direction_value not in (1.0, -1.0):
            raise ConfigError('reference.direction', direction, 'expected +1 or -1')
        self._direction = int(direction_value)
        self._angular_rate = self._direction * 2.0 * math.pi / self._period_s
        start_angle = self._start[self._angle_index]
        self._held_start = self._target.copy()
        self._held_start[self._angle_index] = start_angle
        self._target[self._angle_index] = (
            start_angle + self._direction * self._turns * 2.0 * math.pi)
        self._delta = self._target - self._start

    @property
    def angle_index(self):
        """int: Index of the angle component."""
        return self._angle_index

    @property
    def period_s(self):
        """float: Time for one turn, s."""
        return self._period_s

    @property
    def turns(self):
        """float: Number of turns."""
        return self._turns

    @property
    def direction(self):
        """int: +1 or −1, the sense of rotation."""
        return self._direction

    @property
    def duration_s(self):
        """float: T = turns·period, s."""
        return self._turns * self._period_s

    def sample(self, t_s, measured=None):
        """Return (ȳ, ẏ̄, 0) at ``t_s``."""
        elapsed_s = check_time(t_s) - self._start_time_s
        if elapsed_s < 0.0:
            return self._held(self._start)
        if elapsed_s >= self.duration_s:
            return self._held(self._target)
        index = self._angle_index
        position = self._held_start.copy()
        position[index] += self._angular_rate * elapsed_s  # (Fig. 6-7)
        velocity = np.zeros(self.size)
        velocity[index] = self._angular_rate
        return ReferenceSample(position, velocity, np.zeros(self.size))

    def _with_start(self, start, target, start_time_s):
        return CircleReference(start, target, self._angle_index, self._period_s, self._turns,
                               self._direction, start_time_s)
