"""Bridge node: a thin ROS 2 adapter over the emulated arm (SPEC §3.3, §3.4).

The node owns the simulation: a :class:`~sim_bridge.plant.Plant` with the
thesis's devices around it (:class:`~sim_bridge.emulated_arm.EmulatedArm`:
DC amplifier, backlash, friction, potentiometers, payload and disturbance
events) and optionally a :class:`~sim_bridge.crank.Crank` in the hand. It
publishes ``/clock`` (it is the source of simulation time, so it runs with
``use_sim_time`` false), the potentiometer readings on ``/joint_states``
(and ``/crank/joint_states``), ``/diagnostics``, and takes effort commands
by joint name from ``/joint_commands``. Every torque applied is clamped to
the URDF's effort limits (counted: the ideal amplifier has no limit), and
the URDF is checked before PyBullet loads it (:mod:`sim_bridge.urdf_check`).

Lock-step (``lockstep:=true``, the default): for each step k the node
publishes ``/clock`` t_k, then the state of step k stamped t_k = k·P, and
waits for the command stamped exactly t_k; that command is held over one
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
the spin loop checks between callbacks.

Run: ``bridge --ros-args -p lockstep:=true -p duration_s:=5.0`` (see
``docs/bridge_node.md``).
"""

import array
from collections import deque
from dataclasses import dataclass
import math
import sys
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMessage
from sensor_msgs.msg import JointState
from sim_bridge.crank import Crank, THESIS_RADIUS_M
from sim_bridge.devices.device_config import DeviceConfig
from sim_bridge.emulated_arm import EmulatedArm
from sim_bridge.events import EventSchedule
from sim_bridge.plant import Plant
from takegaki_control.errors import ConfigError, ConfigTypeError, ModelError
from takegaki_control.resources import resolve_path
from takegaki_control.ros.diagnostic_names import BRIDGE_TASK, status_name
from takegaki_control.ros.node_runtime import (EXIT_OK, EXIT_RUNTIME_ERROR, flush_publishers,
                                               GuardedParameterService, LOCKSTEP_QOS,
                                               make_executor, read_only_after_start, RELIABLE_QOS,
                                               run_node, shut_down, spin_until_stopped)
from takegaki_control.validation import as_bool, as_int, as_real
import yaml

MISSING_COMMAND_POLICIES = ('hold', 'zero', 'gravity')
EXECUTORS = ('events', 'single')
CRANK_GRIPS = ('point', 'fixed')
#: Keys of the ``crank_options`` mapping (further ``sim_bridge.Crank`` keywords).
CRANK_OPTIONS = ('max_grip_offset_m', 'max_force_n', 'arm_mass_kg', 'handle_mass_kg',
                 'damping_nm_s_per_rad', 'initial_angle_rad')
NANOSECONDS_PER_SECOND = 1_000_000_000

_START_POLL_PERIOD_S = 0.02
_WAITING_REPORT_PERIOD_S = 1.0
_FLUSH_TIMEOUT_S = 10.0
_PUBLISH_TIMES_KEPT = 64
_STOP_SIGNALS = ('SIGINT', 'SIGTERM')

#: name: (default, description). Every parameter is read-only once the node runs.
PARAMETERS = {
    'robot_description': ('', 'URDF XML of the arm; if non-empty it is used instead of '
                              'urdf_path'),
    'urdf_path': ('si_4dof.urdf', 'URDF file, or the name of a shipped one in config/urdf'),
    'initial_positions': ([], 'joint angles at t = 0, rad, in URDF joint order '
                              '(empty: all zero)'),
    'period_s': (0.001, 'servo period P, s: states are published and commands held every P '
                        '(a whole number of ns)'),
    'physics_step_s': (0.001, 'largest physics substep, s; P is split into equal substeps'),
    'lockstep': (True, 'true: wait for the command answering each state (deterministic); '
                       'false: wall-clock real time'),
    'lockstep_timeout_s': (1.0, 'lock-step: wall time to wait for the command of a state, s'),
    'missing_command_policy': ('gravity', 'lock-step torque when no command came in time: '
                                          'hold | zero | gravity'),
    'watchdog_timeout_s': (0.1, 'real time: no valid command for this long (wall, s) puts '
                                'the arm in the safe state (gravity hold); 0 = off'),
    'wait_for_servo': (True, 'start stepping only once a node publishing /joint_commands '
                             'and subscribing /joint_states is matched'),
    'wait_for_subscribers': (1, 'with wait_for_servo: also wait until /joint_states has this '
                                'many matched subscriptions (2: the servo and a recorder)'),
    'start_delay_s': (0.0, 'wall time to wait, once the start conditions hold, before the '
                           'first state (late discovery matches, e.g. of a recorder, settle), s'),
    'computation_delay_cycles': (0, 'the command answering state k acts over '
                                    '[t_(k+d), t_(k+d) + P); 1 = the thesis hardware'),
    'publish_velocity': (False, 'also publish the TRUE joint velocities (the potentiometers '
                                'measure none)'),
    'publish_true_state': (False, 'also publish the true joint positions and velocities on '
                                  'bridge/true_joint_states (ground truth for analysis)'),
    'devices': ('', 'YAML mapping of the emulated devices (sim_bridge.DeviceConfig); '
                    'empty: ideal'),
    'crank_enabled': (False, 'put a crank in the hand and publish /crank/joint_states'),
    'crank_radius_m': (THESIS_RADIUS_M, 'crank radius, m'),
    'crank_centre_world': ([], 'crank centre (x, y, z), m; empty: place the handle at the hand'),
    'crank_initial_angle_rad': (0.0, 'crank angle at gripping, rad about +z from +x '
                                     '(ignored when crank_centre_world is given)'),
    'crank_grip': ('point', 'hand-handle joint: point | fixed'),
    'crank_hand_link': ('hand', 'the arm link that holds the handle'),
    'crank_options': ('', 'YAML mapping of further sim_bridge.Crank keywords: '
                          'max_grip_offset_m, max_force_n, arm_mass_kg, handle_mass_kg, '
                          'damping_nm_s_per_rad, initial_angle_rad (with crank_centre_world)'),
    'events': ('', 'YAML list of payload / disturbance events (sim_bridge.EventSchedule)'),
    'duration_s': (0.0, 'sim time after which the node stops stepping and exits, s; '
                        '0 = run until shut down'),
    'gravity_mps2': (9.8, 'magnitude of gravity along -z, m/s^2'),
    'diagnostics_period_s': (0.1, 'sim time between /diagnostics reports, s'),
    'executor': ('events', "'events': rclpy's EventsExecutor (faster; falls back to "
                           "'single' where missing), 'single': SingleThreadedExecutor"),
}


def stamp_ns(stamp):
    """Return a ``builtin_interfaces/Time`` as integer nanoseconds."""
    return stamp.sec * NANOSECONDS_PER_SECOND + stamp.nanosec


def time_message(nanoseconds):
    """Return integer nanoseconds (≥ 0) as a ``builtin_interfaces/Time``."""
    seconds, nanosec = divmod(nanoseconds, NANOSECONDS_PER_SECOND)
    return Time(sec=seconds, nanosec=nanosec)


def _string(field, value):
    if not isinstance(value, str):
        raise ConfigTypeError(field, value, 'a string')
    return value


#: Longest diagnostics period, s: the per-step latency samples of a window are kept until
#: its report.
MAX_DIAGNOSTICS_PERIOD_S = 60.0


def _diagnostics_period(value):
    period_s = as_real('diagnostics_period_s', value, 0.0, strict=True)
    if period_s > MAX_DIAGNOSTICS_PERIOD_S:
        raise ConfigError('diagnostics_period_s', value,
                          f'expected at most {MAX_DIAGNOSTICS_PERIOD_S:g} s (the samples of a '
                          'report are kept until it is published)')
    return period_s


def _choice(field, value, choices):
    if _string(field, value) not in choices:
        raise ConfigError(field, value, f'expected one of {list(choices)}')
    return value


def _real_array(field, value):
    """A numeric array parameter as a list of floats (empty: None)."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple, array.array)):
        raise ConfigTypeError(field, value, 'an array of numbers')
    if len(value) == 0:
        return None
    return [as_real(f'{field}[{i}]', v) for i, v in enumerate(value)]


def _yaml(field, text):
    """Parse a YAML-string parameter; empty gives None."""
    if not _string(field, text).strip():
        return None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as error:
        reason = ' '.join(str(error).split())
        raise ConfigError(field, text, f'expected YAML text ({reason})') from None


def _whole_nanoseconds(field, seconds):
    nanoseconds = round(seconds * NANOSECONDS_PER_SECOND)
    if abs(seconds * NANOSECONDS_PER_SECOND - nanoseconds) > 1e-3:
        raise ConfigError(field, seconds, 'expected a whole number of nanoseconds')
    return nanoseconds


def _crank_options(text):
    options = _yaml('crank_options', text)
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ConfigTypeError('crank_options', text, 'a YAML mapping')
    unknown = sorted(set(options) - set(CRANK_OPTIONS))
    if unknown:
        raise ConfigError(f'crank_options.{unknown[0]}', options[unknown[0]],
                          f'unknown key; expected one of {list(CRANK_OPTIONS)}')
    return {key: as_real(f'crank_options.{key}', value) for key, value in options.items()}


@dataclass(frozen=True)
class BridgeConfig:
    """The validated bridge parameters (see :data:`PARAMETERS`).

    Build with :meth:`from_parameters`. ``devices`` and ``events`` hold the
    parsed YAML (validated against the arm when it is built); array
    parameters hold lists of floats or None when empty.
    """

    robot_description: str
    urdf_path: str
    initial_positions: object
    period_s: float
    period_ns: int
    physics_step_s: float
    lockstep: bool
    lockstep_timeout_s: float
    missing_command_policy: str
    watchdog_timeout_s: float
    wait_for_servo: bool
    wait_for_subscribers: int
    start_delay_s: float
    computation_delay_cycles: int
    publish_velocity: bool
    publish_true_state: bool
    devices: object
    crank_enabled: bool
    crank_radius_m: float
    crank_centre_world: object
    crank_initial_angle_rad: float
    crank_grip: str
    crank_hand_link: str
    crank_options: dict
    events: object
    duration_s: float
    duration_ns: int
    gravity_mps2: float
    diagnostics_period_s: float
    executor: str

    @classmethod
    def from_parameters(cls, values):
        """Validate a mapping of parameter name to value (missing names take defaults).

        Raises:
            ConfigError, ConfigTypeError: Naming the parameter at fault.
        """
        unknown = sorted(set(values) - set(PARAMETERS))
        if unknown:
            raise ConfigError(unknown[0], values[unknown[0]],
                              f'unknown parameter; expected one of {sorted(PARAMETERS)}')
        v = {name: values.get(name, default) for name, (default, _) in PARAMETERS.items()}
        robot_description = _string('robot_description', v['robot_description'])
        urdf_path = _string('urdf_path', v['urdf_path'])
        if not robot_description.strip():
            robot_description = ''
            urdf_path = resolve_path(urdf_path, 'urdf', field='urdf_path')
        period_s = as_real('period_s', v['period_s'], 0.0, strict=True)
        period_ns = _whole_nanoseconds('period_s', period_s)
        duration_s = as_real('duration_s', v['duration_s'], 0.0)
        centre = _real_array('crank_centre_world', v['crank_centre_world'])
        if centre is not None and len(centre) != 3:
            raise ConfigError('crank_centre_world', v['crank_centre_world'],
                              'expected (x, y, z) in m, or empty')
        return cls(
            robot_description=robot_description,
            urdf_path=urdf_path,
            initial_positions=_real_array('initial_positions', v['initial_positions']),
            period_s=period_s,
            period_ns=period_ns,
            physics_step_s=as_real('physics_step_s', v['physics_step_s'], 0.0, strict=True),
            lockstep=as_bool('lockstep', v['lockstep']),
            lockstep_timeout_s=as_real('lockstep_timeout_s', v['lockstep_timeout_s'], 0.0,
                                       strict=True),
            missing_command_policy=_choice('missing_command_policy',
                                           v['missing_command_policy'],
                                           MISSING_COMMAND_POLICIES),
            watchdog_timeout_s=as_real('watchdog_timeout_s', v['watchdog_timeout_s'], 0.0),
            wait_for_servo=as_bool('wait_for_servo', v['wait_for_servo']),
            wait_for_subscribers=as_int('wait_for_subscribers', v['wait_for_subscribers'], 1),
            start_delay_s=as_real('start_delay_s', v['start_delay_s'], 0.0),
            computation_delay_cycles=as_int('computation_delay_cycles',
                                            v['computation_delay_cycles'], 0),
            publish_velocity=as_bool('publish_velocity', v['publish_velocity']),
            publish_true_state=as_bool('publish_true_state', v['publish_true_state']),
            devices=_yaml('devices', v['devices']),
            crank_enabled=as_bool('crank_enabled', v['crank_enabled']),
            crank_radius_m=as_real('crank_radius_m', v['crank_radius_m'], 0.0, strict=True),
            crank_centre_world=centre,
            crank_initial_angle_rad=as_real('crank_initial_angle_rad',
                                            v['crank_initial_angle_rad']),
            crank_grip=_choice('crank_grip', v['crank_grip'], CRANK_GRIPS),
            crank_hand_link=_string('crank_hand_link', v['crank_hand_link']),
            crank_options=_crank_options(v['crank_options']),
            events=_yaml('events', v['events']),
            duration_s=duration_s,
            duration_ns=round(duration_s * NANOSECONDS_PER_SECOND),
            gravity_mps2=as_real('gravity_mps2', v['gravity_mps2'], 0.0),
            diagnostics_period_s=_diagnostics_period(v['diagnostics_period_s']),
            executor=_choice('executor', v['executor'], EXECUTORS),
        )

    def build_arm(self):
        """Build the plant, the crank and the emulated arm.

        Returns:
            EmulatedArm: The arm (its ``plant`` and ``crank`` attributes give the rest).

        Raises:
            ConfigError, ConfigTypeError, ModelError: Naming the parameter at fault
                (``initial_positions``, ``devices.*``, ``events[i].*``, ``crank_*``),
                or the URDF element (``urdf_path.link[orphan]``, and
                ``urdf_path.joint[j].limit.effort`` for a movable joint without a
                finite effort limit > 0: the bridge clamps commands to it).
        """
        kwargs = {'initial_positions': self.initial_positions,
                  'time_step_s': self.physics_step_s, 'gravity_mps2': self.gravity_mps2}
        if self.robot_description:
            plant = Plant.from_urdf_xml(self.robot_description, **kwargs)
        else:
            plant = Plant(self.urdf_path, **kwargs)
        try:
            self._check_effort_limits(plant)
            crank = self._build_crank(plant) if self.crank_enabled else None
            devices = DeviceConfig.from_dict(self.devices, joint_count=plant.dof)
            events = EventSchedule.from_config(self.events)
            return EmulatedArm(plant, devices, events, crank, max_substep_s=self.physics_step_s)
        except BaseException:
            plant.close()
            raise

    def _check_effort_limits(self, plant):
        source = 'robot_description' if self.robot_description else 'urdf_path'
        for name, limit in zip(plant.joint_names, plant.effort_limits):
            if not (math.isfinite(limit) and limit > 0.0):
                raise ModelError(f'{source}.joint[{name}].limit.effort', float(limit),
                                 'the bridge clamps every command to the effort limit: '
                                 'expected a finite <limit effort> > 0')

    def _build_crank(self, plant):
        if self.crank_hand_link not in plant.link_names:
            raise ConfigError('crank_hand_link', self.crank_hand_link,
                              f'unknown link; expected one of {list(plant.link_names)}')
        centre = self.crank_centre_world
        options = dict(self.crank_options)
        options.setdefault('initial_angle_rad',
                           self.crank_initial_angle_rad if centre is None else None)
        try:
            return Crank(plant, radius_m=self.crank_radius_m, centre_world=centre,
                         grip=self.crank_grip, hand_link=self.crank_hand_link, **options)
        except ConfigError as error:
            raise ConfigError(error.field.replace('crank.', 'crank_', 1), error.value,
                              error.reason) from None


class CommandParser:
    """Turns ``/joint_commands`` messages into torques in URDF joint order.

    Args:
        joint_names: The arm's joints in URDF order.
    """

    def __init__(self, joint_names):
        self._joint_names = tuple(joint_names)
        self._index = {name: i for i, name in enumerate(joint_names)}
        self._cached_names = None
        self._cached_order = None

    def parse(self, names, efforts):
        """Map efforts by joint name into URDF order.

        Args:
            names: Joint names of the message.
            efforts: Efforts of the message, N·m (or N), one per name.

        Returns:
            tuple: (torque, None) with the torque vector, or (None, reason) if
            the command is rejected: lengths differ, a joint is unknown,
            repeated or missing, or an effort is not finite.
        """
        names = list(names)
        if len(efforts) != len(names):
            return None, (f'{len(names)} names but {len(efforts)} efforts; '
                          'expected one effort per name')
        if names != self._cached_names:
            order = []
            for name in names:
                index = self._index.get(name)
                if index is None:
                    return None, (f'unknown joint {name!r}; expected '
                                  f'{list(self._joint_names)}')
                order.append(index)
            if len(set(order)) != len(order):
                return None, f'a joint is named twice in {names}'
            if len(order) != len(self._joint_names):
                missing = [n for n in self._joint_names if n not in names]
                return None, f'partial command: no effort for {missing}'
            self._cached_names = names
            self._cached_order = np.array(order)
        values = np.asarray(efforts, dtype=np.float64)
        if not np.all(np.isfinite(values)):
            return None, f'non-finite effort {values.tolist()}'
        torque = np.empty(len(values))
        torque[self._cached_order] = values
        return torque, None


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
        for name, (default, description) in PARAMETERS.items():
            values[name] = self.declare_parameter(name, default, ParameterDescriptor(
                description=description, read_only=True, dynamic_typing=True)).value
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
        self._effort_limits = self._plant.effort_limits
        self._parser = CommandParser(self._joint_names)
        self._diagnostics_every = max(1, round(config.diagnostics_period_s / config.period_s))

        # Lock-step: keep-all, so a recorder that falls behind loses no step.
        output_qos = LOCKSTEP_QOS if config.lockstep else RELIABLE_QOS
        self._clock_publisher = self.create_publisher(ClockMessage, '/clock', output_qos)
        self._state_publisher = self.create_publisher(JointState, 'joint_states', output_qos)
        self._crank_publisher = None
        self._true_state_publisher = None
        if config.publish_true_state:
            self._true_state_publisher = self.create_publisher(
                JointState, 'bridge/true_joint_states', output_qos)
        if self._crank is not None:
            self._crank_publisher = self.create_publisher(JointState, 'crank/joint_states',
                                                          output_qos)
        self._diagnostics_publisher = self.create_publisher(DiagnosticArray, '/diagnostics',
                                                            output_qos)
        self._command_subscription = self.create_subscription(
            JointState, 'joint_commands', self._on_command, RELIABLE_QOS,
            event_callbacks=SubscriptionEventCallbacks(incompatible_qos=self._on_incompatible))

        self._state = JointState(name=list(self._joint_names))
        self._crank_state = JointState(name=['crank'])
        self._true_state = JointState(name=list(self._joint_names))
        self._clock_message = ClockMessage()
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._step = 0
        self._started = False
        self.finished = False
        self._awaiting_ns = None
        self._final_answer_awaited = False
        self._deadline = math.inf
        self._pending = deque()
        self._last_answer = None
        self._held = None
        self._held_stamp_ns = -1
        self._last_command_wall = None
        self._watchdog_tripped = False
        self._publish_wall = {}
        self._publish_order = deque()
        self._latencies_s = []
        self._counts = dict.fromkeys(
            ('commands_applied', 'missing_commands', 'stale_commands', 'rejected_commands',
             'late_commands', 'watchdog_trips', 'missed_cycles', 'effort_limited_steps',
             'saturated_steps', 'policy_steps', 'safe_state_steps'), 0)
        self._reported_counts = dict(self._counts)
        self._last_rejection = ''
        self._start_wall = None
        self._last_tick_wall = None
        self._waiting_reported = -math.inf
        self._ready_since = None
        self._amplifier_saturated = []
        self._effort_limited = []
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

    # -- properties -----------------------------------------------------------------------

    @property
    def arm(self):
        """EmulatedArm: The simulation (plant, devices, crank) behind the topics."""
        return self._arm

    @property
    def step_index(self):
        """int: Index k of the last published state."""
        return self._step

    @property
    def counts(self):
        """dict: Counters reported in ``/diagnostics`` (a copy)."""
        return dict(self._counts)

    def _time_ns(self):
        return self._step * self.config.period_ns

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
        if self._started or self.finished:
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
        self._started = True
        self._start_wall = time.monotonic()
        self._last_command_wall = self._start_wall
        self.get_logger().info('stepping')
        if self.config.lockstep:
            self._timeout_timer = self.create_timer(self.config.lockstep_timeout_s,
                                                    self._on_timeout, clock=self._steady)
        self._publish_state()
        if self._finish_if_done():
            return
        if self.config.lockstep:
            self._await_command()
        else:
            self._last_tick_wall = time.monotonic()
            self._tick_timer = self.create_timer(self.config.period_s, self._on_tick,
                                                 clock=self._steady)

    # -- publishing -----------------------------------------------------------------------

    def _publish_state(self):
        """Publish /clock, then the readings of the current step, stamped t_k."""
        t_ns = self._time_ns()
        stamp = time_message(t_ns)
        reading = self._arm.read_sensors()
        self._clock_message.clock = stamp
        self._clock_publisher.publish(self._clock_message)
        state = self._state
        state.header.stamp = stamp
        state.position = reading.joint_positions.tolist()
        if self.config.publish_velocity:
            state.velocity = self._plant.velocities.tolist()
        self._state_publisher.publish(state)
        if self._crank_publisher is not None:
            crank_state = self._crank_state
            crank_state.header.stamp = stamp
            crank_state.position = [float(reading.crank_angle)]
            if self.config.publish_velocity:
                crank_state.velocity = [float(self._crank.velocity)]
            self._crank_publisher.publish(crank_state)
        if self._true_state_publisher is not None:
            true_state = self._true_state
            true_state.header.stamp = stamp
            true_state.position = self._plant.positions.tolist()
            true_state.velocity = self._plant.velocities.tolist()
            self._true_state_publisher.publish(true_state)
        self._remember_publish(t_ns)
        if self._step % self._diagnostics_every == 0:
            self._publish_diagnostics()

    def _remember_publish(self, t_ns):
        self._publish_wall[t_ns] = time.monotonic()
        self._publish_order.append(t_ns)
        if len(self._publish_order) > _PUBLISH_TIMES_KEPT:
            self._publish_wall.pop(self._publish_order.popleft(), None)

    def _record_latency(self, t_ns):
        published = self._publish_wall.get(t_ns)
        if published is not None:
            self._latencies_s.append((t_ns // self.config.period_ns,
                                      time.monotonic() - published))

    def _publish_diagnostics(self, waiting=False):
        counts = self._counts
        values = [('mode', 'lockstep' if self.config.lockstep else 'realtime'),
                  ('step', str(self._step)),
                  ('sim_time_s', repr(self._time_ns() / NANOSECONDS_PER_SECOND))]
        values += [(name, str(count)) for name, count in counts.items()]
        watchdog = 'off' if self.config.lockstep or self.config.watchdog_timeout_s == 0.0 \
            else ('tripped' if self._watchdog_tripped else 'ok')
        values.append(('watchdog', watchdog))
        values.append(('last_rejection', self._last_rejection))
        if self._latencies_s:
            latencies = np.array([latency for _, latency in self._latencies_s])
            values += [('latency_p50_ms', f'{1e3 * np.percentile(latencies, 50):.4f}'),
                       ('latency_p99_ms', f'{1e3 * np.percentile(latencies, 99):.4f}'),
                       ('latency_max_ms', f'{1e3 * latencies.max():.4f}'),
                       ('latency_samples_us', ' '.join(
                           f'{step}:{1e6 * latency:.1f}' for step, latency in self._latencies_s))]
            self._latencies_s = []
        if self._effort_limited:
            values.append(('effort_limited_step_flags', ' '.join(self._effort_limited)))
            self._effort_limited = []
        if self._amplifier_saturated:
            values.append(('amplifier_saturated_steps', ' '.join(self._amplifier_saturated)))
            self._amplifier_saturated = []
        if self._start_wall is not None:
            wall_s = time.monotonic() - self._start_wall
            values.append(('wall_time_s', f'{wall_s:.6f}'))
            if not self.config.lockstep:
                lag = wall_s - self._time_ns() / NANOSECONDS_PER_SECOND
                values.append(('sim_lag_s', f'{lag:.6f}'))
        increased = [name for name in counts
                     if counts[name] > self._reported_counts[name]
                     and name not in ('commands_applied', 'saturated_steps')]
        self._reported_counts = dict(counts)
        if waiting:
            level, message = DiagnosticStatus.WARN, 'waiting for a servo'
        elif self._watchdog_tripped:
            level = DiagnosticStatus.ERROR
            message = (f'no valid command for more than {self.config.watchdog_timeout_s} s: '
                       'safe state (gravity hold)')
        elif self.finished:
            level, message = DiagnosticStatus.OK, 'finished'
        elif increased:
            level, message = DiagnosticStatus.WARN, 'increased: ' + ', '.join(increased)
        else:
            level, message = DiagnosticStatus.OK, 'stepping'
        status = DiagnosticStatus(level=level, name=status_name(self.get_name(), BRIDGE_TASK),
                                  message=message,
                                  hardware_id='sim_bridge',
                                  values=[KeyValue(key=k, value=v) for k, v in values])
        diagnostics = DiagnosticArray(status=[status])
        diagnostics.header.stamp = time_message(self._time_ns())
        self._diagnostics_publisher.publish(diagnostics)

    # -- commands -------------------------------------------------------------------------

    def _on_incompatible(self, event):
        self.get_logger().warning(
            f'{self._command_subscription.topic_name}: a publisher offers incompatible QoS '
            f'(policy {event.last_policy_kind.name}); publish commands RELIABLE')

    def _reject(self, reason):
        self._counts['rejected_commands'] += 1
        self._last_rejection = reason
        self.get_logger().warning(f'command rejected: {reason}', throttle_duration_sec=1.0)

    def _on_command(self, message):
        torque, reason = self._parser.parse(message.name, message.effort)
        t_ns = stamp_ns(message.header.stamp)
        if reason is not None:
            self._reject(reason)
        if not self._started or self.finished:
            if reason is None:
                self._counts['stale_commands'] += 1
            return
        if self.config.lockstep:
            if t_ns != self._awaiting_ns:
                if reason is None:
                    self._counts['stale_commands'] += 1
                return
            self._record_latency(t_ns)
            if self._final_answer_awaited:
                self._finish()
                return
            if reason is not None:  # the awaited answer is unusable: as if none came
                self._counts['policy_steps'] += 1
                torque = self._policy_torque()
            else:
                self._counts['commands_applied'] += 1
            self._advance(torque)
            return
        if reason is not None:
            return
        if t_ns < self._held_stamp_ns or t_ns > self._time_ns():
            self._counts['stale_commands'] += 1
            return
        if t_ns < self._time_ns() - self.config.period_ns:
            self._counts['late_commands'] += 1
        self._record_latency(t_ns)
        self._held = torque
        self._held_stamp_ns = t_ns
        self._last_command_wall = time.monotonic()
        if self._watchdog_tripped:
            self._watchdog_tripped = False
            self.get_logger().info('commands are back: watchdog cleared')

    # -- stepping -------------------------------------------------------------------------

    def _await_command(self):
        self._awaiting_ns = self._time_ns()
        self._deadline = time.monotonic() + self.config.lockstep_timeout_s
        self._timeout_timer.reset()

    def _on_timeout(self):
        if self._awaiting_ns is None or time.monotonic() < self._deadline:
            return
        if self._final_answer_awaited:  # nothing to integrate: not a missing command
            self.get_logger().warning(f'no answer to the last state within '
                                      f'{self.config.lockstep_timeout_s} s')
            self._finish()
            return
        self._counts['missing_commands'] += 1
        self._counts['policy_steps'] += 1
        self.get_logger().warning(
            f'no command stamped {self._awaiting_ns / NANOSECONDS_PER_SECOND!r} s within '
            f'{self.config.lockstep_timeout_s} s: applying '
            f'{self.config.missing_command_policy!r}', throttle_duration_sec=1.0)
        self._advance(self._policy_torque())

    def _policy_torque(self):
        """The torque ``missing_command_policy`` gives for a state with no usable answer."""
        policy = self.config.missing_command_policy
        if policy == 'hold' and self._last_answer is not None:
            return self._last_answer
        if policy == 'zero':
            return np.zeros(len(self._joint_names))
        return self._plant.gravity_torque()

    def _on_tick(self):
        if self.finished:
            return
        now = time.monotonic()
        gap = now - self._last_tick_wall
        self._last_tick_wall = now
        missed = int(gap / self.config.period_s - 0.5)
        if missed > 0:
            self._counts['missed_cycles'] += missed
        watchdog_s = self.config.watchdog_timeout_s
        if watchdog_s > 0.0 and now - self._last_command_wall > watchdog_s:
            if not self._watchdog_tripped:
                self._watchdog_tripped = True
                self._counts['watchdog_trips'] += 1
                self.get_logger().error(
                    f'no valid command for {watchdog_s} s: safe state (gravity hold)')
                self._publish_diagnostics()
            torque = None
        else:
            torque = self._held
        if torque is None:
            self._counts['safe_state_steps'] += 1
            torque = self._plant.gravity_torque()
        else:
            self._counts['commands_applied'] += 1
        self._advance(torque)

    def _advance(self, torque):
        """Hold the answer to the current state for one period, then publish the next state."""
        if self._timeout_timer is not None:
            self._timeout_timer.cancel()
        self._awaiting_ns = None
        limits = self._effort_limits
        limited = np.abs(torque) > limits
        if limited.any():  # the arm's rated effort bounds even an ideal amplifier
            torque = np.clip(torque, -limits, limits)
            self._counts['effort_limited_steps'] += 1
            self._effort_limited.append(
                f"{self._step}:{''.join('1' if flag else '0' for flag in limited)}")
        self._last_answer = torque
        pending = self._pending
        pending.append(torque)
        command = pending.popleft() if len(pending) > self.config.computation_delay_cycles \
            else pending[0]
        applied = self._arm.apply(command, self.config.period_s)
        if applied.saturated.any():
            self._counts['saturated_steps'] += 1
            self._amplifier_saturated.append(
                f"{self._step}:{''.join('1' if flag else '0' for flag in applied.saturated)}")
        self._step += 1
        self._publish_state()
        if self._finish_if_done():
            return
        if self.config.lockstep:
            self._await_command()

    def _finish_if_done(self):
        if self.config.duration_ns <= 0 or self._time_ns() < self.config.duration_ns:
            return False
        if self.config.lockstep:
            # The run ends with the answer to its last state (or that answer's timeout),
            # so the servo's last command is out before the bridge is gone.
            self._final_answer_awaited = True
            self._await_command()
        else:
            self._finish()
        return True

    def _finish(self):
        self._awaiting_ns = None
        self.finished = True
        for timer in (self._timeout_timer, self._tick_timer):
            if timer is not None:
                timer.cancel()
        self._publish_diagnostics()
        self.get_logger().info(
            f'duration {self.config.duration_s} s reached after {self._step} steps: '
            f'{self._counts}')

    # -- lifetime -------------------------------------------------------------------------

    def flush(self, timeout_s=_FLUSH_TIMEOUT_S):
        """Wait (at most ``timeout_s`` in all) until matched readers acknowledged everything."""
        return flush_publishers((self._clock_publisher, self._state_publisher,
                                 self._crank_publisher, self._true_state_publisher,
                                 self._diagnostics_publisher), timeout_s)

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
