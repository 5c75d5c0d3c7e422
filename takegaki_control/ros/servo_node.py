"""Servo node: a thin ROS 2 adapter over :class:`~takegaki_control.law.servo.Servo`.

Each ``/joint_states`` message (event-driven) is mapped by joint name into
the model's joint order, stepped through the core servo with its header
stamp as servo time, and answered on ``/joint_commands`` (JointState effort
by name, the state's stamp echoed) and ``/effort_controller/commands``
(Float64MultiArray in URDF order, the ros2_control forward-command
convention); the task state and the reference go to ``/servo/task_state``
and ``/servo/reference``, and with adaptation the gains after the cycle's
update (5-11) to ``/servo/adaptive_gains`` (JointState: names
:func:`adaptive_gain_names`, position = values, the state's stamp). A
malformed, partial, non-finite, implausible (``plausibility``) or stale
(``time_base``) state is rejected with a reason, counted in ``/diagnostics``
and not answered, so the bridge holds or its watchdog acts; a cycle whose
law torque is not finite is answered with the safe g(x) and reported ERROR.

Parameters are declared once from :data:`takegaki_control.ros.servo_parameters.PARAMETERS`
and every set is validated as a whole before it applies: a gain change acts at
the next cycle, a change of servo system or reference rebuilds the servo with a
new reference from the current y. A multi-parameter ``set_parameters`` request
whose writable parameters form a valid combination applies them together (like
``set_parameters_atomically``); otherwise each parameter is tried alone, as
rclpy does.

Watchdog: with no valid state for ``watchdog_timeout_s`` (node clock), the
node reports ERROR and publishes the safe command u = g(x_last), gravity
compensation at the last position with zero task force and no damping.

Run: ``servo --ros-args --params-file config/params/cacs_si.yaml`` (see
``docs/servo_node.md``).
"""

import array
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from takegaki_control.errors import InputError, TakegakiError
from takegaki_control.law.joint_state_input import JointStateReader
from takegaki_control.law.servo import FAULT_TORQUE_NOT_FINITE, Servo
from takegaki_control.ros.diagnostic_names import PARAMETERS_TASK, SERVO_TASK, status_name
from takegaki_control.ros.node_runtime import (GuardedParameterService, LATEST_QOS,
                                               LATEST_RELIABLE_QOS, LOCKSTEP_QOS,
                                               malformed_parameters, RELIABLE_QOS, run_node,
                                               spin_node)
from takegaki_control.ros.servo_parameters import (check_parameter, coerce_parameter,
                                                   config_from_parameters, descriptor_fields,
                                                   model_from_parameters, PARAMETERS, SPECS)

#: Exit status for an invalid configuration (as the recorder's).
EXIT_CONFIG_ERROR = 2

_PARAMETER_TYPES = {
    'bool': Parameter.Type.BOOL,
    'double': Parameter.Type.DOUBLE,
    'string': Parameter.Type.STRING,
    'double_array': Parameter.Type.DOUBLE_ARRAY,
}

#: Lock-step: poll period (steady) for the command publisher's first match.
_DEFER_POLL_S = 0.005
#: Kinds of parameter change that alter the law (see servo_parameters ``apply``).
_LAW_KINDS = frozenset(('gains', 'adaptive', 'target', 'rebuild'))
_CRANK_JOINT = 'crank'


def adaptive_gain_names(components):
    """Names of the ``/servo/adaptive_gains`` entries: K1, K2, K3 row-major, then k.

    ``K1.<row>.<column>`` ... ``k.<component>``, by task component name.
    """
    names = [f'{gain}.{row}.{column}' for gain in ('K1', 'K2', 'K3')
             for row in components for column in components]
    return names + [f'k.{component}' for component in components]


def _descriptor(spec):
    fields = descriptor_fields(spec)
    descriptor = ParameterDescriptor(
        name=spec.name, type=_PARAMETER_TYPES[spec.value_type].value,
        description=fields['description'],
        additional_constraints=fields['additional_constraints'],
        read_only=fields['read_only'])
    if fields['range'] is not None:
        low, high = fields['range']
        descriptor.floating_point_range = [FloatingPointRange(from_value=low, to_value=high,
                                                              step=0.0)]
    return descriptor


def _shared_field(message, field, size):
    """Give ``message.field`` a float64 array of ``size``; return a numpy view writing into it.

    The generated setter copies what it is given, so the view is taken from the
    array the message holds afterwards.
    """
    setattr(message, field, array.array('d', bytes(8 * size)))
    return np.frombuffer(getattr(message, field), dtype=np.float64)


class _CombinedParameterService(GuardedParameterService):
    """Parameter services whose multi-parameter ``set_parameters`` validates the combination.

    The writable parameters of a request with several are first tried
    atomically; if that combination is valid they all succeed together (so a
    new servo system and gains of its new size can be set in one call, or
    loaded from one file by ``ros2 param load``). Otherwise, and for read-only
    or undeclared ones, each parameter is tried alone, which is rclpy's behaviour.
    """

    def _set_parameters_callback(self, request, response):
        if malformed_parameters(request.parameters):
            return super()._set_parameters_callback(request, response)
        node = self._get_node()
        parameters = [Parameter.from_parameter_msg(p) for p in request.parameters]
        writable = [p for p in parameters if node.has_parameter(p.name)
                    and not node.describe_parameter(p.name).read_only]
        if len(writable) > 1 and node.set_parameters_atomically(writable).successful:
            for parameter in parameters:
                if any(parameter is p for p in writable):
                    response.results.append(SetParametersResult(successful=True))
                else:
                    response.results.extend(super()._set_parameters_callback(
                        type(request)(parameters=[parameter.to_parameter_msg()]),
                        type(response)()).results)
            return response
        return super()._set_parameters_callback(request, response)


class _RunStatistics:
    """Per-window cycle statistics for /diagnostics (no allocation per cycle)."""

    def __init__(self):
        self.cycles_total = 0
        self.saturated_total = 0
        self.rejected_total = 0
        self.rejected_by_field = {}
        self.last_rejection = ''
        self.unsafe_total = 0
        self.missed_total = 0
        self.time_events_total = {'gap': 0, 'outlier': 0, 'restart': 0}
        self.reset_window()

    def reset_window(self):
        self.cycles = 0
        self.compute_sum_ns = 0
        self.compute_max_ns = 0
        self.latency_sum_ns = 0
        self.latency_max_ns = -math.inf
        self.saturated = 0
        self.rejected = 0
        self.unsafe = 0
        self.missed = 0
        self.time_events = 0


class ServoNode(Node):
    """The ``servo`` node (SPEC 3.3, 3.4).

    Args:
        node_name: Node name (default ``servo``).
        **kwargs: Passed to ``rclpy.node.Node`` (``context``, ``parameter_overrides`` ...).

    Raises:
        TakegakiError: The URDF or a parameter is invalid (the reason names the parameter).
        rclpy.exceptions.ParameterException: A parameter override has the wrong type.
    """

    def __init__(self, node_name='servo', **kwargs):
        """Declare the parameters, load the model, build the servo and the topics."""
        start_services = kwargs.pop('start_parameter_services', True)
        super().__init__(node_name, start_parameter_services=False, **kwargs)
        self._values = {spec.name: self._declare(spec) for spec in PARAMETERS}
        self._make_use_sim_time_read_only()
        self.model = self._load_model()
        config = config_from_parameters(self._values, self.model)
        self.joint_names = tuple(self.model.joint_names)
        self._stats = _RunStatistics()
        self._pending = None
        self._reader = JointStateReader(self.joint_names)
        self._last_q = None
        self._last_valid_ns = None
        self._watchdog_tripped = False
        self._measured = {}
        self._crank_subscription = None

        lockstep = self._values['lockstep']
        self._deferred = False
        self._defer_timer = None
        self._answer_matched = not lockstep
        self._last_stamp_ns = None
        self._state_qos = RELIABLE_QOS if lockstep else LATEST_QOS
        output_qos = LOCKSTEP_QOS if lockstep else LATEST_RELIABLE_QOS  # keep-all: no loss
        n = len(self.joint_names)
        self._command = JointState()
        self._command.name = list(self.joint_names)
        self._command_effort = _shared_field(self._command, 'effort', n)
        self._effort = Float64MultiArray()
        self._effort_data = _shared_field(self._effort, 'data', n)
        self._task_state = JointState()
        self._reference = JointState()
        self._output_qos = output_qos
        self._adaptive = JointState()
        self._adaptive_publisher = None
        self._install_servo(config)

        self._command_publisher = self.create_publisher(JointState, 'joint_commands', output_qos)
        self._effort_publisher = self.create_publisher(
            Float64MultiArray, 'effort_controller/commands', output_qos)
        self._task_publisher = self.create_publisher(JointState, 'servo/task_state', output_qos)
        self._reference_publisher = self.create_publisher(JointState, 'servo/reference',
                                                          output_qos)
        self._diagnostics_publisher = self.create_publisher(DiagnosticArray, 'diagnostics',
                                                            RELIABLE_QOS)
        self.create_subscription(JointState, 'joint_states', self._on_joint_state,
                                 self._state_qos)
        self.create_subscription(Float64MultiArray, 'servo/target', self._on_target, RELIABLE_QOS)
        self._steady_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self._watchdog_timer = None
        self._diagnostics_timer = None
        self._start_timers()

        if start_services:
            self._parameter_service = _CombinedParameterService(self)
        self.add_pre_set_parameters_callback(self._coerce_parameters)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.get_logger().info(
            f'servo ready: {n} joints {list(self.joint_names)}, task {list(self.servo.names)}, '
            f"{'lock-step (reliable)' if lockstep else 'real-time (best effort)'} states")

    # -- set-up ----------------------------------------------------------------------------

    def _declare(self, spec):
        """Declare one parameter from its table entry; return its checked value."""
        descriptor = _descriptor(spec)
        parameter_type = _PARAMETER_TYPES[spec.value_type]
        empty_default = spec.value_type == 'double_array' and not spec.default
        try:
            if empty_default:
                # An empty list has no inferable type: declare the type, then the value.
                self.declare_parameter(spec.name, parameter_type, descriptor)
            else:
                self.declare_parameter(spec.name, spec.default, descriptor)
        except InvalidParameterTypeException:
            # e.g. W: [30, 30, 30, 5] (integers) in a params file: take it as doubles.
            override = getattr(self, '_parameter_overrides', {}).get(spec.name)
            value = coerce_parameter(spec.name, None if override is None else override.value)
            if spec.value_type == 'double_array' and not value:
                self.declare_parameter(spec.name, parameter_type, _descriptor(spec),
                                       ignore_override=True)
                self.set_parameters([Parameter(spec.name, parameter_type, [])])
            else:
                self.declare_parameter(spec.name, value, _descriptor(spec), ignore_override=True)
        parameter = self.get_parameter_or(spec.name)
        if parameter.type_ == Parameter.Type.NOT_SET:
            self.set_parameters([Parameter(spec.name, parameter_type, list(spec.default))])
            parameter = self.get_parameter(spec.name)
        return check_parameter(spec.name, parameter.value)

    def _make_use_sim_time_read_only(self):
        """``use_sim_time`` is read at start-up only: a change mid-run would stop the clock."""
        descriptor = ParameterDescriptor(
            name='use_sim_time', type=Parameter.Type.BOOL.value, read_only=True,
            description='take the node clock from /clock (read-only after start-up: a '
                        'change mid-run would stop the watchdog and the stamp checks)')
        self.set_descriptor('use_sim_time', descriptor)

    def _load_model(self):
        return model_from_parameters(self._values)[1]

    def _install_servo(self, config):
        """Make a new Servo current; its reference starts from the y of the next state."""
        servo = Servo(self.model, config, clock_jump_s=self._values['clock_jump_s'] or None)
        names = list(servo.names)
        if names != list(self._task_state.name):
            m = len(names)
            self._task_state.name = names
            self._task_position = _shared_field(self._task_state, 'position', m)
            self._task_velocity = _shared_field(self._task_state, 'velocity', m)
            self._reference.name = list(names)
            self._reference_position = _shared_field(self._reference, 'position', m)
            self._reference_velocity = _shared_field(self._reference, 'velocity', m)
            self._reference_acceleration = _shared_field(self._reference, 'effort', m)
        if servo.adaptive is not None:
            adaptive_names = adaptive_gain_names(names)
            if adaptive_names != list(self._adaptive.name):
                self._adaptive.name = adaptive_names
                self._adaptive_values = _shared_field(self._adaptive, 'position',
                                                      len(adaptive_names))
            if self._adaptive_publisher is None:
                self._adaptive_publisher = self.create_publisher(
                    JointState, 'servo/adaptive_gains', self._output_qos)
        self._needs = servo.task.needs_measurements
        self._measured_velocity = config.velocity_source == 'measured'
        if self._needs and self._crank_subscription is None:
            self._crank_subscription = self.create_subscription(
                JointState, 'crank/joint_states', self._on_crank_state, self._state_qos)
        self.servo = servo

    def _start_timers(self):
        if self._watchdog_timer is not None:
            self.destroy_timer(self._watchdog_timer)
            self._watchdog_timer = None
        if self._diagnostics_timer is not None:
            self.destroy_timer(self._diagnostics_timer)
        timeout_s = self._values['watchdog_timeout_s']
        if timeout_s > 0.0:
            # Node clock (sim time under use_sim_time), checked 5 times per timeout.
            self._watchdog_timer = self.create_timer(min(max(timeout_s / 5.0, 1e-3), 0.1),
                                                     self._check_watchdog)
        self._diagnostics_timer = self.create_timer(self._values['diagnostics_period_s'],
                                                    self._publish_diagnostics,
                                                    clock=self._steady_clock)

    # -- the cycle -------------------------------------------------------------------------

    def _read_state(self, msg):
        return self._reader.read(msg.name, msg.position, msg.velocity, self._measured_velocity)

    def _check_stamp_lead(self, stamp):
        limit_s = self._values['max_stamp_lead_s']
        if limit_s <= 0.0:
            return
        stamp_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        lead_s = (stamp_ns - self.get_clock().now().nanoseconds) * 1e-9
        if lead_s > limit_s:
            raise InputError('joint_states.header.stamp', stamp_ns * 1e-9,
                             f"{lead_s:.3f} s ahead of this node's clock (max_stamp_lead_s = "
                             f'{limit_s:g}); under use_sim_time, is /clock published?')

    def _on_joint_state(self, msg):
        started_ns = time.perf_counter_ns()
        servo = self.servo
        stamp = msg.header.stamp
        try:
            self._check_stamp_lead(stamp)
            q, q_dot = self._read_state(msg)
            measured = None
            if self._needs:
                missing = [name for name in self._needs if name not in self._measured]
                if missing:
                    raise InputError('crank/joint_states', None,
                                     f'no reading yet for {missing}')
                measured = self._measured
            torque, record = servo.step(stamp.sec + stamp.nanosec * 1e-9, q, q_dot, measured)
        except InputError as error:
            self._reject(error.field, str(error))
            return
        except Exception as error:  # noqa: B902 - the loop must survive anything
            self._reject('internal', f'{type(error).__name__}: {error}')
            return
        stats = self._stats
        if record.fault == FAULT_TORQUE_NOT_FINITE:
            stats.unsafe += 1
            stats.unsafe_total += 1
            self.get_logger().error('the law torque is not finite: sending the safe command '
                                    'g(x)', throttle_duration_sec=1.0)
        if record.states_missed:
            stats.missed += record.states_missed
            stats.missed_total += record.states_missed
        if record.time_event in stats.time_events_total:
            stats.time_events += 1
            stats.time_events_total[record.time_event] += 1
            if record.time_event == 'restart':
                self.get_logger().warning('the state clock restarted: new time base, holding '
                                          'the current y')
        self._command.header.stamp = stamp
        self._command_effort[:] = torque
        self._effort_data[:] = torque
        self._task_state.header.stamp = stamp
        self._task_position[:] = record.y
        self._task_velocity[:] = record.y_dot
        self._reference.header.stamp = stamp
        self._reference_position[:] = record.y_ref
        self._reference_velocity[:] = record.y_ref_dot
        self._reference_acceleration[:] = record.y_ref_ddot
        adaptive = record.adaptive
        if adaptive is not None:
            self._adaptive.header.stamp = stamp
            self._adaptive_values[:] = np.concatenate(
                [adaptive['K1'].ravel(), adaptive['K2'].ravel(), adaptive['K3'].ravel(),
                 adaptive['k']])
        self._last_stamp_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        if self._answer_matched or self._command_publisher.get_subscription_count() > 0:
            if self._deferred:
                self._drop_deferred()
            self._answer_matched = True
            self._publish_answer()
        else:
            self._defer_answer()

        now_ns = self.get_clock().now().nanoseconds
        self._last_q = q
        self._last_valid_ns = now_ns
        if self._watchdog_tripped:
            self._watchdog_tripped = False
            self.get_logger().info('watchdog: valid states again, servo resumed')
        stats.cycles += 1
        latency_ns = now_ns - (stamp.sec * 1_000_000_000 + stamp.nanosec)
        stats.latency_sum_ns += latency_ns
        if latency_ns > stats.latency_max_ns:
            stats.latency_max_ns = latency_ns
        if record.saturated.any():
            stats.saturated += 1
        compute_ns = time.perf_counter_ns() - started_ns
        stats.compute_sum_ns += compute_ns
        if compute_ns > stats.compute_max_ns:
            stats.compute_max_ns = compute_ns

    def _publish_answer(self):
        self._command_publisher.publish(self._command)
        self._effort_publisher.publish(self._effort)
        self._task_publisher.publish(self._task_state)
        self._reference_publisher.publish(self._reference)
        if self.servo.adaptive is not None:
            self._adaptive_publisher.publish(self._adaptive)

    def _defer_answer(self):
        """Lock-step: hold the answer until the command publisher is matched.

        A reliable volatile writer drops what it publishes before a reader is
        matched, and a lock-stepped bridge would then wait out its timeout
        for the first state. Discovery is not symmetric: the bridge may see
        this node before this node's writer has matched the bridge's reader.
        """
        self._deferred = True
        if self._defer_timer is None:
            self._defer_timer = self.create_timer(_DEFER_POLL_S, self._publish_deferred,
                                                  clock=self._steady_clock)

    def _publish_deferred(self):
        if self._command_publisher.get_subscription_count() < 1:
            return
        self._drop_deferred()
        self._answer_matched = True
        self._publish_answer()

    def _drop_deferred(self):
        self.destroy_timer(self._defer_timer)
        self._defer_timer = None
        self._deferred = False

    def _reject(self, field, reason):
        stats = self._stats
        stats.rejected += 1
        stats.rejected_total += 1
        stats.rejected_by_field[field] = stats.rejected_by_field.get(field, 0) + 1
        stats.last_rejection = reason
        self.get_logger().warning(f'rejected input: {reason}', throttle_duration_sec=1.0)

    def _on_crank_state(self, msg):
        names = list(msg.name)
        for component in self._needs:
            if component in names:
                index = names.index(component)
            elif _CRANK_JOINT in names:
                index = names.index(_CRANK_JOINT)
            elif len(names) == 1:
                index = 0
            else:
                self._reject('crank/joint_states.name',
                             f'crank/joint_states.name: no joint {component!r} or '
                             f'{_CRANK_JOINT!r} (got {names})')
                return
            if index >= len(msg.position) or not math.isfinite(msg.position[index]):
                self._reject('crank/joint_states.position',
                             'crank/joint_states.position: expected a finite reading for '
                             f'{names[index]!r}')
                return
            self._measured[component] = float(msg.position[index])

    def _on_target(self, msg):
        try:
            self.servo.set_target(msg.data)
        except InputError as error:
            self._reject('servo/target', str(error))
            return
        self.get_logger().info(f'new target {list(msg.data)} for {list(self.servo.names)}')

    def safe_command(self):
        """The watchdog's command: u = g(x_last) within the effort limits (zero task force).

        Returns:
            np.ndarray or None: Joint torques, or None before the first valid state.
        """
        if self._last_q is None:
            return None
        return self.servo.safe_torque(self._last_q)

    def safe_command_stamp_ns(self, now_ns):
        """The safe command's stamp on the states' time base, ns.

        The last valid state's stamp plus the node-clock time since it was
        computed, so a consumer comparing command stamps with its own (the
        bridge's sim) clock sees the same time base as the answered states,
        whether or not this node runs on that clock.
        """
        return self._last_stamp_ns + max(0, now_ns - self._last_valid_ns)

    def _check_watchdog(self):
        if self._last_valid_ns is None:
            return
        now_ns = self.get_clock().now().nanoseconds
        if now_ns < self._last_valid_ns:
            # The node clock went back (a restarted /clock): count the age from now.
            self._last_valid_ns = now_ns
        age_s = (now_ns - self._last_valid_ns) * 1e-9
        if age_s <= self._values['watchdog_timeout_s']:
            return
        if not self._watchdog_tripped:
            self._watchdog_tripped = True
            self.get_logger().error(
                f'watchdog: no valid joint state for {age_s:.3f} s; holding g(x_last)')
            self._publish_diagnostics(reset=False)
        torque = self.safe_command()
        stamp_ns = self.safe_command_stamp_ns(now_ns)
        self._command.header.stamp.sec, self._command.header.stamp.nanosec = divmod(
            stamp_ns, 1_000_000_000)
        self._command_effort[:] = torque
        self._command_publisher.publish(self._command)
        self._effort_data[:] = torque
        self._effort_publisher.publish(self._effort)

    # -- diagnostics -----------------------------------------------------------------------

    def watchdog_state(self):
        """str: ``off`` | ``waiting`` (no state yet) | ``ok`` | ``tripped``."""
        if self._values['watchdog_timeout_s'] <= 0.0:
            return 'off'
        if self._last_valid_ns is None:
            return 'waiting'
        return 'tripped' if self._watchdog_tripped else 'ok'

    def diagnostic_status(self):
        """The node's DiagnosticStatus for the current window (cycles since the last one)."""
        stats = self._stats
        watchdog = self.watchdog_state()
        status = DiagnosticStatus()
        status.name = status_name(self.get_name(), SERVO_TASK)
        status.hardware_id = self.model.base_link
        if watchdog == 'tripped':
            status.level = DiagnosticStatus.ERROR
            status.message = 'watchdog tripped: holding gravity compensation at the last position'
        elif stats.unsafe:
            status.level = DiagnosticStatus.ERROR
            status.message = (f'law torque not finite in {stats.unsafe} cycle(s): sent the safe '
                              'command g(x)')
        elif (stats.rejected or stats.saturated or stats.missed or stats.time_events
              or self._last_valid_ns is None):
            status.level = DiagnosticStatus.WARN
            problems = []
            if self._last_valid_ns is None:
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
            status.message = '; '.join(problems)
        else:
            status.level = DiagnosticStatus.OK
            status.message = f'{stats.cycles} cycle(s)'
        cycles = stats.cycles
        mean = (lambda total: total / cycles * 1e-6 if cycles else 0.0)
        values = {
            'watchdog': watchdog,
            'cycles': stats.cycles,
            'cycles_total': stats.cycles_total + stats.cycles,
            'cycle_compute_time_mean_ms': f'{mean(stats.compute_sum_ns):.4f}',
            'cycle_compute_time_max_ms': f'{stats.compute_max_ns * 1e-6:.4f}',
            'latency_mean_ms': f'{mean(stats.latency_sum_ns):.4f}',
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
            'servo_system': ', '.join(self.servo.names),
        }
        for field, count in sorted(stats.rejected_by_field.items()):
            values[f'rejected.{field}'] = count
        status.values = [KeyValue(key=key, value=str(value)) for key, value in values.items()]
        return status

    def _publish_diagnostics(self, reset=True):
        message = DiagnosticArray()
        message.header.stamp = self.get_clock().now().to_msg()
        message.status = [self.diagnostic_status()]
        self._diagnostics_publisher.publish(message)
        if reset:
            stats = self._stats
            stats.cycles_total += stats.cycles
            stats.saturated_total += stats.saturated
            stats.reset_window()

    # -- parameters ------------------------------------------------------------------------

    def _coerce_parameters(self, parameters):
        """Pre-set: integers for doubles and empty or integer lists for double arrays."""
        result = []
        for parameter in parameters:
            spec = SPECS.get(parameter.name)
            if (spec is not None and parameter.type_ != Parameter.Type.NOT_SET
                    and parameter.type_ != _PARAMETER_TYPES[spec.value_type]):
                try:
                    parameter = Parameter(parameter.name, _PARAMETER_TYPES[spec.value_type],
                                          coerce_parameter(spec.name, parameter.value))
                except TakegakiError:
                    pass  # rclpy rejects the wrong type with its own reason
            result.append(parameter)
        return result

    def _validate_parameters(self, parameters):
        """On-set: validate the whole resulting configuration; reason names the parameter."""
        changes = {}
        for parameter in parameters:
            if parameter.name not in SPECS:
                continue
            try:
                changes[parameter.name] = check_parameter(parameter.name, parameter.value)
            except TakegakiError as error:
                return SetParametersResult(successful=False, reason=str(error))
        candidate = dict(self._values)
        candidate.update(changes)
        changed = {name for name, value in changes.items() if value != self._values[name]}
        config = None
        if any(SPECS[name].apply != 'node' for name in changed):
            try:
                config = config_from_parameters(candidate, self.model)
            except TakegakiError as error:
                return SetParametersResult(successful=False, reason=str(error))
        self._pending = ([parameter.name for parameter in parameters], candidate, changed,
                         config)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters):
        """Post-set: apply what the on-set callback validated."""
        pending, self._pending = self._pending, None
        if pending is None or pending[0] != [parameter.name for parameter in parameters]:
            return
        _, candidate, changed, config = pending
        self._values = candidate
        kinds = {SPECS[name].apply for name in changed}
        servo = self.servo
        try:
            if 'rebuild' in kinds or ('target' in kinds and not candidate['target']):
                self._install_servo(config)
                self.get_logger().info(
                    f'servo rebuilt ({", ".join(sorted(changed))}): task '
                    f'{list(self.servo.names)}, reference from the current y')
            else:
                gains = {name: getattr(config.gains, name) for name in changed
                         if SPECS[name].apply == 'gains'}
                if gains:
                    servo.update_gains(gains)
                if 'adaptive' in kinds and servo.adaptive is not None:
                    servo.update_adaptive(config.adaptive,
                                          [name for name in ('K1', 'K2', 'K3', 'k')
                                           if name in changed])
                if 'target' in kinds:
                    servo.set_target(config.reference.target)
            if 'node' in kinds:
                self._start_timers()
                self.servo.time_base.jump_s = candidate['clock_jump_s'] or None
        except TakegakiError as error:  # validated above; report rather than crash
            self.get_logger().error(f'parameter change not applied: {error}')
            return
        if kinds & _LAW_KINDS:
            self._publish_parameter_change(sorted(changed))

    def _publish_parameter_change(self, names):
        """Tell /diagnostics which state the change applies after (for replaying a bag).

        The change acts from the first state processed after it, i.e. the
        first with a stamp after ``applies_after_stamp_ns`` (-1: before the
        first state). ``/parameter_events`` carries the new values, but its
        stamp (the node clock) cannot tell which cycle was the first.
        """
        status = DiagnosticStatus(
            level=DiagnosticStatus.OK, name=status_name(self.get_name(), PARAMETERS_TASK),
            message=f"applied {', '.join(names)}", hardware_id=self.model.base_link)
        after = -1 if self._last_stamp_ns is None else self._last_stamp_ns
        status.values = [KeyValue(key='changed', value=' '.join(names)),
                         KeyValue(key='applies_after_stamp_ns', value=str(after))]
        message = DiagnosticArray(status=[status])
        message.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_publisher.publish(message)


def main(args=None):
    """Run the servo node until SIGINT or SIGTERM.

    Args:
        args: Command-line arguments for rclpy (default ``sys.argv``).

    Returns:
        0 on a clean stop, 2 if it cannot start (invalid parameters, parameter
        file, ROS arguments or ``ROS_DOMAIN_ID``; the reason is logged).
    """
    return run_node('servo', ServoNode, spin_node, args)


if __name__ == '__main__':
    sys.exit(main())
