"""Each state with the crank reading of its own instant, ROS-free: :class:`CrankPairing`.

The crank's potentiometer arrives on a topic of its own
(``crank/joint_states``), so a state and the reading of the same instant t_k
travel separately and in no guaranteed order. The in-process runner reads
both at t_k; over ROS the servo pairs them by stamp (issue 10):

- lock-step: a state steps only with the reading stamped exactly as it is.
  A state whose reading has not arrived is held (:meth:`CrankPairing.hold`)
  and released when that reading comes (:meth:`CrankPairing.add`); it never
  steps with a stale reading.
- real time: a state steps with the latest reading; a reading of another
  stamp is used but counted as a mismatch (:attr:`CrankPairing.mismatches_total`).

A reading without a stamp (``stamp_ns`` None) matches any state: it is the
latest reading and counts no mismatch (a test's or a tool's fixed reading).
"""

from typing import Any, Optional

#: Readings kept by stamp in lock-step, awaiting their state (older ones are dropped).
READINGS_KEPT = 16


class CrankPairing:
    """Pairs states with crank readings by stamp (see the module docstring).

    Args:
        lockstep: True: pair by exact stamp and hold a state until its reading
            comes; False: use the latest reading and count a stamp mismatch.
    """

    def __init__(self, lockstep: bool) -> None:
        self.lockstep = lockstep
        self._by_stamp: dict[Optional[int], dict[str, float]] = {}
        self.latest: Optional[dict[str, float]] = None
        self.latest_stamp_ns: Optional[int] = None
        self.held_stamp_ns: Optional[int] = None
        self._held: Any = None
        self.mismatches_total = 0

    def add(self, stamp_ns: Optional[int], values: dict[str, float]) -> Any:
        """Take the readings of one crank message.

        Args:
            stamp_ns: The message's stamp, ns (None: no stamp, matches any state).
            values: Reading per task component, rad.

        Returns:
            The payload of the held state this reading completes (it is released),
            else None.
        """
        self.latest, self.latest_stamp_ns = values, stamp_ns
        if not self.lockstep:
            return None
        readings = self._by_stamp
        readings[stamp_ns] = values
        while len(readings) > READINGS_KEPT:
            del readings[next(iter(readings))]
        if self._held is not None and (stamp_ns is None or stamp_ns == self.held_stamp_ns):
            payload, self._held, self.held_stamp_ns = self._held, None, None
            return payload
        return None

    def hold(self, stamp_ns: int, payload: Any) -> tuple[bool, Any]:
        """Hold the state stamped ``stamp_ns`` if, in lock-step, its reading has not come.

        Args:
            stamp_ns: The state's stamp, ns.
            payload: What to give back when the reading comes (the state).

        Returns:
            (bool, payload or None): True if the state is held; and the payload of
            an earlier held state it supersedes (whose reading never came), else None.
        """
        if not self.lockstep or self.reading_for(stamp_ns) is not None:
            return False, None
        superseded, self._held, self.held_stamp_ns = self._held, payload, stamp_ns
        return True, superseded

    def reading_for(self, stamp_ns: int) -> Optional[dict[str, float]]:
        """The readings to step the state stamped ``stamp_ns`` with, or None if there are none.

        Lock-step: those of exactly that stamp (or unstamped ones). Real time:
        the latest, a mismatch counted when its stamp differs.
        """
        if self.lockstep:
            readings = self._by_stamp
            values = readings.get(stamp_ns, readings.get(None))
            if values is not None:
                for stamp in [s for s in readings if s is not None and s < stamp_ns]:
                    del readings[stamp]
            return values
        if self.latest is not None and self.latest_stamp_ns not in (None, stamp_ns):
            self.mismatches_total += 1
        return self.latest
