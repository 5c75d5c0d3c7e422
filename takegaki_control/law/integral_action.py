"""Integral action of (4-15) with its switch-on rule and anti-windup."""

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover - annotations only
    from takegaki_control.law.servo_config import IntegralConfig


class IntegralAction:
    """The running integral of the task error and when it accumulates.

    The experiments switch the integral on once the reference has reached its
    final value (t >= T). Once started, S times the integral acts every
    cycle, also while a new reference (a new target) pauses the
    accumulation, so a retarget never makes the integral torque jump.
    Anti-windup is conditional integration: a component whose torque
    contribution pushes into a saturated joint stops integrating, and
    |S integral| is bounded per component by ``limit`` when one is given.

    Args:
        config: ``IntegralConfig``.
        task_size: Number of task components m.
    """

    def __init__(self, config: 'IntegralConfig', task_size: int) -> None:
        """Start with a zero integral."""
        self.config = config
        self.value = np.zeros(task_size)
        self.started = False

    def reset(self) -> None:
        """Zero the integral."""
        self.value[:] = 0.0
        self.started = False

    def switch_on_s(self, reference_start_s: float, reference_duration_s: float) -> float:
        """Servo time from which the integral acts, s (-inf: always, inf: never)."""
        start = self.config.start
        if start == 'never':
            return math.inf
        if start == 'always':
            return -math.inf
        delay = reference_duration_s if start == 'after_reference' else float(start)
        return reference_start_s + delay if math.isfinite(delay) else math.inf

    def accumulate(self, error: np.ndarray, period_s: float, gain: np.ndarray,
                   frozen: np.ndarray) -> None:
        """Add error * period where not ``frozen`` (a boolean mask), then bound it.

        Args:
            error: Task error y - y_ref.
            period_s: Servo period, s.
            gain: Integral gain matrix S (for the bound on |S integral|).
            frozen: Components that must not integrate this cycle.
        """
        self.started = True
        self.value += np.where(frozen, 0.0, error * period_s)
        limit = self.config.limit
        if limit is not None:
            diagonal = np.diag(gain)
            bound = np.divide(limit, diagonal, out=np.full_like(limit, np.inf),
                              where=diagonal > 0.0)
            np.clip(self.value, -bound, bound, out=self.value)
