"""The servo's time base: which state stamps follow which, and when the clock broke.

One bad stamp must not blind the servo, and a restarted clock must not lock
it out. With t the new stamp, t1 the last accepted one, t0 the one before
it and J the clock jump ``jump_s`` (None: rules 2 and 4 off):

1. ``next``: t > t1. Accepted; the step t - t1 is integrated. A step over J
   is a ``gap``: accepted, but nothing integrates across it (integral,
   adaptation; the differenced velocity restarts from zero).
2. ``outlier``: t0 < t <= t1 and t is nearer t0 than t1 (t - t0 < (t1 - t0)/2):
   t1 was a stamp from the future (e.g. +0.9 s, under ``max_stamp_lead_s``).
   It is forgotten, t follows t0, and this cycle integrates nothing.
3. stale: otherwise t <= t1 is rejected (``InputError``, field ``stamp``).
4. ``restart``: t < t1 - J is rejected, but remembered; if the next state
   follows it (t_c < t <= t_c + J) the clock has restarted (a restarted
   bridge counts again from 0): the time base starts afresh at t and the
   servo holds (see ``Servo``). So a jump back by less than J blinds the
   servo for at most J, a larger one for one state.

It also estimates the states missing from the sequence (dropped by a QoS
under a flood): with P the period, the smallest step seen twice in a row
(within 10 %), a step of s >= 1.5 P counts round(s / P) - 1.
"""

from collections import namedtuple
from typing import Optional

from takegaki_control.errors import InputError

#: kind: 'start' | 'next' | 'gap' | 'outlier' | 'restart'; integration_period_s: what the
#: integral and adaptation integrate this cycle; missed: states missing before this one
#: (negative after an outlier, undoing the rogue step's count).
TimeStep = namedtuple('TimeStep', ('kind', 'integration_period_s', 'missed'))

_AGREE = 0.1


class TimeBase:
    """Orders state stamps by the rules of the module docstring.

    Args:
        jump_s: Clock jump J, s (> 0), or None for none.
    """

    def __init__(self, jump_s: Optional[float] = None) -> None:
        self.jump_s = jump_s
        self.reset()

    def reset(self) -> None:
        """Forget every stamp: the next state starts the time base."""
        self.last_s: Optional[float] = None
        self._before_last_s: Optional[float] = None
        self._candidate_s: Optional[float] = None
        self.period_s: Optional[float] = None
        self._last_step_s: Optional[float] = None
        self._last_missed = 0

    def _missed(self, step_s):
        period = self.period_s
        if period is None or step_s < 1.5 * period:
            return 0
        return int(round(step_s / period)) - 1

    def _learn_period(self, step_s):
        previous, self._last_step_s = self._last_step_s, step_s
        if previous is None or abs(step_s - previous) > _AGREE * max(step_s, previous):
            return
        candidate = max(step_s, previous)
        if candidate > 0.0 and (self.period_s is None or candidate < self.period_s):
            self.period_s = candidate

    def advance(self, t_s: float) -> TimeStep:
        """Take the stamp of the next state.

        Returns:
            TimeStep.

        Raises:
            InputError: A stale stamp, or the first of a restarted clock (field ``stamp``).
        """
        last = self.last_s
        if last is None:
            self.last_s = t_s
            return TimeStep('start', 0.0, 0)
        jump = self.jump_s
        before = self._before_last_s
        if t_s > last:
            step = t_s - last
            missed = self._missed(step)
            gap = jump is not None and step > jump
            if not gap:
                self._learn_period(step)
            self._before_last_s, self.last_s = last, t_s
            self._candidate_s = None
            self._last_missed = missed
            return TimeStep('gap' if gap else 'next', 0.0 if gap else step, missed)
        if before is not None and before < t_s and t_s - before < 0.5 * (last - before):
            missed = self._missed(t_s - before)
            change = missed - self._last_missed
            self.last_s = t_s
            self._candidate_s = None
            self._last_missed = missed
            self._last_step_s = None
            return TimeStep('outlier', 0.0, change)
        if jump is not None and t_s < last - jump:
            candidate = self._candidate_s
            if candidate is not None and candidate < t_s <= candidate + jump:
                self.reset()
                self.last_s = t_s
                return TimeStep('restart', 0.0, 0)
            self._candidate_s = t_s
            raise InputError('stamp', t_s,
                             f'{last - t_s:.6g} s before the previous state ({last!r}), more '
                             f'than the clock jump {jump:g} s: taken as a restarted clock if '
                             'the next state follows it')
        raise InputError('stamp', t_s, f'must be after the previous state ({last!r})')
