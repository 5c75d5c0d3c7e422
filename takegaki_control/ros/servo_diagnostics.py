"""What the servo's ``/diagnostics`` statuses say: level, message, key/values (ROS-free).

The node puts a :class:`StatusContent` into a ``diagnostic_msgs/DiagnosticStatus``
named by :func:`takegaki_control.ros.wire.status_name`; the keys are the
wire contract that bag replay and the tests read.
"""

from dataclasses import dataclass

from takegaki_control.ros import wire


@dataclass(frozen=True)
class StatusContent:
    """A diagnostics status without its name and hardware id.

    Attributes:
        level: :data:`~takegaki_control.ros.wire.LEVEL_OK`, ``LEVEL_WARN`` or ``LEVEL_ERROR``.
        message: One line for the operator.
        values: ``(key, value string)`` pairs, in order.
    """

    level: int
    message: str
    values: tuple


def control_loop_status(statistics, watchdog_state, waiting, servo_names,
                        crank_mismatches=None):
    """The ``control loop`` status of the current window.

    Args:
        statistics: The loop's :class:`~takegaki_control.law.cycle_statistics.CycleStatistics`.
        watchdog_state: ``ServoWatchdog.state``.
        waiting: No valid state yet.
        servo_names: The task component names.
        crank_mismatches: Real time, with a crank: states stepped with a crank
            reading of another stamp, over the run (None: no crank, not reported).

    Returns:
        StatusContent: ERROR for a tripped watchdog or a non-finite law torque,
        WARN for rejections, saturation, missed states, time-base breaks or
        no state yet, else OK with the cycle count.
    """
    stats = statistics
    if watchdog_state == 'tripped':
        level = wire.LEVEL_ERROR
        message = 'watchdog tripped: holding gravity compensation at the last position'
    elif stats.unsafe:
        level = wire.LEVEL_ERROR
        message = (f'law torque not finite in {stats.unsafe} cycle(s): sent the safe '
                   'command g(x)')
    elif stats.rejected or stats.saturated or stats.missed or stats.time_events or waiting:
        level = wire.LEVEL_WARN
        problems = []
        if waiting:
            problems.append('waiting for the first valid joint state')
        if stats.rejected:
            problems.append(f'{stats.rejected} input(s) rejected: {stats.last_rejection}')
        if stats.saturated:
            problems.append(f'effort saturated in {stats.saturated} cycle(s)')
        if stats.missed:
            problems.append(f'{stats.missed} state(s) missing from the stamp sequence')
        if stats.time_events:
            problems.append(f'{stats.time_events} break(s) of the time base (gap, outlier '
                            'stamp or restarted clock)')
        message = '; '.join(problems)
    else:
        level = wire.LEVEL_OK
        message = f'{stats.cycles} cycle(s)'
    cycles = stats.cycles
    values = {
        'watchdog': watchdog_state,
        wire.KEY_CYCLES: cycles,
        'cycles_total': stats.cycles_total + cycles,
        wire.KEY_COMPUTE_MEAN_MS: f'{stats.mean_ms(stats.compute_sum_ns):.4f}',
        wire.KEY_COMPUTE_MAX_MS: f'{stats.compute_max_ns * 1e-6:.4f}',
        'latency_mean_ms': f'{stats.mean_ms(stats.latency_sum_ns):.4f}',
        'latency_max_ms': (f'{stats.latency_max_ns * 1e-6:.4f}' if cycles else 'nan'),
        'saturated_cycles': stats.saturated,
        'saturated_cycles_total': stats.saturated_total + stats.saturated,
        'rejected_inputs': stats.rejected,
        'rejected_inputs_total': stats.rejected_total,
        'nonfinite_torque_cycles': stats.unsafe,
        'nonfinite_torque_cycles_total': stats.unsafe_total,
        'states_missed': stats.missed,
        'states_missed_total': stats.missed_total,
        'stamp_gaps_total': stats.time_events_total['gap'],
        'stamp_outliers_total': stats.time_events_total['outlier'],
        'clock_restarts_total': stats.time_events_total['restart'],
        'last_rejection': stats.last_rejection,
        'servo_system': ', '.join(servo_names),
    }
    if crank_mismatches is not None:
        values['crank_stamp_mismatches_total'] = crank_mismatches
    for field, count in sorted(stats.rejected_by_field.items()):
        values[f'{wire.KEY_REJECTED_PREFIX}{field}'] = count
    return StatusContent(level, message,
                         tuple((key, str(value)) for key, value in values.items()))


def parameters_status(changed, last_stamp_ns):
    """The ``parameters`` status after a change of the law (for replaying a bag).

    The change acts from the first state processed after it, i.e. the first
    with a stamp after ``applies_after_stamp_ns`` (-1: before the first state).
    ``/parameter_events`` carries the new values, but its stamp (the node
    clock) cannot tell which cycle was the first.

    Args:
        changed: The changed parameter names, sorted.
        last_stamp_ns: The stamp of the last state processed, ns, or None.
    """
    after = -1 if last_stamp_ns is None else last_stamp_ns
    return StatusContent(wire.LEVEL_OK, f"applied {', '.join(changed)}",
                         ((wire.KEY_CHANGED, ' '.join(changed)),
                          (wire.KEY_APPLIES_AFTER, str(after))))


def target_status(target, last_stamp_ns):
    """The ``target`` status after a new target from ``/servo/target`` (for replaying a bag).

    Args:
        target: The target taken (task units).
        last_stamp_ns: The stamp of the last state processed, ns, or None: the
            target acts from the first state stamped after it.
    """
    after = -1 if last_stamp_ns is None else last_stamp_ns
    values = [float(value) for value in target]
    return StatusContent(wire.LEVEL_OK, f'new target {values}',
                         ((wire.KEY_TARGET, ' '.join(repr(value) for value in values)),
                          (wire.KEY_APPLIES_AFTER, str(after))))
