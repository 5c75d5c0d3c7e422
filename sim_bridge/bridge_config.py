"""The bridge node's parameters as data, validated into a :class:`BridgeConfig` (ROS-free).

:data:`PARAMETERS` is a table of
:class:`~takegaki_control.ros.servo_parameters.ParameterSpec`, the kind the
servo's parameters use: the node declares each one from it (read-only,
``apply='startup'``; dynamically typed, so a value of the wrong type reaches
:meth:`BridgeConfig.from_parameters` and is refused naming the parameter).
:meth:`BridgeConfig.build_arm` builds the plant, crank and emulated arm the
configuration describes. Errors come from :mod:`takegaki_control.validation`.
"""

from dataclasses import dataclass
import math

from sim_bridge.crank import Crank, CRANK_GRIPS, THESIS_RADIUS_M
from sim_bridge.devices.device_config import DeviceConfig
from sim_bridge.emulated_arm import EmulatedArm
from sim_bridge.events import EventSchedule
from sim_bridge.plant import Plant
from takegaki_control.errors import ConfigError, ModelError
from takegaki_control.resources import resolve_path
from takegaki_control.ros.realtime_process import (cpu_affinity, cpu_dma_latency,
                                                   PARAMETERS as REALTIME_PARAMETERS,
                                                   realtime_priority)
from takegaki_control.ros.servo_parameters import ParameterSpec
from takegaki_control.validation import (boolean, choice, integer, mapping, NANOSECONDS_PER_SECOND,
                                         real, real_list, string, whole_nanoseconds, yaml_text)

MISSING_COMMAND_POLICIES = ('hold', 'zero', 'gravity')
EXECUTORS = ('events', 'single')
#: Keys of the ``crank_options`` mapping (further ``sim_bridge.Crank`` keywords).
CRANK_OPTIONS = ('max_grip_offset_m', 'max_force_n', 'arm_mass_kg', 'handle_mass_kg',
                 'damping_nm_s_per_rad', 'initial_angle_rad')
#: Longest diagnostics period, s: the per-step latency samples of a window are kept until
#: its report.
MAX_DIAGNOSTICS_PERIOD_S = 60.0


def _p(name, value_type, default, units, description):
    return ParameterSpec(name, value_type, default, units, description, apply='startup')


#: Every parameter of the bridge node, in declaration order; all are read-only once the
#: node runs. ``value_type`` names the rcl_interfaces ParameterType of the default.
PARAMETERS = (
    _p('robot_description', 'string', '', '',
       'URDF XML of the arm; if non-empty it is used instead of urdf_path'),
    _p('urdf_path', 'string', 'si_4dof.urdf', '',
       'URDF file, or the name of a shipped one in config/urdf'),
    _p('initial_positions', 'double_array', [], 'rad',
       'joint angles at t = 0, rad, in URDF joint order (empty: all zero)'),
    _p('period_s', 'double', 0.001, 's',
       'servo period P, s: states are published and commands held every P (a whole number of ns)'),
    _p('physics_step_s', 'double', 0.001, 's',
       'largest physics substep, s; P is split into equal substeps'),
    _p('lockstep', 'bool', True, '',
       'true: wait for the command answering each state (deterministic); false: wall-clock real '
       'time'),
    _p('lockstep_timeout_s', 'double', 1.0, 's',
       'lock-step: wall time to wait for the command of a state, s'),
    _p('missing_command_policy', 'string', 'gravity', '',
       'lock-step torque when no command came in time: hold | zero | gravity'),
    _p('watchdog_timeout_s', 'double', 0.1, 's',
       'real time: no valid command for this long (wall, s) puts the arm in the safe state '
       '(gravity hold); 0 = off'),
    _p('wait_for_servo', 'bool', True, '',
       'start stepping only once a node publishing /joint_commands and subscribing /joint_states '
       'is matched'),
    _p('wait_for_subscribers', 'integer', 1, '',
       'with wait_for_servo: also wait until /joint_states has this many matched subscriptions '
       '(2: the servo and a recorder)'),
    _p('start_delay_s', 'double', 0.0, 's',
       'wall time to wait, once the start conditions hold, before the first state (late '
       'discovery matches, e.g. of a recorder, settle), s'),
    _p('computation_delay_cycles', 'integer', 0, 'cycles',
       'the command answering state k acts over [t_(k+d), t_(k+d) + P); 1 = the thesis hardware'),
    _p('publish_velocity', 'bool', False, '',
       'also publish the TRUE joint velocities (the potentiometers measure none)'),
    _p('publish_true_state', 'bool', False, '',
       'also publish the true joint positions and velocities on bridge/true_joint_states (ground '
       'truth for analysis)'),
    _p('devices', 'string', '', '',
       'YAML mapping of the emulated devices (sim_bridge.DeviceConfig); empty: ideal'),
    _p('crank_enabled', 'bool', False, '',
       'put a crank in the hand and publish /crank/joint_states'),
    _p('crank_radius_m', 'double', THESIS_RADIUS_M, 'm',
       'crank radius, m'),
    _p('crank_centre_world', 'double_array', [], 'm',
       'crank centre (x, y, z), m; empty: place the handle at the hand'),
    _p('crank_initial_angle_rad', 'double', 0.0, 'rad',
       'crank angle at gripping, rad about +z from +x (ignored when crank_centre_world is given)'),
    _p('crank_grip', 'string', 'point', '',
       'hand-handle joint: point | fixed'),
    _p('crank_hand_link', 'string', 'hand', '',
       'the arm link that holds the handle'),
    _p('crank_options', 'string', '', '',
       'YAML mapping of further sim_bridge.Crank keywords: max_grip_offset_m, max_force_n, '
       'arm_mass_kg, handle_mass_kg, damping_nm_s_per_rad, initial_angle_rad (with '
       'crank_centre_world)'),
    _p('events', 'string', '', '',
       'YAML list of payload / disturbance events (sim_bridge.EventSchedule)'),
    _p('duration_s', 'double', 0.0, 's',
       'sim time after which the node stops stepping and exits, s; 0 = run until shut down'),
    _p('gravity_mps2', 'double', 9.8, 'm/s^2',
       'magnitude of gravity along -z, m/s^2'),
    _p('diagnostics_period_s', 'double', 0.1, 's',
       'sim time between /diagnostics reports, s'),
    _p('executor', 'string', 'events', '',
       "'events': rclpy's EventsExecutor (faster; falls back to 'single' where missing), "
       "'single': SingleThreadedExecutor"),
    *(_p(name, spec['type'], spec['default'], spec['units'], spec['description'])
      for name, spec in REALTIME_PARAMETERS.items()),
)
#: The parameter names, in declaration order.
PARAMETER_NAMES = tuple(spec.name for spec in PARAMETERS)


def _choice(field, value, choices):
    return choice(field, string(field, value), choices)


def _real_list(field, value):
    """An array parameter as a list of floats, or None when it is empty."""
    return real_list(field, value) or None


def _diagnostics_period(value):
    period_s = real('diagnostics_period_s', value, 0.0, strict=True)
    if period_s > MAX_DIAGNOSTICS_PERIOD_S:
        raise ConfigError('diagnostics_period_s', value,
                          f'expected at most {MAX_DIAGNOSTICS_PERIOD_S:g} s (the samples of a '
                          'report are kept until it is published)')
    return period_s


def _crank_options(text):
    options = mapping('crank_options', yaml_text('crank_options', text), CRANK_OPTIONS)
    return {key: real(f'crank_options.{key}', value) for key, value in options.items()}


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
    realtime_priority: int
    cpu_dma_latency_us: int
    cpu_affinity: list

    @classmethod
    def from_parameters(cls, values):
        """Validate a mapping of parameter name to value (missing names take defaults).

        Raises:
            ConfigError, ConfigTypeError: Naming the parameter at fault.
        """
        unknown = sorted(set(values) - set(PARAMETER_NAMES))
        if unknown:
            raise ConfigError(unknown[0], values[unknown[0]],
                              f'unknown parameter; expected one of {sorted(PARAMETER_NAMES)}')
        v = {spec.name: values.get(spec.name, spec.default) for spec in PARAMETERS}
        robot_description = string('robot_description', v['robot_description'])
        urdf_path = string('urdf_path', v['urdf_path'])
        if not robot_description.strip():
            robot_description = ''
            urdf_path = resolve_path(urdf_path, 'urdf', field='urdf_path')
        period_s = real('period_s', v['period_s'], 0.0, strict=True)
        period_ns = whole_nanoseconds('period_s', period_s)
        duration_s = real('duration_s', v['duration_s'], 0.0)
        centre = _real_list('crank_centre_world', v['crank_centre_world'])
        if centre is not None and len(centre) != 3:
            raise ConfigError('crank_centre_world', v['crank_centre_world'],
                              'expected (x, y, z) in m, or empty')
        return cls(
            robot_description=robot_description,
            urdf_path=urdf_path,
            initial_positions=_real_list('initial_positions', v['initial_positions']),
            period_s=period_s,
            period_ns=period_ns,
            physics_step_s=real('physics_step_s', v['physics_step_s'], 0.0, strict=True),
            lockstep=boolean('lockstep', v['lockstep']),
            lockstep_timeout_s=real('lockstep_timeout_s', v['lockstep_timeout_s'], 0.0,
                                    strict=True),
            missing_command_policy=_choice('missing_command_policy',
                                           v['missing_command_policy'],
                                           MISSING_COMMAND_POLICIES),
            watchdog_timeout_s=real('watchdog_timeout_s', v['watchdog_timeout_s'], 0.0),
            wait_for_servo=boolean('wait_for_servo', v['wait_for_servo']),
            wait_for_subscribers=integer('wait_for_subscribers', v['wait_for_subscribers'], 1),
            start_delay_s=real('start_delay_s', v['start_delay_s'], 0.0),
            computation_delay_cycles=integer('computation_delay_cycles',
                                             v['computation_delay_cycles'], 0),
            publish_velocity=boolean('publish_velocity', v['publish_velocity']),
            publish_true_state=boolean('publish_true_state', v['publish_true_state']),
            devices=yaml_text('devices', v['devices']),
            crank_enabled=boolean('crank_enabled', v['crank_enabled']),
            crank_radius_m=real('crank_radius_m', v['crank_radius_m'], 0.0, strict=True),
            crank_centre_world=centre,
            crank_initial_angle_rad=real('crank_initial_angle_rad',
                                         v['crank_initial_angle_rad']),
            crank_grip=_choice('crank_grip', v['crank_grip'], CRANK_GRIPS),
            crank_hand_link=string('crank_hand_link', v['crank_hand_link']),
            crank_options=_crank_options(v['crank_options']),
            events=yaml_text('events', v['events']),
            duration_s=duration_s,
            duration_ns=round(duration_s * NANOSECONDS_PER_SECOND),
            gravity_mps2=real('gravity_mps2', v['gravity_mps2'], 0.0),
            diagnostics_period_s=_diagnostics_period(v['diagnostics_period_s']),
            executor=_choice('executor', v['executor'], EXECUTORS),
            realtime_priority=realtime_priority(v['realtime_priority']),
            cpu_dma_latency_us=cpu_dma_latency(v['cpu_dma_latency_us']),
            cpu_affinity=cpu_affinity(v['cpu_affinity']),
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
