"""A recorded run back as a time series: bag -> :class:`~takegaki_control.analysis.TimeSeries`.

:func:`series_from_bag` fills the in-process runner's columns from what a
run over ROS recorded (``takegaki run --transport ros`` or nodes started by
hand with the recorder), one row per servo cycle, i.e. per
``/servo/task_state`` message; messages are aligned by ``header.stamp``
(the servo echoes the state's stamp on everything it publishes):

================== =============================================================
column             source
================== =============================================================
t_s                the stamp, s
q, q_dot           the true state, ``/bridge/true_joint_states``, when the
                   bridge published it (the ROS runner asks for it when devices
                   are emulated or the servo differences positions); else
                   ``/joint_states`` position (the potentiometer reading: the
                   true angle with ideal devices) and velocity (the true
                   velocity, published when the servo's velocity source is
                   ``measured``; else ``np.gradient`` of q over t)
torque             ``/joint_commands`` effort, by joint name
saturated          abs(torque) at the servo's effort limit, or the amplifier's
                   current limit per step (the bridge's ``/diagnostics``
                   ``amplifier_saturated_steps``: one flag per ``/joint_states``
                   name)
y, y_dot           ``/servo/task_state``
y_ref, y_ref_dot,  ``/servo/reference`` (position, velocity, effort)
y_ref_ddot
error              y - y_ref, periodic components wrapped to [-pi, pi) as the
                   Servo does
potential_energy   1/2 e^T W e with the W in force at each cycle: the
                   scenario's, then each change recorded on ``/parameter_events``
                   from the cycle the servo's ``servo: parameters`` diagnostics
                   status says it applied to; with adaptation K2 of the cycle
K1, K2, K3, k      ``/servo/adaptive_gains`` (after the cycle's update (5-11))
kinetic_energy,    1/2 q_dot^T R(q) q_dot with R from the model; H-bar =
lyapunov           kinetic + potential (+ the (3-36) terms of the in-process
                   runner with the 'target' gravity bias)
cycle_latency_s    state-to-command latency of each step, wall clock, from the
                   bridge's ``/diagnostics`` ``latency_samples_us``
crank_angle        ``/crank/joint_states`` position (the crank potentiometer)
crank_rate_rad_s   ``/crank/joint_states`` velocity (the true crank rate), when the
                   bridge published it (``publish_velocity``)
handle_force_n     ``/crank/grip_wrench`` force (x, y, z): the grip constraint
                   force, ground truth (:mod:`sim_bridge.grip_wrench`)
hand_position      model kinematics of q (crank and circle/carrot references)
================== =============================================================

Not in a bag, so not in the series: ``torque_unclamped`` and ``integral``.

A lock-step run over ROS records no ``/servo/task_state``, ``/servo/reference``
or ``/servo/adaptive_gains`` (the servo's message budget): without them the
core servo is stepped again over every answered state
(:mod:`takegaki_control.runners.servo_replay`), which gives the servo's y,
y_dot, reference and gains exactly; ``ros.servo_replay`` in the metrics
counts the cycles and any rebuilt torque that differs from its command.

The scenario comes from the bag's ``custom_data`` (``takegaki_control.scenario``,
its YAML text, written by the ROS runner), else from ``scenario.yaml`` next to
the bag. :func:`write_bag_outputs` turns a bag into ``metrics.json``, figures
and ``series.npz`` (what ``takegaki analyze BAG_DIR`` does); the ``ros``
section of ``metrics.json`` summarises the bridge's and the servo's last
diagnostics, the parameter changes and the wall time, all from the bag.
"""

import math
import os

import numpy as np

from takegaki_control.analysis.cup_tilt import with_cup_columns
from takegaki_control.analysis.run_outputs import write_run_outputs
from takegaki_control.analysis.time_series import TimeSeriesBuilder
from takegaki_control.bag import bag_info, read_bag
from takegaki_control.errors import ConfigError, TakegakiError
from takegaki_control.law.law_kernel import spring_energy
from takegaki_control.law.servo_config import joint_space_map
from takegaki_control.ros import wire
from takegaki_control.ros.servo_parameters import (check_parameter, checked_parameters,
                                                   config_from_parameters, LAW_KINDS,
                                                   parameters_from_config, SPECS)
from takegaki_control.ros.wire import diagnostic_values, NANOSECONDS_PER_SECOND, stamp_ns
from takegaki_control.runners.scenario import Scenario
from takegaki_control.task import TaskSpace
from takegaki_control.validation import wrap_angle
import yaml

#: custom_data keys the ROS runner writes into the bag's metadata.yaml.
CUSTOM_DATA_SCENARIO = 'takegaki_control.scenario'
CUSTOM_DATA_SCENARIO_PATH = 'takegaki_control.scenario_path'
CUSTOM_DATA_MODE = 'takegaki_control.mode'
#: Name of the scenario file the runner leaves next to the bag.
SCENARIO_FILE = 'scenario.yaml'
TOPICS = (wire.JOINT_STATES, wire.TRUE_JOINT_STATES, wire.JOINT_COMMANDS, wire.TASK_STATE,
          wire.REFERENCE, wire.ADAPTIVE_GAINS_TOPIC, wire.CRANK_JOINT_STATES,
          wire.CRANK_GRIP_WRENCH, wire.DIAGNOSTICS, wire.PARAMETER_EVENTS)

# rcl_interfaces/ParameterType -> the ParameterValue field holding the value.
_PARAMETER_FIELDS = {1: 'bool_value', 2: 'integer_value', 3: 'double_value', 4: 'string_value',
                     5: 'byte_array_value', 6: 'bool_array_value', 7: 'integer_array_value',
                     8: 'double_array_value', 9: 'string_array_value'}


def scenario_from_bag(bag_dir):
    """The scenario of a recorded run: the bag's ``custom_data``, else ``scenario.yaml`` beside it.

    Raises:
        ConfigError: Neither holds a scenario (field ``bag``), or it is invalid.
    """
    bag_dir = os.path.abspath(os.fspath(bag_dir))
    custom_data = bag_info(bag_dir).custom_data
    text = custom_data.get(CUSTOM_DATA_SCENARIO)
    source_path = custom_data.get(CUSTOM_DATA_SCENARIO_PATH) or None
    if text is None:
        beside = os.path.join(os.path.dirname(bag_dir), SCENARIO_FILE)
        if not os.path.isfile(beside):
            raise ConfigError('bag', bag_dir, f'no {CUSTOM_DATA_SCENARIO} in custom_data and no '
                              f'{SCENARIO_FILE} next to it: give the scenario')
        with open(beside, encoding='utf-8') as stream:
            text = stream.read()
        source_path = source_path or beside
    try:
        values = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ConfigError('bag', bag_dir, f'its scenario is not valid YAML ({error})') from None
    base_dir = os.path.dirname(source_path) if source_path else None
    if base_dir is not None and not os.path.isdir(base_dir):
        base_dir = None
    return Scenario.from_dict(values, base_dir=base_dir, source_path=source_path)


def wrap_periodic(error, periodic):
    """``error`` with its periodic components wrapped to [-pi, pi), as ``Servo.step`` does."""
    error = np.array(error, dtype=float)
    if periodic is not None and np.any(periodic):
        error[..., periodic] = wrap_angle(error[..., periodic])
    return error


def parameter_value(value):
    """The Python value of an ``rcl_interfaces/ParameterValue`` (None if not set)."""
    field = _PARAMETER_FIELDS.get(value.type)
    if field is None:
        return None
    result = getattr(value, field)
    return list(result) if isinstance(result, (list, tuple, np.ndarray)) else result


def _number(text):
    try:
        value = float(text)
    except (TypeError, ValueError):
        return text
    if not math.isfinite(value):
        return None
    return int(value) if value.is_integer() and 'e' not in text and '.' not in text else value


class _Indexed:
    """Maps a message's names onto a fixed order (cached per name list)."""

    def __init__(self, names):
        self.names = tuple(names)
        self._cache = {}

    def index(self, names):
        """Indices into the message's arrays for ``self.names``, or None if some are missing."""
        key = tuple(names)
        index = self._cache.get(key)
        if index is None and key not in self._cache:
            positions = {name: i for i, name in enumerate(key)}
            index = (None if any(name not in positions for name in self.names)
                     else np.array([positions[name] for name in self.names], dtype=np.intp))
            self._cache[key] = index
        return index

    def take(self, names, values):
        """``values`` in ``self.names`` order, or None (a name missing, or too few values)."""
        index = self.index(names)
        if index is None or len(values) != len(names):
            return None
        return np.asarray(values, dtype=np.float64)[index]


class _Recording:
    """The messages of one bag, by stamp."""

    def __init__(self, bag_dir, joint_names, component_names, servo_node):
        self.states, self.commands, self.task_states = {}, {}, {}
        self.true_states = {}
        self.references, self.cranks, self.adaptive = {}, {}, {}
        self.crank_rates, self.grip_forces = {}, {}
        self._adaptive_layouts = {}
        self._components = tuple(component_names)
        self.latency_us, self.amplifier_saturated = {}, {}
        self.parameter_events, self.parameter_markers, self.targets = [], [], []
        self.bridge_values, self.servo_values = None, None
        self.servo_compute = [0, 0.0, 0.0]  # cycles, sum of ms, max ms
        self.state_joint_names = None
        self.counts = dict.fromkeys(('joint_states', 'joint_commands', 'task_states',
                                     'references', 'rejected_rows'), 0)
        self._joints, self._components_index = _Indexed(joint_names), _Indexed(component_names)
        self._servo_node = servo_node
        self._status_names = wire.former_status_names(servo_node)
        for topic, _, message in read_bag(bag_dir, topics=TOPICS):
            self._READERS[topic](self, message)

    def _diagnostics(self, message):
        names = self._status_names
        for status in message.status:
            if status.name in names['bridge']:
                self._bridge_status(diagnostic_values(status))
            elif status.name in names['servo']:
                self._servo_status(diagnostic_values(status))
            elif status.name in names['parameters']:
                values = diagnostic_values(status)
                self.parameter_markers.append(
                    (int(values.get(wire.KEY_APPLIES_AFTER, -1)),
                     values.get(wire.KEY_CHANGED, '').split()))
            elif status.name in names['target']:
                values = diagnostic_values(status)
                try:
                    self.targets.append((int(values.get(wire.KEY_APPLIES_AFTER, -1)),
                                         [float(v) for v in values[wire.KEY_TARGET].split()]))
                except (KeyError, ValueError):
                    continue

    def _parameter_event(self, message):
        if message.node == self._servo_node:
            changes = {p.name: parameter_value(p.value) for p in
                       list(message.new_parameters) + list(message.changed_parameters)}
            self.parameter_events.append((stamp_ns(message.stamp), changes))

    def _joint_state(self, message):
        self.counts['joint_states'] += 1
        t_ns = stamp_ns(message.header.stamp)
        q = self._joints.take(message.name, message.position)
        if q is None or t_ns in self.states:
            return
        velocity = None
        if len(message.velocity):
            velocity = self._joints.take(message.name, message.velocity)
        self.states[t_ns] = (q, velocity)
        if self.state_joint_names is None:
            self.state_joint_names = list(message.name)

    def _true_joint_state(self, message):
        q = self._joints.take(message.name, message.position)
        q_dot = self._joints.take(message.name, message.velocity)
        if q is not None and q_dot is not None:
            self.true_states.setdefault(stamp_ns(message.header.stamp), (q, q_dot))

    def _joint_command(self, message):
        self.counts['joint_commands'] += 1
        t_ns = stamp_ns(message.header.stamp)
        torque = self._joints.take(message.name, message.effort)
        if torque is not None and t_ns not in self.commands:  # the answer comes first
            self.commands[t_ns] = torque

    def _task_state(self, message):
        self.counts['task_states'] += 1
        y = self._components_index.take(message.name, message.position)
        y_dot = self._components_index.take(message.name, message.velocity)
        if y is None or y_dot is None:
            self.counts['rejected_rows'] += 1
            return
        self.task_states.setdefault(stamp_ns(message.header.stamp), (y, y_dot))

    def _reference(self, message):
        self.counts['references'] += 1
        sample = tuple(self._components_index.take(message.name, values) for values in
                       (message.position, message.velocity, message.effort))
        if all(value is not None for value in sample):
            self.references.setdefault(stamp_ns(message.header.stamp), sample)

    def _adaptive_message(self, message):
        gains = self._adaptive_gains(message.name, message.position)
        if gains is not None:
            self.adaptive.setdefault(stamp_ns(message.header.stamp), gains)

    def _crank_state(self, message):
        t_ns = stamp_ns(message.header.stamp)
        if len(message.position):
            self.cranks.setdefault(t_ns, float(message.position[0]))
        if len(message.velocity):
            self.crank_rates.setdefault(t_ns, float(message.velocity[0]))

    def _grip_wrench(self, message):
        force = message.wrench.force
        self.grip_forces.setdefault(stamp_ns(message.header.stamp),
                                    np.array([force.x, force.y, force.z], dtype=np.float64))

    #: topic -> reader of its messages.
    _READERS = {
        wire.DIAGNOSTICS: _diagnostics,
        wire.PARAMETER_EVENTS: _parameter_event,
        wire.JOINT_STATES: _joint_state,
        wire.TRUE_JOINT_STATES: _true_joint_state,
        wire.JOINT_COMMANDS: _joint_command,
        wire.TASK_STATE: _task_state,
        wire.REFERENCE: _reference,
        wire.ADAPTIVE_GAINS_TOPIC: _adaptive_message,
        wire.CRANK_JOINT_STATES: _crank_state,
        wire.CRANK_GRIP_WRENCH: _grip_wrench,
    }

    def _adaptive_gains(self, names, values):
        """``{K1, K2, K3: (m, m), k: (m,)}`` from a ``/servo/adaptive_gains`` message."""
        key = tuple(names)
        layout = self._adaptive_layouts.get(key)
        if layout is None and key not in self._adaptive_layouts:
            layout = self._adaptive_layouts[key] = wire.adaptive_gain_layout(
                key, self._components)
        if layout is None or len(values) != len(names):
            return None
        return wire.adaptive_gains_from(layout, values, len(self._components))

    def _servo_status(self, values):
        self.servo_values = values
        try:
            cycles = int(values.get(wire.KEY_CYCLES, 0))
            mean_ms = float(values.get(wire.KEY_COMPUTE_MEAN_MS, 'nan'))
            max_ms = float(values.get(wire.KEY_COMPUTE_MAX_MS, 'nan'))
        except ValueError:
            return
        if cycles > 0 and math.isfinite(mean_ms) and math.isfinite(max_ms):
            compute = self.servo_compute
            compute[0] += cycles
            compute[1] += cycles * mean_ms
            compute[2] = max(compute[2], max_ms)

    def _bridge_status(self, values):
        self.bridge_values = values
        for entry in values.get(wire.KEY_LATENCY_SAMPLES, '').split():
            step, _, latency = entry.partition(':')
            self.latency_us[int(step)] = float(latency)
        for entry in values.get(wire.KEY_AMPLIFIER_SATURATED, '').split():
            step, _, bits = entry.partition(':')
            self.amplifier_saturated[int(step)] = [bit == '1' for bit in bits]


class _GainSchedule:
    """The stiffness W in force at each cycle: the scenario's, then each recorded change.

    The servo's parameters start as the scenario's; each ``/parameter_events``
    message of the servo updates them, and one that changes a law parameter is
    paired (in order) with the servo's ``parameters`` diagnostics status,
    which names the last state before the change took effect. A change with
    no such status (another servo) applies after its event's stamp.
    """

    def __init__(self, scenario, events, markers):
        model = scenario.model
        values = checked_parameters(parameters_from_config(scenario.servo))
        self.changes = []  # (applies_after_ns, W, {name: value})
        self.initial_W = np.asarray(scenario.servo.gains.W, dtype=float)
        markers = list(markers)
        for event_ns, changes in events:
            changed = {}
            for name, value in changes.items():
                if name not in SPECS or SPECS[name].read_only:
                    continue
                try:
                    value = check_parameter(name, value)
                except TakegakiError:
                    continue
                if value != values[name]:
                    changed[name] = value
            if not changed:
                continue
            values.update(changed)
            after_ns = event_ns
            if any(SPECS[name].apply in LAW_KINDS for name in changed) and markers:
                after_ns = markers.pop(0)[0]
            try:
                W = np.asarray(config_from_parameters(values, model).gains.W, dtype=float)
            except TakegakiError:
                W = None
            self.changes.append((after_ns, W, changed))

    def stiffness(self, t_ns):
        """The W of the cycle stamped ``t_ns`` (None if it cannot be known)."""
        W = self.initial_W
        for after_ns, new_W, _ in self.changes:
            if t_ns > after_ns:
                W = new_W
        return W

    def summary(self, first_ns):
        """JSON list of the changes: the first cycle time they applied to and the values."""
        return [{'applies_after_t_s': max(after_ns, first_ns - 1) / NANOSECONDS_PER_SECOND,
                 'parameters': changed} for after_ns, _, changed in self.changes]


def _metadata(scenario, task, bag_dir, mode):
    from takegaki_control.runners.inprocess_runner import component_units
    metadata = {
        'scenario': scenario.name, 'description': scenario.description,
        'source': 'ros_bag', 'bag': os.path.abspath(bag_dir), 'mode': mode,
        'period_s': scenario.period_s, 'physics_step_s': scenario.physics_step_s,
        'computation_delay_cycles': scenario.computation_delay_cycles,
        'reference_kind': scenario.servo.reference.kind,
        'gravity_bias': scenario.servo.gravity_bias,
        'adaptive': scenario.servo.adaptive is not None,
        'component_units': component_units(task), 'urdf': scenario.urdf_path,
    }
    names = task.names
    if scenario.servo.system == 'cylindrical' or ('r' in names and 'phi' in names):
        metadata['xy_reference'] = {'centre_world': list(scenario.servo.cylinder_centre),
                                    'radius': 'r', 'angle': 'phi'}
    return metadata


def series_from_bag(bag_dir, scenario=None, servo_node='/servo'):
    """Rebuild a run's :class:`~takegaki_control.analysis.TimeSeries` from its bag.

    Args:
        bag_dir: rosbag2 bag directory.
        scenario: The run's scenario; default :func:`scenario_from_bag`.
        servo_node: Fully qualified name of the servo node.

    Returns:
        TimeSeries: One row per servo cycle (columns: module docstring).

    Raises:
        ConfigError: Not a bag, no scenario, or no servo cycle in the bag.
    """
    if scenario is None:
        scenario = scenario_from_bag(bag_dir)
    model = scenario.model
    config = scenario.servo
    task = TaskSpace.from_spec(model, config.system, config.cylinder_centre)
    names, joint_names = task.names, tuple(model.joint_names)
    recording = _Recording(bag_dir, joint_names, names, servo_node)
    replayed = None
    if not recording.task_states:
        replayed = _replay_servo(scenario, recording)
    stamps = _cycle_stamps(recording)
    if not stamps:
        raise ConfigError('bag', os.fspath(bag_dir), 'holds no servo cycle: no '
                          '/servo/task_state message with the components '
                          f'{list(names)} and no /joint_states or /joint_commands message')
    period_ns = round(scenario.period_s * NANOSECONDS_PER_SECOND)
    schedule = _GainSchedule(scenario, recording.parameter_events, recording.parameter_markers)
    limits = model.effort_limits if config.effort_limits is None else config.effort_limits
    limits = np.asarray(limits, dtype=float)
    amplifier_order = None
    if recording.amplifier_saturated and recording.state_joint_names is not None:
        amplifier_order = _Indexed(joint_names).index(recording.state_joint_names)
    periodic = task.periodic if task.periodic.any() else None
    t_s = np.array(stamps, dtype=np.int64) / NANOSECONDS_PER_SECOND
    q = np.full((len(stamps), model.dof), np.nan)
    q_dot = np.full_like(q, np.nan)
    measured_velocity = True
    states = recording.true_states or recording.states
    for i, t_ns in enumerate(stamps):
        state = states.get(t_ns)
        if state is not None:
            q[i] = state[0]
            if state[1] is not None:
                q_dot[i] = state[1]
            else:
                measured_velocity = False
    if not measured_velocity and len(stamps) > 1:
        q_dot = np.gradient(q, t_s, axis=0)
    task_states = _task_states(recording, task, stamps, q, q_dot)
    first = next((task_states[t] for t in stamps if t in task_states), None)
    target_bias = _target_bias(scenario, task, None if first is None else first[0])
    mode = (bag_info(bag_dir).custom_data.get(CUSTOM_DATA_MODE)
            or (recording.bridge_values or {}).get('mode', 'unknown'))
    builder = TimeSeriesBuilder(names, joint_names, _metadata(scenario, task, bag_dir, mode))
    adaptive = config.adaptive is not None
    lockstep = mode == 'lockstep'
    trace = scenario.draws_hand_trace
    stiffness = config.adaptive.K2 if adaptive else None  # K2 in use, adaptive runs
    for i, t_ns in enumerate(stamps):
        row = {'t_s': t_s[i], 'answered': t_ns in recording.commands}
        task_state = task_states.get(t_ns)
        if task_state is not None:
            row['y'], row['y_dot'] = y, y_dot = task_state
        q_i, q_dot_i = q[i], q_dot[i]
        finite_state = np.all(np.isfinite(q_i))
        if finite_state:
            row['q'] = q_i
            row['q_dot'] = q_dot_i
        torque = recording.commands.get(t_ns)
        if torque is not None:
            row['torque'] = torque
            saturated = np.abs(torque) >= limits
            step = t_ns // period_ns
            flags = recording.amplifier_saturated.get(step)
            if (flags is not None and amplifier_order is not None
                    and len(flags) == len(recording.state_joint_names)):
                saturated = saturated | np.asarray(flags, dtype=bool)[amplifier_order]
            row['saturated'] = saturated
        gains = recording.adaptive.get(t_ns)
        if gains is not None:
            row.update(gains)
        used_stiffness = stiffness
        if gains is not None:
            stiffness = gains['K2']
        reference = recording.references.get(t_ns)
        if reference is not None and task_state is not None:
            row['y_ref'], row['y_ref_dot'], row['y_ref_ddot'] = reference
            error = wrap_periodic(y - reference[0], periodic)
            row['error'] = error
            if adaptive:
                W = used_stiffness  # the K2 this cycle's torque used: before its update (5-11)
            else:
                W = schedule.stiffness(t_ns)
            if W is not None and W.shape == (len(names), len(names)):
                row['potential_energy'] = spring_energy(error, W)
        if finite_state and np.all(np.isfinite(q_dot_i)):
            kinetic = model.kinetic_energy(q_i, q_dot_i)  # as the in-process runner's
            row['kinetic_energy'] = kinetic
            if 'potential_energy' in row:
                lyapunov = kinetic + row['potential_energy']
                if target_bias is not None:
                    q_bar, potential_bar, gravity_bar = target_bias
                    lyapunov += (model.potential(q_i) - potential_bar
                                 - float(gravity_bar @ (q_i - q_bar)))
                row['lyapunov'] = lyapunov
        latency_us = recording.latency_us.get(t_ns // period_ns)
        if latency_us is not None and t_ns % period_ns == 0:
            row['cycle_latency_s'] = latency_us * 1e-6
        if lockstep:
            row['missed'] = False  # the bridge waits for every command: no deadline to miss
        if t_ns in recording.cranks:
            row['crank_angle'] = recording.cranks[t_ns]
        if t_ns in recording.crank_rates:
            row['crank_rate_rad_s'] = recording.crank_rates[t_ns]
        if t_ns in recording.grip_forces:
            row['handle_force_n'] = recording.grip_forces[t_ns]
        if trace and finite_state:
            row['hand_position'] = model.kinematics(q_i).hand_position.copy()
        builder.append(row)
    series = builder.build()
    if scenario.analysis.get('cup') is not None:  # the carried cup's tilt (thesis 7-3 ... 7-5)
        series = with_cup_columns(series, model, scenario.analysis['cup'], scenario.gravity_mps2)
    series.metadata['ros'] = _ros_section(recording, schedule, stamps, scenario, mode)
    series.metadata['loop'] = _loop_section(recording, stamps, mode)
    if replayed is not None:
        series.metadata['ros']['servo_replay'] = replayed
    return series


def _cycle_stamps(recording):
    """The stamps of the run's cycles: every state recorded (answered or not), sorted.

    States come from ``/servo/task_state`` and the bridge's ``/joint_states``
    (and true states); only without either are the commands' stamps used.
    """
    grid = set(recording.task_states) | set(recording.states) | set(recording.true_states)
    if not grid:
        grid = set(recording.commands)
    return sorted(grid)


def _task_states(recording, task, stamps, q, q_dot):
    """``stamp -> (y, y_dot)``: the servo's ``/servo/task_state``, else from the state.

    A cycle whose task state was not recorded (not published that cycle, or
    lost) takes y = phi(q) and y_dot = J(q) q_dot of the recorded state (the
    true state where the bridge published it, so close to, not equal to, the
    servo's estimate from its readings); a crank coordinate needs the crank
    reading of the cycle. Cycles with neither stay out.
    """
    result = dict(recording.task_states)
    needs_crank = bool(task.needs_measurements)
    for i, t_ns in enumerate(stamps):
        if t_ns in result or not np.all(np.isfinite(q[i])):
            continue
        measured = None
        if needs_crank:
            if t_ns not in recording.cranks:
                continue
            measured = {name: recording.cranks[t_ns] for name in task.needs_measurements}
        y, jacobian = task.evaluate(q[i], measured)
        y_dot = jacobian @ q_dot[i] if np.all(np.isfinite(q_dot[i])) else np.full(len(y), np.nan)
        result[t_ns] = (np.array(y, dtype=float), y_dot)
    return result


def _replay_servo(scenario, recording):
    """Fill the task states, references and gains of a bag without them by the core servo.

    Every recorded state that a command answered is stepped again
    (:class:`~takegaki_control.runners.servo_replay.ServoReplay`), in stamp order.

    Returns:
        dict: ``cycles`` stepped and ``command_mismatches`` (rebuilt torque != command).
    """
    from takegaki_control.runners.servo_replay import ServoReplay
    replay = ServoReplay(scenario, recording.parameter_events, recording.parameter_markers,
                         recording.targets)
    for t_ns in sorted(set(recording.states) & set(recording.commands)):
        q, q_dot = recording.states[t_ns]
        record = replay.step(t_ns, q, q_dot, recording.cranks.get(t_ns),
                             recording.commands[t_ns])
        if record is None:
            continue
        recording.task_states[t_ns] = (record.y.copy(), record.y_dot.copy())
        recording.references[t_ns] = (record.y_ref.copy(), record.y_ref_dot.copy(),
                                      record.y_ref_ddot.copy())
        if record.adaptive is not None:
            recording.adaptive[t_ns] = {name: np.array(value, dtype=float)
                                        for name, value in record.adaptive.items()}
    return {'cycles': len(replay.records), 'command_mismatches': replay.command_mismatches}


def _target_bias(scenario, task, y0):
    """(q_bar, V(q_bar), g(q_bar)) for the 'target' gravity bias of (3-36), else None."""
    config = scenario.servo
    if config.gravity_bias != 'target':
        return None
    target = config.reference.target
    if target is None and y0 is None:
        return None
    if target is None:
        target = y0 + config.reference.delta
    model = scenario.model
    q_bar = np.linalg.solve(joint_space_map(task), target)
    return q_bar, model.potential(q_bar), model.gravity(q_bar)


def _ros_section(recording, schedule, stamps, scenario, mode):
    """What the bag says about the run itself (counts, diagnostics, gain changes, speed)."""
    bridge = {key: _number(value) for key, value in (recording.bridge_values or {}).items()
              if key not in (wire.KEY_LATENCY_SAMPLES, wire.KEY_AMPLIFIER_SATURATED)}
    servo = {key: _number(value) for key, value in (recording.servo_values or {}).items()}
    section = {
        'mode': mode,
        'states_recorded': recording.counts['joint_states'],
        'cycles_recorded': len(stamps),
        'commands_recorded': recording.counts['joint_commands'],
        'cycles_without_command': sum(1 for t in stamps if t not in recording.commands),
        'bridge': bridge, 'servo': servo,
        'servo_compute_ms': _compute_summary(recording.servo_compute),
        'parameter_changes': schedule.summary(stamps[0]),
    }
    wall_s = bridge.get('wall_time_s')
    sim_s = bridge.get('sim_time_s')
    if isinstance(wall_s, (int, float)) and isinstance(sim_s, (int, float)) and wall_s > 0:
        section['wall_time_s'] = wall_s
        section['real_time_factor'] = sim_s / wall_s
        section['steps_per_s'] = sim_s / scenario.period_s / wall_s
    return section


def _bridge_count(values, key):
    """A non-negative integer counter of the bridge's last status, or None."""
    try:
        count = int((values or {}).get(key, ''))
    except ValueError:
        return None
    return count if count >= 0 else None


def _loop_section(recording, stamps, mode):
    """What the control loop did, for the metrics: states published, answered, steps missed.

    ``states_published``: the bridge's last step + 1 (its last ``/diagnostics``),
    else the states recorded; ``answered``: the states the bridge took an
    answer to (its ``latency_samples_us``, whatever the recorder got), else
    those with a recorded command; ``answers_recorded``: states with a
    recorded command; ``steps_missed`` and ``late_commands``: the bridge's
    counters (real time: ticks that came too late to step on time, commands
    older than a period).
    """
    step = _bridge_count(recording.bridge_values, 'step')
    recorded = sum(1 for t in stamps if t in recording.commands)
    answered = len(recording.latency_us) if recording.latency_us else recorded
    return {
        'mode': mode,
        'states_published': max(len(stamps), step + 1) if step is not None else len(stamps),
        'states_recorded': len(stamps),
        'answered': max(answered, recorded),
        'answers_recorded': recorded,
        'steps': step,
        'steps_missed': _bridge_count(recording.bridge_values, 'missed_cycles'),
        'late_commands': _bridge_count(recording.bridge_values, 'late_commands'),
    }


def _compute_summary(compute):
    cycles, total_ms, max_ms = compute
    if not cycles:
        return None
    return {'cycles': cycles, 'mean': total_ms / cycles, 'max': max_ms}


def write_bag_outputs(bag_dir, out_dir=None, scenario=None, compare_bag_dir=None, extra=None):
    """Recompute a run's ``metrics.json``, figures and ``series.npz`` from its bag.

    Args:
        bag_dir: The run's bag.
        out_dir: Output directory; default the bag's parent directory.
        scenario: The run's scenario; default :func:`scenario_from_bag`.
        compare_bag_dir: The comparison run's bag (a ``compare`` section);
            default ``<bag_dir>_<label>`` if it exists.
        extra: Mapping merged into the top level of ``metrics.json``.

    Returns:
        dict: The metrics written.
    """
    bag_dir = os.path.abspath(os.fspath(bag_dir))
    if out_dir is None:
        out_dir = os.path.dirname(bag_dir)
    if scenario is None:
        scenario = scenario_from_bag(bag_dir)
    series = series_from_bag(bag_dir, scenario)
    compare_series = None
    compared = scenario.compared()
    if compared is not None:
        if compare_bag_dir is None:
            candidate = f'{bag_dir}_{scenario.compare_label}'
            compare_bag_dir = candidate if os.path.isdir(candidate) else None
        if compare_bag_dir is not None:
            compare_series = series_from_bag(compare_bag_dir, compared)
    sections = {'ros': series.metadata['ros']}
    sections.update(extra or {})
    return write_run_outputs(series, out_dir, scenario, compare_series=compare_series,
                             extra=sections)
