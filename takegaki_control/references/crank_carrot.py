"""Crank "carrot" reference of §7.4(3) (SPEC §2.4)."""

import math
from typing import Optional

import numpy as np
from numpy.typing import ArrayLike

from takegaki_control.errors import InputError
from takegaki_control.references.base import (
    as_component_index, as_positive_float, check_time, Reference, ReferenceSample)


class CrankCarrotReference(Reference):
    """A carrot Δφ ahead of the measured crank angle, moved when it is reached.

    From ``start_time_s`` on, the angle component follows the carrot φ̄:

    - initially φ̄ = start_φ;
    - whenever the measured angle has reached or passed φ̄ in the direction
      of travel (sign of target_φ − start_φ), φ̄ is re-advanced to
      measured φ + direction·Δφ;
    - φ̄ never goes beyond the final angle target_φ; once there it stays
      (if start_φ = target_φ, φ̄ = target_φ throughout).

    Every other component is held at ``target``; ẏ̄ = ÿ̄ = 0 (no velocity
    reference). Before ``start_time_s``, ȳ = ``start``. The angle is unwrapped.

    The reference is stateful: it remembers the current carrot, so
    :meth:`sample` must be called once per servo cycle with non-decreasing
    time and the latest measurement. :meth:`restarted` does not change it.

    Args:
        start: ȳ at ``start_time_s``, shape (m,); start_φ in rad.
        target: Final value; target[angle_index] is the final angle, rad.
        angle_index: Index of the angle component φ.
        lead_rad: Carrot lead Δφ > 0, rad.
        start_time_s: Servo time at which the carrot starts, s.
    """

    def __init__(self, start: ArrayLike, target: ArrayLike, angle_index: int, lead_rad: float,
                 start_time_s: float = 0.0) -> None:
        super().__init__(start, target, start_time_s)
        self._angle_index = as_component_index('reference.angle_index', angle_index, self.size)
        self._lead_rad = as_positive_float('reference.lead_rad', lead_rad)
        index = self._angle_index
        self._final_angle = float(self._target[index])
        self._direction = float(np.sign(self._final_angle - self._start[index]))
        self._carrot_angle = float(self._start[index])
        self._held_start = self._target.copy()
        self._held_start[index] = self._carrot_angle

    @property
    def angle_index(self) -> int:
        """int: Index of the angle component."""
        return self._angle_index

    @property
    def lead_rad(self) -> float:
        """float: Carrot lead Δφ, rad."""
        return self._lead_rad

    @property
    def carrot_angle(self) -> float:
        """float: Current carrot angle φ̄, rad."""
        return self._carrot_angle

    @property
    def duration_s(self) -> float:
        """float: ``math.inf``: when the final angle is reached depends on the arm."""
        return math.inf

    def _next_carrot(self, measured):
        """Return the carrot angle for ``measured`` without storing it."""
        if measured is None:
            raise InputError('measured', None, 'the carrot reference needs the measured y')
        measured = np.asarray(measured, dtype=np.float64)
        if measured.shape != (self.size,):
            raise InputError('measured', measured, f'expected shape ({self.size},)')
        measured_angle = float(measured[self._angle_index])
        if not math.isfinite(measured_angle):
            raise InputError('measured', measured, 'expected a finite measured angle')
        direction = self._direction
        carrot = self._carrot_angle
        if direction == 0.0:
            return self._final_angle
        if direction * (measured_angle - carrot) >= 0.0:
            carrot = measured_angle + direction * self._lead_rad  # §7.4(3)
            if direction * (carrot - self._final_angle) > 0.0:
                carrot = self._final_angle
        return carrot

    def sample(self, t_s: float, measured: Optional[ArrayLike] = None) -> ReferenceSample:
        """Return the carrot reference for the measured task value.

        Args:
            t_s: Servo time, s (non-decreasing between calls).
            measured: Current task value y, shape (m,).

        Raises:
            InputError: ``measured`` is missing, mis-shaped or its angle is not
                finite (field ``measured``); ``t_s`` is not finite.
        """
        if check_time(t_s) < self._start_time_s:
            return self._held(self._start)
        self._carrot_angle = self._next_carrot(measured)
        sample = self._held(self._held_start)
        sample.position[self._angle_index] = self._carrot_angle
        return sample

    def _restart_position(self, t_s, measured):
        if t_s < self._start_time_s:
            return self._start.copy()
        position = self._held_start.copy()
        position[self._angle_index] = self._next_carrot(measured)
        return position

    def _with_start(self, start, target, start_time_s):
        return CrankCarrotReference(start, target, self._angle_index, self._lead_rad,
                                    start_time_s)
