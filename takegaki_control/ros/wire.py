"""The wire contract of the package's nodes: topics, stamps, adaptive-gain names, diagnostics.

ROS-free: what the servo and the bridge publish, what the recorder records
by default and what bag replay reads back, named once.

Status names follow ``diagnostic_updater`` (ROS 2), ``<node name>: <task>``,
the node name without namespace or leading slash (``node.get_name()``), so
the aggregator and ``rqt_robot_monitor`` group the statuses by node:

- servo: ``servo: control loop`` (every ``diagnostics_period_s``),
  ``servo: parameters`` (after each change of the law) and ``servo: target``
  (after each new target);
- bridge: ``bridge: simulation``.

Bags recorded before this convention carry ``/servo: servo``,
``/servo: parameters`` and ``bridge``; bag replay reads both
(:func:`former_status_names`).
"""

import numpy as np

from takegaki_control.validation import NANOSECONDS_PER_SECOND

# -- topics (SPEC 3.3) ---------------------------------------------------------------------

JOINT_STATES = '/joint_states'
CRANK_JOINT_STATES = '/crank/joint_states'
#: The crank grip's constraint force, ground truth (geometry_msgs/WrenchStamped, N).
CRANK_GRIP_WRENCH = '/crank/grip_wrench'
#: ``header.frame_id`` of the grip wrench: the simulation's world frame.
GRIP_WRENCH_FRAME = 'world'
TRUE_JOINT_STATES = '/bridge/true_joint_states'
JOINT_COMMANDS = '/joint_commands'
EFFORT_COMMANDS = '/effort_controller/commands'
TASK_STATE = '/servo/task_state'
REFERENCE = '/servo/reference'
ADAPTIVE_GAINS_TOPIC = '/servo/adaptive_gains'
TARGET = '/servo/target'
DIAGNOSTICS = '/diagnostics'
CLOCK = '/clock'
PARAMETER_EVENTS = '/parameter_events'

#: Every topic of a run, in the recorder's default order.
RUN_TOPICS = (JOINT_STATES, CRANK_JOINT_STATES, CRANK_GRIP_WRENCH, TRUE_JOINT_STATES,
              JOINT_COMMANDS, EFFORT_COMMANDS, TASK_STATE, REFERENCE, ADAPTIVE_GAINS_TOPIC,
              TARGET, DIAGNOSTICS, CLOCK, PARAMETER_EVENTS)


#: What a lock-step run records: the control path (states in, commands out), the truth,
#: the crank and its grip force, targets, diagnostics and parameter events. Bag replay
#: rebuilds the servo's task state, reference and adaptive gains from them through the
#: core servo.
REPLAY_TOPICS = (JOINT_STATES, CRANK_JOINT_STATES, CRANK_GRIP_WRENCH, TRUE_JOINT_STATES,
                 JOINT_COMMANDS, TARGET, DIAGNOSTICS, PARAMETER_EVENTS)
#: The servo's monitoring outputs (published only for matched readers, decimated by
#: ``monitor_decimation``); a real-time run records them too.
MONITOR_TOPICS = (TASK_STATE, REFERENCE, ADAPTIVE_GAINS_TOPIC)


def relative(topic):
    """The node-relative name of ``topic`` (``/joint_states`` -> ``joint_states``)."""
    return topic.lstrip('/')


# -- stamps --------------------------------------------------------------------------------

def stamp_ns(stamp):
    """A ``builtin_interfaces/Time`` as integer nanoseconds."""
    return stamp.sec * NANOSECONDS_PER_SECOND + stamp.nanosec


def stamp_parts(t_ns):
    """``(sec, nanosec)`` of a ``builtin_interfaces/Time`` for ``t_ns`` nanoseconds (>= 0)."""
    return divmod(int(t_ns), NANOSECONDS_PER_SECOND)


def stamp_s(stamp):
    """A ``builtin_interfaces/Time`` in seconds (float)."""
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_seconds(t_ns):
    """The seconds :func:`stamp_s` reads from the stamp of ``t_ns`` nanoseconds (>= 0).

    ``sec + nanosec * 1e-9`` may differ from ``t_ns / 1e9`` or ``k * P`` in the
    last bit; the in-process runner steps its servo at these times, as the servo
    node does, so lock-step runs over ROS and in process stay bit-identical.
    """
    sec, nanosec = stamp_parts(t_ns)
    return sec + nanosec * 1e-9


# -- the adaptive gains on /servo/adaptive_gains -------------------------------------------

#: The adaptive gains of (5-4), in their order on the wire.
ADAPTIVE_GAINS = ('K1', 'K2', 'K3', 'k')


def adaptive_gain_names(components):
    """Names of the ``/servo/adaptive_gains`` entries: K1, K2, K3 row-major, then k.

    ``K1.<row>.<column>`` ... ``k.<component>``, by task component name.
    """
    names = [f'{gain}.{row}.{column}' for gain in ADAPTIVE_GAINS[:3]
             for row in components for column in components]
    return names + [f'k.{component}' for component in components]


def adaptive_gain_values(gains, out=None):
    """The entries of :func:`adaptive_gain_names` from ``{K1, K2, K3: (m, m), k: (m,)}``.

    Args:
        gains: The gains by name.
        out: Array of 3 m**2 + m floats to write into, or None for a new one.
    """
    flat = np.concatenate([np.ravel(gains[name]) for name in ADAPTIVE_GAINS])
    if out is None:
        return flat
    out[:] = flat
    return out


def adaptive_gain_layout(names, components):
    """Per entry ``(gain, index)`` of ``K1.<row>.<column>`` / ``k.<component>`` names, or None.

    The inverse of :func:`adaptive_gain_names`, in whatever order ``names`` come;
    None unless they name every entry for ``components`` exactly once.
    """
    position = {name: i for i, name in enumerate(components)}
    layout, seen = [], set()
    for name in names:
        parts = name.split('.')
        try:
            if parts[0] in ADAPTIVE_GAINS[:3] and len(parts) == 3:
                entry = (parts[0], (position[parts[1]], position[parts[2]]))
            elif parts[0] == 'k' and len(parts) == 2:
                entry = ('k', position[parts[1]])
            else:
                return None
        except KeyError:
            return None
        layout.append(entry)
        seen.add(entry)
    m = len(components)
    return layout if len(seen) == 3 * m * m + m == len(layout) else None


def adaptive_gains_from(layout, values, size):
    """``{K1, K2, K3: (m, m), k: (m,)}`` from values in :func:`adaptive_gain_layout` order."""
    gains = {name: np.zeros((size, size)) for name in ADAPTIVE_GAINS[:3]}
    gains['k'] = np.zeros(size)
    for (gain, index), value in zip(layout, np.asarray(values, dtype=np.float64)):
        gains[gain][index] = value
    return gains


# -- diagnostics ---------------------------------------------------------------------------

#: diagnostic_msgs/DiagnosticStatus levels.
LEVEL_OK, LEVEL_WARN, LEVEL_ERROR = 0, 1, 2
#: The servo's periodic status: cycles, watchdog, latency, rejections.
SERVO_TASK = 'control loop'
#: The servo's status after a change of the law (``applies_after_stamp_ns``).
PARAMETERS_TASK = 'parameters'
#: The bridge's status: step, sim time, counters, latency samples.
BRIDGE_TASK = 'simulation'
#: The servo's status after it took a new target from ``/servo/target``.
TARGET_TASK = 'target'

#: Keys of the servo's ``parameters`` status: the parameters changed (space-separated)
#: and the stamp of the last state before the change acts (-1: before the first state).
KEY_CHANGED = 'changed'
KEY_APPLIES_AFTER = 'applies_after_stamp_ns'
#: Key of the servo's ``target`` status: the target taken, space-separated ``repr`` floats
#: (exact), applying after the stamp of its ``applies_after_stamp_ns``.
KEY_TARGET = 'target'
#: Keys of the servo's ``control loop`` status that bag replay reads.
KEY_CYCLES = 'cycles'
KEY_COMPUTE_MEAN_MS = 'cycle_compute_time_mean_ms'
KEY_COMPUTE_MAX_MS = 'cycle_compute_time_max_ms'
#: Prefix of the servo's per-field rejection counts (``rejected.<field>``).
KEY_REJECTED_PREFIX = 'rejected.'
#: Keys of the bridge's status that bag replay reads (``step:value`` entries).
KEY_LATENCY_SAMPLES = 'latency_samples_us'
KEY_AMPLIFIER_SATURATED = 'amplifier_saturated_steps'


def status_name(node_name, task):
    """``<node name>: <task>`` as diagnostic_updater writes it.

    Args:
        node_name: The node's name, or its fully qualified name (``/ns/servo``):
            only the last part is used.
        task: The task's name, e.g. :data:`SERVO_TASK`.
    """
    return f"{node_name.rsplit('/', 1)[-1]}: {task}"


def former_status_names(servo_node):
    """The status names of a run's servo ``servo_node`` (fully qualified) and bridge.

    Returns:
        dict: ``bridge``, ``servo``, ``parameters``, ``target`` -> the names, current and
        former.
    """
    return {'bridge': (status_name('bridge', BRIDGE_TASK), 'bridge'),
            'servo': (status_name(servo_node, SERVO_TASK), f'{servo_node}: servo'),
            'parameters': (status_name(servo_node, PARAMETERS_TASK),
                           f'{servo_node}: parameters'),
            'target': (status_name(servo_node, TARGET_TASK),)}


def diagnostic_values(status):
    """The ``key -> value`` strings of a ``DiagnosticStatus``."""
    return {kv.key: kv.value for kv in status.values}
