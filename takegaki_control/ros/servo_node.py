"""Servo node: a thin ROS 2 adapter over :class:`~takegaki_control.law.servo.Servo`.

Each ``/joint_states`` message (event-driven) is mapped by joint name into
the model's joint order, stepped through the core servo with its header
stamp as servo time, and answered on ``/joint_commands`` (JointState effort
by name, the state's stamp echoed) and ``/effort_controller/commands``
(Float64MultiArray in URDF order, the ros2_control forward-command
convention); the task state and the reference go to ``/servo/task_state``
and ``/servo/reference``, and with adaptation the gains after the cycle's
update (5-11) to ``/servo/adaptive_gains`` (JointState: names
:func:`~takegaki_control.ros.wire.adaptive_gain_names`, position = values, the state's stamp).
Message budget: only ``/joint_commands`` goes out every cycle; the others
are published only to matched readers, the monitoring topics every
``monitor_decimation``-th cycle (``docs/servo_node.md``). A
malformed, partial, non-finite, implausible (``plausibility``) or stale
(``time_base``) state is rejected with a reason, counted in ``/diagnostics``
and not answered, so the bridge holds or its watchdog acts; a cycle whose
law torque is not finite is answered with the safe g(x) and reported ERROR.
A task reading the crank steps each state with the ``/crank/joint_states``
reading of the same stamp (:class:`~takegaki_control.law.crank_pairing.CrankPairing`):
in lock-step a state waits for it (never a stale reading); in real time the
latest reading is used and a stamp mismatch counted in ``/diagnostics``.

Parameters are declared once from :data:`takegaki_control.ros.servo_parameters.TABLE`;
every set is validated once, as a whole, by
:meth:`~takegaki_control.ros.servo_tuning.ServoTuning.propose` (on-set callback)
and applied by the post-set callback: a gain change acts at the next cycle, a
change of servo system or reference rebuilds the servo with a new reference
from the current y. A multi-parameter ``set_parameters`` request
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
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from takegaki_control.errors import ConfigError, InputError, TakegakiError
from takegaki_control.law.servo import FAULT_TORQUE_NOT_FINITE, Servo
from takegaki_control.law.servo_loop import ServoLoop
from takegaki_control.ros import wire
from takegaki_control.ros.answer_gate import AnswerGate
from takegaki_control.ros.joint_state_cdr import JointStateDecoder
from takegaki_control.ros.node_runtime import (converting_callback, declare_table,
                                               GuardedParameterService, LATEST_QOS,
                                               LATEST_RELIABLE_QOS, LOCKSTEP_QOS,
                                               read_only_after_start, RELIABLE_QOS, run_node,
                                               spin_node, take_realtime_settings)
from takegaki_control.ros.serialized_message import SerializedMessage
from takegaki_control.ros.servo_diagnostics import (control_loop_status, parameters_status,
                                                    target_status)
from takegaki_control.ros.servo_parameters import model_from_parameters, TABLE
from takegaki_control.ros.servo_tuning import ServoTuning

#: Lock-step: poll period (steady) for the command publisher's first match.
_DEFER_POLL_S = 0.005


def _shared_field(message, field, size):
    """Give ``message.field`` a float64 array of ``size``; return a numpy view writing into it.

    The generated setter copies what it is given, so the view is taken from the
    array the message holds afterwards.
    """
    setattr(message, field, array.array('d', bytes(8 * size)))
    return np.frombuffer(getattr(message, field), dtype=np.float64)


def _status(content, name, hardware_id):
    return DiagnosticStatus(level=bytes([content.level]), name=name, message=content.message,
                            hardware_id=hardware_id,
                            values=[KeyValue(key=key, value=value)
                                    for key, value in content.values])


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
        values = declare_table(self, TABLE)
        read_only_after_start(self, 'use_sim_time',
                              'take the node clock from /clock (read-only after start-up: a '
                              'change mid-run would stop the watchdog and the stamp checks)')
        self.model = model_from_parameters(values)[1]
        self._tuning = ServoTuning(values, self.model)
        self.joint_names = tuple(self.model.joint_names)
        self._crank_subscription = None
        self._clock_from_states = values['clock_from_states']
        if self._clock_from_states:
            self._take_clock_from_states(values['lockstep'])
        # The states come raw (CDR bytes), read without rclpy's conversion to a message.
        self._state_decoder = JointStateDecoder(wire.relative(wire.JOINT_STATES))
        self._crank_decoder = JointStateDecoder(wire.relative(wire.CRANK_JOINT_STATES))

        lockstep = values['lockstep']
        self._gate = AnswerGate(hold_until_matched=lockstep)
        self._defer_timer = None
        self._state_qos = RELIABLE_QOS if lockstep else LATEST_QOS
        output_qos = LOCKSTEP_QOS if lockstep else LATEST_RELIABLE_QOS  # keep-all: no loss
        n = len(self.joint_names)
        # The per-cycle outputs, serialized once; a cycle writes stamp and torques in place.
        self._command = SerializedMessage(
            JointState(name=list(self.joint_names), effort=[0.0] * n), ('effort',))
        self._command_effort = self._command.views['effort']
        self._effort = SerializedMessage(Float64MultiArray(data=[0.0] * n), ('data',),
                                         stamp=None)
        self._effort_data = self._effort.views['data']
        self._task_names = None  # the task messages' names; set by _install_servo
        self._output_qos = output_qos
        self._adaptive = JointState()
        self._adaptive_publisher = None
        self._answered = None
        self._monitor_decimation = values['monitor_decimation']
        self._monitor_countdown = 1  # the first answered cycle publishes them
        self._loop = None
        self._install_servo(self._tuning.config)

        relative = wire.relative
        self._command_publisher = self.create_publisher(
            JointState, relative(wire.JOINT_COMMANDS), output_qos)
        self._effort_publisher = self.create_publisher(
            Float64MultiArray, relative(wire.EFFORT_COMMANDS), output_qos)
        self._task_publisher = self.create_publisher(
            JointState, relative(wire.TASK_STATE), output_qos)
        self._reference_publisher = self.create_publisher(
            JointState, relative(wire.REFERENCE), output_qos)
        self._diagnostics_publisher = self.create_publisher(
            DiagnosticArray, relative(wire.DIAGNOSTICS), RELIABLE_QOS)
        self.create_subscription(JointState, relative(wire.JOINT_STATES), self._on_joint_state,
                                 self._state_qos, raw=True)
        self.create_subscription(Float64MultiArray, relative(wire.TARGET), self._on_target,
                                 RELIABLE_QOS)
        self._steady_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self._watchdog_timer = None
        self._diagnostics_timer = None
        self._start_timers()

        if start_services:
            self._parameter_service = GuardedParameterService(self, combine=True)
        self.add_pre_set_parameters_callback(converting_callback(TABLE))
        self.add_on_set_parameters_callback(self._propose_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.get_logger().info(
            f'servo ready: {n} joints {list(self.joint_names)}, task {list(self.servo.names)}, '
            f"{'lock-step (reliable)' if lockstep else 'real-time (best effort)'} states")
        self._cpu_latency_request = take_realtime_settings(
            self, values['realtime_priority'], values['cpu_dma_latency_us'],
            values['cpu_affinity'])

    # -- set-up ----------------------------------------------------------------------------

    @property
    def servo(self):
        """Servo: The current one; a rebuild replaces it."""
        return self._loop.servo

    @property
    def _values(self):
        return self._tuning.values

    @property
    def _last_valid_ns(self):
        return self._loop.watchdog.last_valid_ns

    @_last_valid_ns.setter
    def _last_valid_ns(self, value):
        self._loop.watchdog.last_valid_ns = value

    def _install_servo(self, config):
        """Make a new Servo current; its reference starts from the y of the next state."""
        values = self._values
        servo = Servo(self.model, config, clock_jump_s=values['clock_jump_s'] or None)
        names = list(servo.names)
        if names != self._task_names:
            self._task_names = names
            zeros = [0.0] * len(names)
            self._task_state = SerializedMessage(
                JointState(name=names, position=zeros, velocity=zeros), ('position', 'velocity'))
            self._reference = SerializedMessage(
                JointState(name=names, position=zeros, velocity=zeros, effort=zeros),
                ('position', 'velocity', 'effort'))
        if servo.adaptive is not None:
            adaptive_names = wire.adaptive_gain_names(names)
            if adaptive_names != list(self._adaptive.name):
                self._adaptive.name = adaptive_names
                self._adaptive_values = _shared_field(self._adaptive, 'position',
                                                      len(adaptive_names))
            if self._adaptive_publisher is None:
                self._adaptive_publisher = self.create_publisher(
                    JointState, wire.relative(wire.ADAPTIVE_GAINS_TOPIC), self._output_qos)
        if self._loop is None:
            self._loop = ServoLoop(servo, self.joint_names, values['watchdog_timeout_s'],
                                   values['max_stamp_lead_s'], lockstep=values['lockstep'])
        else:
            self._loop.use(servo)
        if self._loop.needs and self._crank_subscription is None:
            self._crank_subscription = self.create_subscription(
                JointState, wire.relative(wire.CRANK_JOINT_STATES), self._on_crank_state,
                self._state_qos, raw=True)

    def _take_clock_from_states(self, lockstep):
        """Drop the time source's ``/clock`` reader: :meth:`_on_joint_state` sets the clock."""
        if not (lockstep and self.get_parameter('use_sim_time').value):
            raise ConfigError('clock_from_states', True,
                              'needs lockstep:=true and use_sim_time:=true (a lock-step '
                              'bridge stamps each state with the sim time of its /clock)')
        self._time_source.detach_node()  # destroys its /clock subscription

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

    def _on_joint_state(self, data):
        """Take one serialized ``/joint_states`` message (CDR bytes)."""
        started_ns = time.perf_counter_ns()
        loop = self._loop
        state = self._decode(self._state_decoder, data)
        if state is None:
            return
        stamp_ns = wire.stamp_ns(state.stamp)
        if self._clock_from_states and stamp_ns >= 0:  # rclpy refuses a negative time
            self.get_clock().set_ros_time_override(
                Time(nanoseconds=stamp_ns, clock_type=ClockType.ROS_TIME))
        rejected = loop.statistics.rejected_total
        held = loop.hold(stamp_ns, (state, started_ns))
        if loop.statistics.rejected_total != rejected:  # a held state dropped
            self._warn_rejection()
        if not held:  # else lock-step: stepped when the crank reading of its stamp comes
            self._cycle(state, started_ns)

    def _decode(self, decoder, data):
        """The fields of a serialized JointState, or None if it is malformed (counted)."""
        try:
            return decoder.decode(data)
        except InputError as error:
            self._loop.reject(error.field, str(error))
            self._warn_rejection()
            return None

    def _cycle(self, state, started_ns):
        """Step one state (:class:`~takegaki_control.ros.joint_state_cdr.JointStateFields`)."""
        stamp = state.stamp
        stamp_ns = wire.stamp_ns(stamp)
        loop = self._loop
        result = loop.step(wire.stamp_s(stamp), stamp_ns, list(state.name), state.position,
                           state.velocity, self.get_clock().now().nanoseconds)
        if result is None:
            self._warn_rejection()
            return
        torque, record = result
        if record.fault == FAULT_TORQUE_NOT_FINITE:
            self.get_logger().error('the law torque is not finite: sending the safe command '
                                    'g(x)', throttle_duration_sec=1.0)
        if record.time_event == 'restart':
            self.get_logger().warning('the state clock restarted: new time base, holding '
                                      'the current y')
        self._fill_answer(stamp, torque, record)
        if self._gate.answer(self._command_matched):
            self._stop_polling()
            self._publish_answer()
        elif self._defer_timer is None:
            self._defer_timer = self.create_timer(_DEFER_POLL_S, self._poll_match,
                                                  clock=self._steady_clock)
        now_ns = self.get_clock().now().nanoseconds
        if loop.finish(record, stamp_ns, now_ns, time.perf_counter_ns() - started_ns):
            self.get_logger().info('watchdog: valid states again, servo resumed')

    def _fill_answer(self, stamp, torque, record):
        self._command.set_stamp(stamp.sec, stamp.nanosec)
        self._command_effort[:] = torque
        self._effort_data[:] = torque
        self._answered = (stamp, record)

    def _publish_answer(self):
        """The cycle's message budget: the command; the rest only for matched readers."""
        self._command_publisher.publish(self._command.data())
        if self._effort_publisher.get_subscription_count():
            self._effort_publisher.publish(self._effort.data())
        self._monitor_countdown -= 1
        if self._monitor_countdown <= 0:
            self._monitor_countdown = self._monitor_decimation
            self._publish_monitors(*self._answered)

    def _publish_monitors(self, stamp, record):
        """Task state, reference and adaptive gains of a cycle, each only if matched."""
        publisher = self._task_publisher
        if publisher.get_subscription_count():
            task_state = self._task_state
            task_state.set_stamp(stamp.sec, stamp.nanosec)
            task_state.views['position'][:] = record.y
            task_state.views['velocity'][:] = record.y_dot
            publisher.publish(task_state.data())
        publisher = self._reference_publisher
        if publisher.get_subscription_count():
            reference = self._reference
            reference.set_stamp(stamp.sec, stamp.nanosec)
            views = reference.views
            views['position'][:] = record.y_ref
            views['velocity'][:] = record.y_ref_dot
            views['effort'][:] = record.y_ref_ddot  # acceleration (docs/servo_node.md)
            publisher.publish(reference.data())
        publisher = self._adaptive_publisher
        if (record.adaptive is not None and publisher is not None
                and publisher.get_subscription_count()):
            header_stamp = self._adaptive.header.stamp
            header_stamp.sec, header_stamp.nanosec = stamp.sec, stamp.nanosec
            wire.adaptive_gain_values(record.adaptive, out=self._adaptive_values)
            publisher.publish(self._adaptive)

    def _command_matched(self):
        return self._command_publisher.get_subscription_count() > 0

    def _poll_match(self):
        """Lock-step: publish the held answer once the command writer is matched."""
        if self._gate.poll(self._command_matched):
            self._stop_polling()
            self._publish_answer()

    def _stop_polling(self):
        if self._defer_timer is not None:
            self.destroy_timer(self._defer_timer)
            self._defer_timer = None

    def _warn_rejection(self):
        self.get_logger().warning(f'rejected input: {self._loop.last_rejection}',
                                  throttle_duration_sec=1.0)

    def _on_crank_state(self, data):
        loop = self._loop
        reading = self._decode(self._crank_decoder, data)
        if reading is None:
            return
        if not loop.crank_reading(reading.name, reading.position, wire.stamp_ns(reading.stamp)):
            self._warn_rejection()
        elif loop.released is not None:  # the held state of this stamp: step it now
            self._cycle(*loop.released)

    def _on_target(self, msg):
        try:
            self.servo.set_target(msg.data)
        except InputError as error:
            self._loop.reject('servo/target', str(error))
            self._warn_rejection()
            return
        self.get_logger().info(f'new target {list(msg.data)} for {list(self.servo.names)}')
        self._publish_status(_status(
            target_status(msg.data, self._loop.watchdog.last_stamp_ns),
            wire.status_name(self.get_name(), wire.TARGET_TASK), self.model.base_link))

    def safe_command(self):
        """The watchdog's command: u = g(x_last) within the effort limits (zero task force).

        Returns:
            np.ndarray or None: Joint torques, or None before the first valid state.
        """
        return self._loop.safe_command()

    def _check_watchdog(self):
        watchdog = self._loop.watchdog
        now_ns = self.get_clock().now().nanoseconds
        verdict = watchdog.check(now_ns)
        if verdict is None:
            return
        if verdict == 'trip':
            self.get_logger().error(
                f'watchdog: no valid joint state for {watchdog.age_s(now_ns):.3f} s; holding '
                'g(x_last)')
            self._publish_diagnostics(reset=False)
        torque = self.safe_command()
        self._command.set_stamp(*wire.stamp_parts(watchdog.safe_stamp_ns(now_ns)))
        self._command_effort[:] = torque
        self._command_publisher.publish(self._command.data())
        self._effort_data[:] = torque
        self._effort_publisher.publish(self._effort.data())

    # -- diagnostics -----------------------------------------------------------------------

    def watchdog_state(self):
        """str: ``off`` | ``waiting`` (no state yet) | ``ok`` | ``tripped``."""
        return self._loop.watchdog.state

    def diagnostic_status(self):
        """The node's DiagnosticStatus for the current window (cycles since the last one)."""
        loop = self._loop
        content = control_loop_status(
            loop.statistics, loop.watchdog.state, loop.watchdog.last_valid_ns is None,
            self.servo.names, loop.pairing.mismatches_total if loop.needs else None)
        return _status(content, wire.status_name(self.get_name(), wire.SERVO_TASK),
                       self.model.base_link)

    def _publish_diagnostics(self, reset=True):
        self._publish_status(self.diagnostic_status())
        if reset:
            self._loop.statistics.close_window()

    def _publish_status(self, status):
        message = DiagnosticArray(status=[status])
        message.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_publisher.publish(message)

    # -- parameters ------------------------------------------------------------------------

    def _propose_parameters(self, parameters):
        """On-set: the tuning validates the change once; the reason names the parameter."""
        try:
            self._tuning.propose({parameter.name: parameter.value for parameter in parameters})
        except TakegakiError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters):
        """Post-set: apply the change the on-set callback validated, from the next cycle."""
        change = self._tuning.commit([parameter.name for parameter in parameters])
        if change is None:
            return
        try:
            if change.rebuilds:
                self._install_servo(change.config)
                self.get_logger().info(
                    f'servo rebuilt ({", ".join(change.changed)}): task '
                    f'{list(self.servo.names)}, reference from the current y')
            else:
                change.apply_to(self.servo)
            if change.changes_node:
                self._start_timers()
                values = change.values
                self.servo.time_base.jump_s = values['clock_jump_s'] or None
                self._loop.watchdog.timeout_s = values['watchdog_timeout_s']
                self._loop.max_stamp_lead_s = values['max_stamp_lead_s']
                self._monitor_decimation = values['monitor_decimation']
                self._monitor_countdown = min(self._monitor_countdown,
                                              self._monitor_decimation)
        except TakegakiError as error:  # validated above; report rather than crash
            self.get_logger().error(f'parameter change not applied: {error}')
            return
        if change.changes_law:
            self._publish_status(_status(
                parameters_status(change.changed, self._loop.watchdog.last_stamp_ns),
                wire.status_name(self.get_name(), wire.PARAMETERS_TASK), self.model.base_link))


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
