"""Step reference: ȳ jumps to the target (SPEC §2.4)."""

from typing import Optional

from numpy.typing import ArrayLike
from takegaki_control.references.base import check_time, Reference, ReferenceSample


class StepReference(Reference):
    """ȳ = start before ``start_time_s``, ȳ = target from then on; ẏ̄ = ÿ̄ = 0.

    Args:
        start: ȳ before ``start_time_s``, shape (m,).
        target: ȳ from ``start_time_s`` on, shape (m,).
        start_time_s: Time of the jump, s.
    """

    @property
    def duration_s(self) -> float:
        """float: 0, the target is reached at ``start_time_s``."""
        return 0.0

    def sample(self, t_s: float, measured: Optional[ArrayLike] = None) -> ReferenceSample:
        """Return the held start before ``start_time_s``, the target after."""
        if check_time(t_s) < self._start_time_s:
            return self._held(self._start)
        return self._held(self._target)

    def _with_start(self, start, target, start_time_s):
        return StepReference(start, target, start_time_s)
