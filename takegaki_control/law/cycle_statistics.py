"""The servo loop's counts for /diagnostics, per window and over the run: :class:`CycleStatistics`.

ROS-free. A window is the time between two diagnostics statuses; the
``*_total`` counts run over the whole run. Counting allocates nothing per cycle.
"""

import math
from typing import Any

#: Time-base events (``ServoRecord.time_event``) that break the time base.
TIME_EVENTS = ('gap', 'outlier', 'restart')


class CycleStatistics:
    """Cycles, latencies, compute times, saturations, rejections, faults and time events."""

    def __init__(self) -> None:
        self.cycles_total = 0
        self.saturated_total = 0
        self.rejected_total = 0
        self.rejected_by_field: dict[str, int] = {}
        self.last_rejection = ''
        self.unsafe_total = 0
        self.missed_total = 0
        self.time_events_total = dict.fromkeys(TIME_EVENTS, 0)
        self._reset_window()

    def _reset_window(self) -> None:
        self.cycles = 0
        self.compute_sum_ns = 0
        self.compute_max_ns = 0
        self.latency_sum_ns = 0
        self.latency_max_ns: float = -math.inf
        self.saturated = 0
        self.rejected = 0
        self.unsafe = 0
        self.missed = 0
        self.time_events = 0

    def count_step(self, record: Any) -> None:
        """Count what ``Servo.step``'s ``record`` reports: a fault, missed states, a time event."""
        if record.fault is not None:
            self.unsafe += 1
            self.unsafe_total += 1
        if record.states_missed:
            self.missed += record.states_missed
            self.missed_total += record.states_missed
        if record.time_event in self.time_events_total:
            self.time_events += 1
            self.time_events_total[record.time_event] += 1

    def count_cycle(self, record: Any, latency_ns: int, compute_ns: int) -> None:
        """Count an answered cycle.

        Args:
            record: The cycle's ``ServoRecord`` (its ``saturated`` flags).
            latency_ns: Node clock at the answer minus the state's stamp, ns.
            compute_ns: Time from the state's arrival to the answer, ns.
        """
        self.cycles += 1
        self.latency_sum_ns += latency_ns
        if latency_ns > self.latency_max_ns:
            self.latency_max_ns = latency_ns
        if record.saturated.any():
            self.saturated += 1
        self.compute_sum_ns += compute_ns
        if compute_ns > self.compute_max_ns:
            self.compute_max_ns = compute_ns

    def count_rejection(self, field: str, reason: str) -> None:
        """Count an input rejected for ``reason`` (its ``field`` keeps a count of its own)."""
        self.rejected += 1
        self.rejected_total += 1
        self.rejected_by_field[field] = self.rejected_by_field.get(field, 0) + 1
        self.last_rejection = reason

    def close_window(self) -> None:
        """End the window: add its cycles and saturations to the totals, start a new one."""
        self.cycles_total += self.cycles
        self.saturated_total += self.saturated
        self._reset_window()

    def mean_ms(self, total_ns: float) -> float:
        """``total_ns`` over the window's cycles, in ms (0 without cycles)."""
        return total_ns / self.cycles * 1e-6 if self.cycles else 0.0
