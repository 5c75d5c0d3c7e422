"""Names of the ``/diagnostics`` statuses, in diagnostic_updater's convention.

``diagnostic_updater`` (ROS 2) names each status it publishes
``<node name>: <task>``, the node name without namespace or leading slash
(``node.get_name()``), so the aggregator and ``rqt_robot_monitor`` group the
statuses by node. The servo and the bridge follow it:

- servo: ``servo: control loop`` (every ``diagnostics_period_s``) and
  ``servo: parameters`` (after each change of the law);
- bridge: ``bridge: simulation``.

Bags recorded before this convention carry ``/servo: servo``,
``/servo: parameters`` and ``bridge``; bag replay reads both.
"""

#: The servo's periodic status: cycles, watchdog, latency, rejections.
SERVO_TASK = 'control loop'
#: The servo's status after a change of the law (``applies_after_stamp_ns``).
PARAMETERS_TASK = 'parameters'
#: The bridge's status: step, sim time, counters, latency samples.
BRIDGE_TASK = 'simulation'


def status_name(node_name, task):
    """``<node name>: <task>`` as diagnostic_updater writes it.

    Args:
        node_name: The node's name, or its fully qualified name (``/ns/servo``):
            only the last part is used.
        task: The task's name, e.g. :data:`SERVO_TASK`.
    """
    return f"{node_name.rsplit('/', 1)[-1]}: {task}"
