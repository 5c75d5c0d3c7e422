"""Tests of takegaki_control.law.cycle_statistics: window and run counts of the servo loop."""

from types import SimpleNamespace

import numpy as np
from takegaki_control.law.cycle_statistics import CycleStatistics


def _record(saturated=False, fault=None, time_event='next', states_missed=0):
    return SimpleNamespace(saturated=np.array([saturated, False]), fault=fault,
                           time_event=time_event, states_missed=states_missed)


def test_a_window_counts_its_cycles_and_the_totals_survive_closing_it():
    """Cycles, saturations and latency extremes per window; totals accumulate over windows."""
    stats = CycleStatistics()
    stats.count_cycle(_record(saturated=True), latency_ns=2_000_000, compute_ns=100)
    stats.count_cycle(_record(), latency_ns=1_000_000, compute_ns=300)
    assert (stats.cycles, stats.saturated) == (2, 1)
    assert stats.latency_max_ns == 2_000_000 and stats.compute_max_ns == 300
    assert stats.mean_ms(stats.latency_sum_ns) == 1.5
    stats.close_window()
    assert (stats.cycles, stats.saturated, stats.cycles_total, stats.saturated_total) == (
        0, 0, 2, 1)
    assert stats.mean_ms(stats.latency_sum_ns) == 0.0


def test_faults_missed_states_time_events_and_rejections_are_counted():
    """A step's fault, missed states and time-base break, and each rejection by field."""
    stats = CycleStatistics()
    stats.count_step(_record(fault='torque_not_finite', time_event='gap', states_missed=3))
    stats.count_step(_record(time_event='restart'))
    stats.count_step(_record(time_event='next'))
    stats.count_rejection('joint_states.name', 'missing joint')
    stats.count_rejection('joint_states.name', 'twice')
    assert (stats.unsafe, stats.missed, stats.time_events) == (1, 3, 2)
    assert stats.time_events_total == {'gap': 1, 'outlier': 0, 'restart': 1}
    assert stats.rejected_by_field == {'joint_states.name': 2}
    assert stats.last_rejection == 'twice'
