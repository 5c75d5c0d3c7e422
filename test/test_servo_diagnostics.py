"""Tests of takegaki_control.ros.servo_diagnostics: the content of the servo's statuses."""

from types import SimpleNamespace

import numpy as np
from takegaki_control.law.cycle_statistics import CycleStatistics
from takegaki_control.ros import wire
from takegaki_control.ros.servo_diagnostics import control_loop_status, parameters_status


def _values(content):
    return dict(content.values)


def test_the_level_is_error_for_a_trip_or_fault_warn_for_problems_else_ok():
    """Tripped watchdog or non-finite torque: ERROR; rejections or no state yet: WARN; else OK."""
    stats = CycleStatistics()
    assert control_loop_status(stats, 'waiting', True, ('x',)).level == wire.LEVEL_WARN
    assert control_loop_status(stats, 'ok', False, ('x',)).level == wire.LEVEL_OK
    assert control_loop_status(stats, 'tripped', False, ('x',)).level == wire.LEVEL_ERROR
    stats.count_rejection('servo/target', 'out of reach')
    content = control_loop_status(stats, 'ok', False, ('x',))
    assert content.level == wire.LEVEL_WARN and 'out of reach' in content.message
    stats.count_step(SimpleNamespace(fault='torque_not_finite', states_missed=0,
                                     time_event='next'))
    assert control_loop_status(stats, 'ok', False, ('x',)).level == wire.LEVEL_ERROR


def test_the_values_carry_the_window_the_totals_and_per_field_rejections():
    """Cycle counts and times as strings under the wire keys; rejected.<field> per field."""
    stats = CycleStatistics()
    record = SimpleNamespace(saturated=np.array([False]))
    stats.count_cycle(record, latency_ns=3_000_000, compute_ns=1_000_000)
    stats.close_window()
    stats.count_cycle(record, latency_ns=1_000_000, compute_ns=2_000_000)
    stats.count_rejection('joint_states.name', 'missing joint')
    values = _values(control_loop_status(stats, 'ok', False, ('x', 'y')))
    assert values[wire.KEY_CYCLES] == '1' and values['cycles_total'] == '2'
    assert values[wire.KEY_COMPUTE_MEAN_MS] == '2.0000'
    assert values['latency_max_ms'] == '1.0000'
    assert values['rejected.joint_states.name'] == '1'
    assert values['servo_system'] == 'x, y'


def test_a_parameter_change_names_the_last_state_before_it():
    """applies_after_stamp_ns is the last stamp, or -1 before the first state."""
    assert _values(parameters_status(('W',), 5_000))[wire.KEY_APPLIES_AFTER] == '5000'
    content = parameters_status(('Q2', 'W'), None)
    assert _values(content) == {wire.KEY_CHANGED: 'Q2 W', wire.KEY_APPLIES_AFTER: '-1'}


def test_crank_stamp_mismatches_are_reported_only_with_a_crank():
    """crank_stamp_mismatches_total appears with a crank (its count), not without one."""
    stats = CycleStatistics()
    assert 'crank_stamp_mismatches_total' not in _values(
        control_loop_status(stats, 'ok', False, ('x',)))
    values = _values(control_loop_status(stats, 'ok', False, ('crank',), crank_mismatches=3))
    assert values['crank_stamp_mismatches_total'] == '3'
