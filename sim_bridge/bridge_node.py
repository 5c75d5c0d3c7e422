"""Bridge node: a thin ROS 2 adapter over the emulated arm (SPEC §3.3, §3.4).

The node owns the simulation: a :class:`~sim_bridge.plant.Plant` with the
thesis's devices around it (:class:`~sim_bridge.emulated_arm.EmulatedArm`:
DC amplifier, backlash, friction, potentiometers, payload and disturbance
events) and optionally a :class:`~sim_bridge.crank.Crank` in the hand. It
publishes ``/clock`` (it is the source of simulation time, so it runs with
``use_sim_time`` false), the potentiometer readings on ``/joint_states``
(and ``/crank/joint_states``, the grip force on ``/crank/grip_wrench``:
:mod:`sim_bridge.grip_wrench`), ``/diagnostics``, and takes effort commands
by joint name from ``/joint_commands``. Every torque applied is clamped to
the URDF's effort limits (counted: the ideal amplifier has no limit), and
the URDF is checked before PyBullet loads it (:mod:`sim_bridge.urdf_check`).

The node is an adapter: its parameters are :mod:`sim_bridge.bridge_config`'s
table, validated there into a ``BridgeConfig``; the stepping described below
(awaiting, deadline, missing-command policy, watchdog, computation delay,
counters and the diagnostics content) is :class:`sim_bridge.stepping.Stepper`,
which the node feeds with commands and timer events and which calls back to
publish.

Lock-step (``lockstep:=true``, the default): for each step k the node
publishes the state of step k stamped t_k = k·P (the crank reading of step
k, stamped t_k too, before it), then ``/clock`` t_k, and waits for the
command stamped exactly t_k; that command is held over one
servo period P of plant time, then step k + 1 is published. A command with
another stamp is stale (counted, ignored); if none answers within
``lockstep_timeout_s`` of wall time, or the answer is rejected (e.g. a NaN
effort), ``missing_command_policy`` supplies the torque (counted). The run
is a function of the commands alone, so it is deterministic regardless of
machine load.

Real time (``lockstep:=false``): a steady-clock timer at P integrates one
period with the latest valid command held; a command more than one period
older than the state it is applied to counts as late, one older than the
held command is stale (reordered). With no valid command for
``watchdog_timeout_s`` the safe state (gravity hold) applies and
``/diagnostics`` reports ERROR.

Threading. Everything runs in the main thread, in the callbacks of one
single-threaded executor (rclpy's EventsExecutor, or the
SingleThreadedExecutor with ``executor:=single``): the command callback
itself integrates the period and publishes the next state (lock-step), and
steady-clock timers supply the lock-step timeout and the real-time tick. No
callback ever blocks waiting for another, so nothing can deadlock; PyBullet
is only ever called from one thread; and a command reaches the physics with
no thread hand-off (a wake-up per cycle at 1 kHz). Signals set a flag that
the spin loop checks between callbacks. ``realtime_priority``,
``cpu_dma_latency_us`` and ``cpu_affinity`` put the process's threads under
SCHED_FIFO, keep idle CPUs awake and pin the threads to CPUs
(:mod:`takegaki_control.ros.realtime_process`).

Run: ``bridge --ros-args -p lockstep:=true -p duration_s:=5.0`` (see
``docs/bridge_node.md``).
"""

import math
import sys
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMessage
from sensor_msgs.msg import JointState
from sim_bridge.bridge_config import BridgeConfig, PARAMETERS
from sim_bridge.grip_wrench import GripWrenchPublisher
from sim_bridge.stepping import CommandParser, Stepper
from takegaki_control.errors import ConfigError, EXIT_OK, EXIT_RUNTIME_ERROR, InputError
from takegaki_control.ros import wire
from takegaki_control.ros.joint_state_cdr import JointStateDecoder
from takegaki_control.ros.node_runtime import (flush_publishers, GuardedParameterService,
                                               LOCKSTEP_QOS, make_executor, read_only_after_start,
                                               RELIABLE_QOS, run_node, shut_down,
                                               spin_until_stopped, take_realtime_settings)
from takegaki_control.ros.serialized_message import SerializedMessage
from takegaki_control.ros.wire import relative

_START_POLL_PERIOD_S = 0.02
_WAITING_REPORT_PERIOD_S = 1.0
_FLUSH_TIMEOUT_S = 10.0
_STOP_SIGNALS = ('SIGINT', 'SIGTERM')
_LOG_THROTTLE_S = 1.0
_LEVELS = {'OK': DiagnosticStatus.OK, 'WARN': DiagnosticStatus.WARN,
           'ERROR': DiagnosticStatus.ERROR}


def _time_message(t_ns):
    """Integer nanoseconds (>= 0) as a ``builtin_interfaces/Time`` (:func:`wire.stamp_parts`)."""
    sec, nanosec = wire.stamp_parts(t_ns)
    return Time(sec=sec, nanosec=nanosec)


class BridgeNode(Node):
    """The bridge: the emulated arm behind ROS topics (see the module docstring).

    Parameters: :data:`PARAMETERS`, read-only; ``use_sim_time`` must stay false.

    Args:
        **kwargs: Passed to :class:`rclpy.node.Node` (e.g. ``context``,
            ``parameter_overrides``).

    Raises:
        ConfigError, ConfigTypeError, ModelError: An invalid parameter, naming it.
    """

    def __init__(self, **kwargs):
        start_services = kwargs.pop('start_parameter_services', True)
        super().__init__('bridge', start_parameter_services=False, **kwargs)
        if start_services:
            self._parameter_service = GuardedParameterService(self)
        values = {}
        for spec in PARAMETERS:
            values[spec.name] = self.declare_parameter(
                spec.name, spec.default, ParameterDescriptor(
                    description=spec.description, read_only=spec.read_only,
                    dynamic_typing=True)).value
        if self.get_parameter('use_sim_time').value is not False:
            raise ConfigError('use_sim_time', self.get_parameter('use_sim_time').value,
                              'expected false: the bridge is the source of /clock')
        read_only_after_start(self, 'use_sim_time',
                              'must stay false: the bridge is the source of /clock')
        undeclared = sorted(name for name in getattr(self, '_parameter_overrides', {})
                            if name not in values and name != 'use_sim_time'
                            and not name.startswith('qos_overrides.'))
        if undeclared:  # a shared parameter file may hold other nodes' names: warn only
            self.get_logger().warning(f'ignoring parameters the bridge does not have: '
                                      f'{undeclared}')
        config = BridgeConfig.from_parameters(values)
        self.config = config
        self._arm = config.build_arm()
        self._plant = self._arm.plant
        self._crank = self._arm.crank
        self._joint_names = list(self._plant.joint_names)
        self._parser = CommandParser(self._joint_names)

        # Lock-step: keep-all, so a recorder that falls behind loses no step.
        output_qos = LOCKSTEP_QOS if config.lockstep else RELIABLE_QOS
        self._clock_publisher = self.create_publisher(ClockMessage, wire.CLOCK, output_qos)
        self._state_publisher = self.create_publisher(JointState, relative(wire.JOINT_STATES),
                                                      output_qos)
        self._crank_publisher = None
        self._true_state_publisher = None
        if config.publish_true_state:
            self._true_state_publisher = self.create_publisher(
                JointState, relative(wire.TRUE_JOINT_STATES), output_qos)
        self._grip_wrench = None
        if self._crank is not None:
            self._crank_publisher = self.create_publisher(
                JointState, relative(wire.CRANK_JOINT_STATES), output_qos)
            self._grip_wrench = GripWrenchPublisher(self, self._crank, self._plant.client_id,
                                                    output_qos)
        self._diagnostics_publisher = self.create_publisher(DiagnosticArray, wire.DIAGNOSTICS,
                                                            output_qos)
        # Raw: the commands come as CDR bytes, read without rclpy's conversion to a message.
        self._command_decoder = JointStateDecoder(relative(wire.JOINT_COMMANDS))
        self._command_subscription = self.create_subscription(
            JointState, relative(wire.JOINT_COMMANDS), self._on_command, RELIABLE_QOS,
            event_callbacks=SubscriptionEventCallbacks(incompatible_qos=self._on_incompatible),
            raw=True)

        # The per-step messages, serialized once; a step writes stamp and values in place.
        n = len(self._joint_names)
        measured = ('position', 'velocity') if config.publish_velocity else ('position',)
        self._clock_message = SerializedMessage(ClockMessage(), stamp='clock')
        self._state = SerializedMessage(
            JointState(name=list(self._joint_names), position=[0.0] * n,
                       velocity=[0.0] * n if config.publish_velocity else []), measured)
        self._crank_state = SerializedMessage(
            JointState(name=['crank'], position=[0.0],
                       velocity=[0.0] if config.publish_velocity else []), measured)
        self._true_state = SerializedMessage(
            JointState(name=list(self._joint_names), position=[0.0] * n, velocity=[0.0] * n),
            ('position', 'velocity'))
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._stepper = Stepper(config, self._plant.effort_limits, self._apply,
                                self._plant.gravity_torque, self._publish_state,
                                self._publish_diagnostics, self._arm_timeout,
                                on_finish=self._stop_timers, log=self._log)
        self._waiting_reported = -math.inf
        self._logged_s = {}
        self._ready_since = None
        self._timeout_timer = None
        self._tick_timer = None
        self._start_timer = self.create_timer(_START_POLL_PERIOD_S, self._try_start,
                                              clock=self._steady)
        self.get_logger().info(
            f"{'lock-step' if config.lockstep else 'real-time'} bridge: "
            f'{len(self._joint_names)} joints {self._joint_names}, period '
            f'{config.period_s} s, physics step <= {config.physics_step_s} s, '
            f"devices {sorted(self._arm.devices.to_dict()) or 'ideal'}, "
            f"crank {'on' if self._crank is not None else 'off'}, duration "
            f"{config.duration_s if config.duration_s > 0 else 'unlimited'}")
        self._cpu_latency_request = take_realtime_settings(
            self, config.realtime_priority, config.cpu_dma_latency_us, config.cpu_affinity)

    # -- properties -----------------------------------------------------------------------

    @property
    def arm(self):
        """EmulatedArm: The simulation (plant, devices, crank) behind the topics."""
        return self._arm

    @property
    def step_index(self):
        """int: Index k of the last published state."""
        return self._stepper.step

    @property
    def counts(self):
        """dict: Counters reported in ``/diagnostics`` (a copy)."""
        return dict(self._stepper.counts)

    @property
    def finished(self):
        """bool: True once stepping has ended (``duration_s`` reached)."""
        return self._stepper.finished

    # -- start ----------------------------------------------------------------------------

    def _servo_present(self):
        """True once one node both publishes the commands and subscribes the states (matched)."""
        if (self._state_publisher.get_subscription_count() < 1
                or self._command_subscription.get_publisher_count() < 1):
            return False
        commanders = {(i.node_namespace, i.node_name) for i in
                      self.get_publishers_info_by_topic(self._command_subscription.topic_name)}
        listeners = {(i.node_namespace, i.node_name) for i in
                     self.get_subscriptions_info_by_topic(self._state_publisher.topic_name)}
        return bool(commanders & listeners)

    def _start_conditions(self):
        """None once stepping may start, else what is still awaited."""
        if not self.config.wait_for_servo:
            return None
        if not self._servo_present():
            return (f'a servo (a node publishing {self._command_subscription.topic_name} and '
                    f'subscribing {self._state_publisher.topic_name})')
        wanted = self.config.wait_for_subscribers
        matched = self._state_publisher.get_subscription_count()
        if matched < wanted:
            return (f'{wanted} subscriptions of {self._state_publisher.topic_name} '
                    f'({matched} matched)')
        return None

    def _try_start(self):
        if self._stepper.started or self.finished:
            return
        awaited = self._start_conditions()
        now = time.monotonic()
        if awaited is None and self.config.start_delay_s > 0.0:
            if self._ready_since is None:
                self._ready_since = now
                self.get_logger().info(f'ready: starting in {self.config.start_delay_s} s')
            if now - self._ready_since < self.config.start_delay_s:
                return
        if awaited is not None:
            self._ready_since = None
            if now - self._waiting_reported >= _WAITING_REPORT_PERIOD_S:
                self._waiting_reported = now
                self.get_logger().info(f'waiting for {awaited}')
                self._publish_diagnostics(waiting=True)
            return
        self._start_timer.cancel()
        self.get_logger().info('stepping')
        if self.config.lockstep:
            self._timeout_timer = self.create_timer(self.config.lockstep_timeout_s,
                                                    self._stepper.on_timeout,
                                                    clock=self._steady)
        self._stepper.start()
        if not self.config.lockstep and not self.finished:
            self._tick_timer = self.create_timer(self.config.period_s, self._stepper.on_tick,
                                                 clock=self._steady)

    # -- publishing -----------------------------------------------------------------------

    def _publish_state(self):
        """Publish the readings of the current step, stamped t_k, then /clock t_k.

        The crank reading goes out before the joint state of the same step, so
        a real-time servo's latest reading is usually of the state's instant; a
        lock-step servo pairs the two by stamp whatever their arrival order.
        ``/clock`` comes last: the state is what the servo waits for, and it
        starts its cycle while the clock is still being sent (its clock then
        reads t_(k-1) for a moment, well inside ``max_stamp_lead_s``).
        """
        sec, nanosec = wire.stamp_parts(self._stepper.time_ns)
        reading = self._arm.read_sensors()
        state = self._state
        state.set_stamp(sec, nanosec)
        views = state.views
        views['position'][:] = reading.joint_positions
        velocity = self.config.publish_velocity
        if velocity:
            views['velocity'][:] = self._plant.velocities
        if self._crank_publisher is not None:  # before the state: the servo pairs by stamp
            crank_state = self._crank_state
            crank_state.set_stamp(sec, nanosec)
            crank_state.views['position'][0] = reading.crank_angle
            if velocity:
                crank_state.views['velocity'][0] = self._crank.velocity
            self._crank_publisher.publish(crank_state.data())
            self._grip_wrench.publish(sec, nanosec)
        self._state_publisher.publish(state.data())
        clock = self._clock_message
        clock.set_stamp(sec, nanosec)
        self._clock_publisher.publish(clock.data())
        if self._true_state_publisher is not None:
            true_state = self._true_state
            true_state.set_stamp(sec, nanosec)
            true_state.views['position'][:] = self._plant.positions
            true_state.views['velocity'][:] = self._plant.velocities
            self._true_state_publisher.publish(true_state.data())

    def _publish_diagnostics(self, waiting=False):
        level, message, values = self._stepper.diagnostics(waiting)
        status = DiagnosticStatus(level=_LEVELS[level],
                                  name=wire.status_name(self.get_name(), wire.BRIDGE_TASK),
                                  message=message, hardware_id='sim_bridge',
                                  values=[KeyValue(key=k, value=v) for k, v in values])
        diagnostics = DiagnosticArray(status=[status])
        diagnostics.header.stamp = _time_message(self._stepper.time_ns)
        self._diagnostics_publisher.publish(diagnostics)

    # -- commands -------------------------------------------------------------------------

    def _on_incompatible(self, event):
        self.get_logger().warning(
            f'{self._command_subscription.topic_name}: a publisher offers incompatible QoS '
            f'(policy {event.last_policy_kind.name}); publish commands RELIABLE')

    def _on_command(self, data):
        """Take one serialized ``/joint_commands`` message (CDR bytes)."""
        try:
            command = self._command_decoder.decode(data)
        except InputError as error:  # malformed: rejected (counted), answers no stamp
            self._stepper.on_command(None, str(error), None)
            return
        torque, reason = self._parser.parse(command.name, command.effort)
        self._stepper.on_command(torque, reason, wire.stamp_ns(command.stamp))

    # -- the stepper's outlets ------------------------------------------------------------

    def _apply(self, torque):
        return self._arm.apply(torque, self.config.period_s).saturated

    def _arm_timeout(self, armed):
        if self._timeout_timer is None:
            return
        if armed:
            self._timeout_timer.reset()
        else:
            self._timeout_timer.cancel()

    def _stop_timers(self):
        for timer in (self._timeout_timer, self._tick_timer):
            if timer is not None:
                timer.cancel()

    def _log(self, level, text, throttle=None):
        """Log one line of the stepper; a ``throttle`` key logs at most once a second."""
        if throttle is not None:
            now_s = time.monotonic()
            if now_s - self._logged_s.get(throttle, -math.inf) < _LOG_THROTTLE_S:
                return
            self._logged_s[throttle] = now_s
        logger = self.get_logger()
        if level == 'error':
            logger.error(text)
        elif level == 'warning':
            logger.warning(text)
        else:
            logger.info(text)

    # -- lifetime -------------------------------------------------------------------------

    def flush(self, timeout_s=_FLUSH_TIMEOUT_S):
        """Wait (at most ``timeout_s`` in all) until matched readers acknowledged everything."""
        return flush_publishers((self._clock_publisher, self._state_publisher,
                                 self._crank_publisher, self._true_state_publisher,
                                 self._diagnostics_publisher,
                                 self._grip_wrench and self._grip_wrench.publisher), timeout_s)

    def close(self):
        """Stop stepping and disconnect the physics (idempotent)."""
        for timer in (self._start_timer, self._timeout_timer, self._tick_timer):
            if timer is not None:
                timer.cancel()
        self._plant.close()


def _step_until_done(node, stop):
    """Spin the bridge until a stop request or the end of ``duration_s``; tear down."""
    executor = make_executor(node.config.executor)
    executor.add_node(node)
    code = EXIT_OK
    try:
        spin_until_stopped(executor, stop, done=lambda: node.finished)
        if rclpy.ok():
            node.flush()
    except ExternalShutdownException:
        pass
    except Exception as exc:  # noqa: B902 - report any failure of a step, then exit 1
        rclpy.logging.get_logger('bridge').error(
            f'Stopped by an error at step {node.step_index}: {type(exc).__name__}: {exc}')
        code = EXIT_RUNTIME_ERROR
    finally:
        node.close()
        shut_down(executor, node)
    return code


def main(args=None):
    """Run the bridge until SIGINT/SIGTERM or the end of ``duration_s``.

    Args:
        args: Command-line arguments for rclpy (default ``sys.argv``).

    Returns:
        0 on a clean stop, 2 if it cannot start (an invalid parameter or URDF,
        parameter file, ROS arguments or ``ROS_DOMAIN_ID``; the reason is
        logged), 1 on a failure while running.
    """
    return run_node('bridge', BridgeNode, _step_until_done, args, signal_names=_STOP_SIGNALS)


if __name__ == '__main__':
    sys.exit(main())
