"""The servo's watchdog on its input: no valid state for a timeout -> the safe command.

ROS-free; times are the node clock's, integer ns.
"""

from typing import cast, Optional

#: ``ServoWatchdog.state`` values.
WATCHDOG_STATES = ('off', 'waiting', 'ok', 'tripped')


class ServoWatchdog:
    """Age of the last valid state, and whether it exceeded the timeout.

    Args:
        timeout_s: Longest age of the last valid state, s; 0 = off.
    """

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self.last_valid_ns: Optional[int] = None
        self.last_stamp_ns: Optional[int] = None
        self.tripped = False

    def valid_state(self, now_ns: int, stamp_ns: int) -> bool:
        """A valid state stamped ``stamp_ns`` was answered at ``now_ns``.

        Returns:
            bool: True if this ends a trip (the servo resumes).
        """
        self.last_valid_ns = now_ns
        self.last_stamp_ns = stamp_ns
        resumed, self.tripped = self.tripped, False
        return resumed

    def check(self, now_ns: int) -> Optional[str]:
        """Check the age at ``now_ns``.

        A node clock earlier than the last valid state (a restarted ``/clock``)
        restarts the age from now.

        Returns:
            str or None: ``'trip'`` the first time the age exceeds the timeout,
            ``'hold'`` while it stays exceeded (send the safe command), else None.
        """
        if self.last_valid_ns is None:
            return None
        if now_ns < self.last_valid_ns:
            self.last_valid_ns = now_ns
        if self.age_s(now_ns) <= self.timeout_s:
            return None
        if self.tripped:
            return 'hold'
        self.tripped = True
        return 'trip'

    def age_s(self, now_ns: int) -> float:
        """Age of the last valid state at ``now_ns``, s."""
        return (now_ns - cast(int, self.last_valid_ns)) * 1e-9  # after a valid state

    def safe_stamp_ns(self, now_ns: int) -> int:
        """The safe command's stamp on the states' time base, ns.

        The last valid state's stamp plus the node-clock time since it was
        answered, so a consumer comparing command stamps with its own (the
        bridge's sim) clock sees the same time base as the answered states.
        """
        last_valid_ns = cast(int, self.last_valid_ns)  # called after a valid state only
        return cast(int, self.last_stamp_ns) + max(0, now_ns - last_valid_ns)

    @property
    def state(self) -> str:
        """str: ``off`` | ``waiting`` (no state yet) | ``ok`` | ``tripped``."""
        if self.timeout_s <= 0.0:
            return 'off'
        if self.last_valid_ns is None:
            return 'waiting'
        return 'tripped' if self.tripped else 'ok'
