"""Scenario files: one YAML names an arm, its servo, devices, events and pass criteria.

The schema is documented in ``docs/scenarios.md``. :meth:`Scenario.from_file`
and :meth:`Scenario.from_dict` validate everything that can be checked
without a physics engine (the servo section by ``ServoConfig``, the devices
by ``DeviceConfig``, the events by ``EventSchedule``); every error is a
``ConfigError``/``ConfigTypeError`` naming the dotted field
(``servo.gains.W``, ``arm.initial_positions``, ``compare.servo.adaptive``).
"""

import copy
from dataclasses import dataclass, field
import math
import os

import numpy as np

from takegaki_control.analysis.cup_tilt import cup_config
from takegaki_control.analysis.metrics import check_bounds, check_criterion_key
from takegaki_control.errors import ConfigError, ConfigTypeError, TakegakiError
from takegaki_control.law.servo_config import ServoConfig
from takegaki_control.model.robot_model import RobotModel
from takegaki_control.model.urdf import urdf_joint_names
from takegaki_control.resources import resolve_path
from takegaki_control.task import TaskSpace
from takegaki_control.validation import (boolean, choice, finite_float, float_vector, integer,
                                         mapping, positive, string, yaml_file)

SCENARIO_KEYS = ('name', 'description', 'arm', 'servo', 'period_s', 'physics_step_s',
                 'duration_s', 'computation_delay_cycles', 'devices', 'crank', 'events',
                 'pass_criteria', 'analysis', 'compare')
ARM_KEYS = ('urdf', 'base_link', 'tip_link', 'initial_positions', 'initial_positions_frame',
            'gravity_mps2', 'plant_urdf')
POSITION_FRAMES = ('joint', 'absolute')
CRANK_KEYS = ('enabled', 'radius_m', 'centre_world', 'initial_angle_rad', 'grip', 'hand_link',
              'max_grip_offset_m', 'max_force_n', 'arm_mass_kg', 'handle_mass_kg',
              'damping_nm_s_per_rad')
CRANK_GRIPS = ('point', 'fixed')
ANALYSIS_KEYS = ('tolerance', 'figures', 'save_series', 'cup')
# Sections a comparison run may override (deep-merged into the scenario).
COMPARE_OVERRIDES = ('arm', 'servo', 'period_s', 'physics_step_s', 'duration_s',
                     'computation_delay_cycles', 'devices', 'crank', 'events')
COMPARE_KEYS = ('label', 'description', 'pass_criteria') + COMPARE_OVERRIDES
#: Reference kinds whose runs get the X-Y trace of the hand (Fig. 6-7).
TRACE_REFERENCES = ('circle', 'crank_carrot')
DEFAULT_PERIOD_S = 1e-3
DEFAULT_PHYSICS_STEP_S = 1e-3
PARALLEL_TOLERANCE = 1e-9


def _in_servo_section(error):
    """A servo-section error with its field as a dotted path of the scenario.

    The task-space parsers name fields as the servo node's parameters do
    (``servo_system``, ``crank_radius_m``); in a scenario they live under
    ``servo.`` (``servo.system``).
    """
    field_name = str(error.field)
    if field_name.startswith('servo.'):
        return error
    if field_name.startswith('servo_system'):
        return error.prefixed('servo', field_name[len('servo_'):])
    return error.prefixed('servo.system' if field_name.startswith('crank_') else 'servo')


def deep_merge(base, override):
    """Return ``base`` with ``override`` merged in (mappings recursively; None deletes a key)."""
    merged = copy.deepcopy(base)
    for key, value in override.items():
        if value is None:
            merged.pop(key, None)
        elif isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = deep_merge(merged[key], value)
        else:
            merged[key] = copy.deepcopy(value)
    return merged


def parallel_runs(model):
    """Per joint, (index of the first joint of its run, sign of its axis along that joint's).

    A run is a maximal sequence of consecutive revolute joints whose axes are
    parallel at the zero configuration (and so in every configuration); S.I's
    joints 2-4 form one. Prismatic joints are runs of their own.
    """
    axes = model.kinematics(np.zeros(model.dof)).joint_axes_world
    runs = []
    for j in range(model.dof):
        if j and model.is_revolute[j] and model.is_revolute[j - 1]:
            first = runs[j - 1][0]
            dot = float(axes[j] @ axes[first])
            if np.linalg.norm(np.cross(axes[j], axes[first])) < PARALLEL_TOLERANCE:
                runs.append((first, 1.0 if dot > 0.0 else -1.0))
                continue
        runs.append((j, 1.0))
    return runs


def absolute_to_joint(model, absolute):
    """Joint positions q from absolute angles theta (S.I: q2 = th2, q3 = th3 - th2, ...).

    An absolute angle is the sum of the joint angles of its run of parallel
    axes up to and including that joint (see :func:`parallel_runs`), each
    counted about the run's first axis.
    """
    absolute = np.asarray(absolute, dtype=float)
    q = absolute.copy()
    for j, (first, sign) in enumerate(parallel_runs(model)):
        if first != j:
            q[j] = sign * (absolute[j] - absolute[j - 1])
    return q


def joint_to_absolute(model, q):
    """Absolute angles theta from joint positions q (inverse of :func:`absolute_to_joint`)."""
    q = np.asarray(q, dtype=float)
    absolute = q.copy()
    for j, (first, sign) in enumerate(parallel_runs(model)):
        if first != j:
            absolute[j] = absolute[j - 1] + sign * q[j]
    return absolute


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario.

    Attributes:
        name: Scenario name (output files, figures).
        description: Free text.
        urdf_path: Absolute path of the arm's URDF (the servo's model).
        model: ``RobotModel`` of the arm (base/tip as configured).
        initial_positions: Joint positions q at t = 0, rad (converted from
            absolute angles if the file gives those).
        gravity_mps2: Gravity magnitude, m/s^2, for plant and model.
        servo: ``ServoConfig``.
        component_names: Task component names of the servo system.
        period_s: Servo period, s.
        physics_step_s: Largest physics substep, s.
        duration_s: Simulated time, s.
        computation_delay_cycles: Cycles between a state and the period its
            command acts in (0: the command acts in the period right after
            the state; 1: the thesis's one-cycle computation delay).
        devices: ``sim_bridge.DeviceConfig``.
        crank: Crank keyword arguments (``sim_bridge.Crank``) or None.
        events: ``sim_bridge.EventSchedule``.
        pass_criteria: Mapping metric key -> {max, min}.
        analysis: ``{'tolerance', 'figures', 'save_series'}``, plus ``cup`` (a
            carried cup's ``analysis.cup_tilt.cup_config`` section) if given.
        compare: The validated ``compare`` section (raw overrides) or None.
        raw: The scenario as a plain mapping (what the file said, validated).
        source_path: File the scenario came from, or None.
        plant_urdf_path: Absolute path of the URDF the plant simulates: ``arm.plant_urdf``
            (the same joints, other masses: a model error the servo does not know),
            else ``urdf_path``.
    """

    name: str
    description: str
    urdf_path: str
    model: object
    initial_positions: np.ndarray
    gravity_mps2: float
    servo: ServoConfig
    component_names: tuple
    period_s: float
    physics_step_s: float
    duration_s: float
    computation_delay_cycles: int
    devices: object
    crank: dict
    events: object
    pass_criteria: dict
    analysis: dict
    compare: dict
    raw: dict = field(repr=False)
    source_path: str = None
    plant_urdf_path: str = None

    def __post_init__(self):
        """Default the plant's URDF to the servo's."""
        if self.plant_urdf_path is None:
            object.__setattr__(self, 'plant_urdf_path', self.urdf_path)

    @classmethod
    def from_file(cls, path):
        """Load and validate a scenario YAML.

        Raises:
            ConfigError: The file cannot be read or parsed (field ``scenario``),
                or any field is invalid.
        """
        return cls.from_dict(yaml_file('scenario', path),
                             base_dir=os.path.dirname(os.path.abspath(path)),
                             source_path=os.path.abspath(path))

    @classmethod
    def from_dict(cls, values, base_dir=None, source_path=None):
        """Validate a scenario mapping (see ``docs/scenarios.md``).

        Args:
            values: The scenario mapping.
            base_dir: Directory that relative URDF paths are tried against first.
            source_path: Recorded as :attr:`source_path`.
        """
        from sim_bridge.devices.device_config import DeviceConfig
        from sim_bridge.events import EventSchedule

        values = mapping('scenario', values, SCENARIO_KEYS)
        if not values:
            raise ConfigTypeError('scenario', values, 'a non-empty mapping')
        name = string('name', values.get('name'), non_empty=True)
        description = string('description', values.get('description', ''))
        arm = mapping('arm', values.get('arm'), ARM_KEYS)
        urdf_path = cls._urdf_path(arm.get('urdf'), base_dir)
        gravity = finite_float('arm.gravity_mps2', arm.get('gravity_mps2', 9.8), minimum=0.0)
        for key in ('base_link', 'tip_link'):
            if arm.get(key) is not None:
                string(f'arm.{key}', arm[key], non_empty=True)
        try:
            model = RobotModel.from_urdf(urdf_path, base_link=arm.get('base_link'),
                                         tip_link=arm.get('tip_link'),
                                         gravity_world=(0.0, 0.0, -gravity))
        except TakegakiError as error:
            raise ConfigError('arm.urdf', urdf_path, f'no usable arm model ({error})') from None
        plant_urdf_path = cls._plant_urdf(arm.get('plant_urdf'), base_dir, model)
        frame = choice('arm.initial_positions_frame',
                       arm.get('initial_positions_frame', 'joint'), POSITION_FRAMES)
        initial = float_vector('arm.initial_positions',
                               arm.get('initial_positions', [0.0] * model.dof), model.dof)
        if frame == 'absolute':
            initial = absolute_to_joint(model, initial)
        if 'servo' not in values:
            raise ConfigError('servo', None, 'every scenario needs a servo section')
        try:
            servo = ServoConfig.from_dict(values['servo'], model, prefix='servo')
        except (ConfigError, ConfigTypeError) as error:
            raise _in_servo_section(error) from None
        task = TaskSpace.from_spec(model, servo.system, servo.cylinder_centre)
        names = task.names
        period_s = positive('period_s', values.get('period_s', DEFAULT_PERIOD_S))
        physics_step_s = positive('physics_step_s', values.get(
            'physics_step_s', min(period_s, DEFAULT_PHYSICS_STEP_S)))
        if physics_step_s > period_s * (1.0 + 1e-9):
            raise ConfigError('physics_step_s', physics_step_s,
                              f'must not exceed the servo period ({period_s} s)')
        if 'duration_s' not in values:
            raise ConfigError('duration_s', None, 'every scenario needs a duration_s')
        duration_s = positive('duration_s', values['duration_s'])
        delay = integer('computation_delay_cycles', values.get('computation_delay_cycles', 0),
                        minimum=0)
        devices = DeviceConfig.from_dict(values.get('devices'), joint_count=model.dof,
                                         field='devices')
        crank = cls._crank(values.get('crank'))
        if task.needs_measurements and crank is None:
            raise ConfigError('crank', None,
                              f'servo components {list(task.needs_measurements)} read the crank '
                              'potentiometer: enable the crank')
        events = EventSchedule.from_config(values.get('events'), field='events')
        criteria = cls._criteria('pass_criteria', values.get('pass_criteria'), names)
        analysis = cls._analysis(values.get('analysis'), names)
        compare = cls._compare(values.get('compare'))
        scenario = cls(
            name=name, description=description, urdf_path=urdf_path, model=model,
            initial_positions=initial, gravity_mps2=gravity, servo=servo, component_names=names,
            period_s=period_s, physics_step_s=physics_step_s, duration_s=duration_s,
            computation_delay_cycles=int(delay), devices=devices, crank=crank,
            events=events, pass_criteria=criteria, analysis=analysis, compare=compare,
            raw=copy.deepcopy(values), source_path=source_path, plant_urdf_path=plant_urdf_path)
        if compare is not None:
            scenario.compared()  # validate the comparison run now, naming compare.*
        return scenario

    # --- sections -------------------------------------------------------------------------

    @staticmethod
    def _urdf_path(urdf, base_dir, field_name='arm.urdf'):
        urdf = string(field_name, urdf, non_empty=True)
        if base_dir is not None and not os.path.isabs(urdf):
            candidate = os.path.join(base_dir, urdf)
            if os.path.isfile(candidate):
                return os.path.abspath(candidate)
        return resolve_path(urdf, 'urdf', field=field_name)

    @classmethod
    def _plant_urdf(cls, urdf, base_dir, model):
        """The plant's URDF path (None if not given); it must hold the model's joints."""
        if urdf is None:
            return None
        path = cls._urdf_path(urdf, base_dir, field_name='arm.plant_urdf')
        try:
            names = urdf_joint_names(path)
        except TakegakiError as error:
            raise ConfigError('arm.plant_urdf', path, f'no usable arm ({error})') from None
        if sorted(names) != sorted(model.joint_names):
            raise ConfigError('arm.plant_urdf', path,
                              f'its movable joints {list(names)} are not those of arm.urdf '
                              f'{list(model.joint_names)}')
        return path

    @staticmethod
    def _crank(values):
        if values is None:
            return None
        values = mapping('crank', values, CRANK_KEYS)
        if not boolean('crank.enabled', values.pop('enabled', True)):
            return None
        for key in ('radius_m', 'max_force_n', 'arm_mass_kg', 'handle_mass_kg'):
            if key in values:
                values[key] = positive(f'crank.{key}', values[key])
        for key in ('max_grip_offset_m', 'damping_nm_s_per_rad'):
            if key in values:
                values[key] = finite_float(f'crank.{key}', values[key], minimum=0.0)
        if values.get('centre_world') is not None:
            values['centre_world'] = float_vector('crank.centre_world', values['centre_world'],
                                                  3).tolist()
        if values.get('initial_angle_rad') is not None:
            values['initial_angle_rad'] = finite_float('crank.initial_angle_rad',
                                                       values['initial_angle_rad'])
        if 'grip' in values:
            choice('crank.grip', values['grip'], CRANK_GRIPS)
        if 'hand_link' in values:
            string('crank.hand_link', values['hand_link'], non_empty=True)
        return values

    @staticmethod
    def _criteria(field_name, values, names):
        values = {} if values is None else values
        if not isinstance(values, dict):
            raise ConfigTypeError(field_name, values, 'a mapping metric -> {max|min: value}')
        criteria = {}
        for key, bounds in values.items():
            check_criterion_key(f'{field_name}.{key}', key, names)
            criteria[key] = check_bounds(f'{field_name}.{key}', bounds)
        return criteria

    @staticmethod
    def _analysis(values, names):
        values = mapping('analysis', values, ANALYSIS_KEYS)
        tolerance = values.get('tolerance', 1e-3)
        if isinstance(tolerance, dict):
            for name, value in tolerance.items():
                if name not in names:
                    raise ConfigError(f'analysis.tolerance.{name}', value,
                                      f'unknown component; expected one of {list(names)}')
                finite_float(f'analysis.tolerance.{name}', value, minimum=0.0)
            tolerance = {name: float(value) for name, value in tolerance.items()}
        else:
            tolerance = finite_float('analysis.tolerance', tolerance, minimum=0.0)
        analysis = {
            'tolerance': tolerance,
            'figures': boolean('analysis.figures', values.get('figures', True)),
            'save_series': boolean('analysis.save_series', values.get('save_series', True))}
        if values.get('cup') is not None:
            analysis['cup'] = cup_config('analysis.cup', values['cup'])
        return analysis

    @staticmethod
    def _compare(values):
        if values is None:
            return None
        values = mapping('compare', values, COMPARE_KEYS)
        if 'label' in values:
            string('compare.label', values['label'], non_empty=True)
        for key in ('arm', 'servo', 'devices', 'crank'):
            mapping(f'compare.{key}', values.get(key))
        return values

    # --- derived scenarios ----------------------------------------------------------------

    def variant(self, overrides, name=None):
        """Return this scenario with ``overrides`` deep-merged in (None deletes a key)."""
        if not isinstance(overrides, dict):
            raise ConfigTypeError('overrides', overrides, 'a mapping')
        values = deep_merge(self.raw, overrides)
        if name is not None:
            values['name'] = name
        base_dir = None if self.source_path is None else os.path.dirname(self.source_path)
        return Scenario.from_dict(values, base_dir=base_dir, source_path=self.source_path)

    def compared(self):
        """The comparison run of the ``compare`` section as a Scenario, or None.

        It is this scenario with the section's overrides merged in, named
        ``<name>.<label>`` (label default ``compare``), with the section's own
        pass criteria (none by default) and no further comparison.

        Raises:
            ConfigError: The merged scenario is invalid; fields are prefixed ``compare.``.
        """
        if self.compare is None:
            return None
        overrides = {key: value for key, value in self.compare.items()
                     if key in COMPARE_OVERRIDES}
        values = deep_merge(self.raw, overrides)
        values.pop('compare', None)
        values['name'] = f'{self.name}.{self.compare.get("label", "compare")}'
        values['pass_criteria'] = self.compare.get('pass_criteria') or {}
        for key in values['pass_criteria']:
            if str(key).split('.', 1)[0] in ('compare', 'ratio'):
                raise ConfigError(f'compare.pass_criteria.{key}', key,
                                  'the comparison run has no comparison of its own; put '
                                  'compare./ratio. criteria in the top-level pass_criteria')
        if 'description' in self.compare:
            values['description'] = self.compare['description']
        base_dir = None if self.source_path is None else os.path.dirname(self.source_path)
        try:
            return Scenario.from_dict(values, base_dir=base_dir, source_path=self.source_path)
        except (ConfigError, ConfigTypeError) as error:
            raise error.prefixed('compare') from None

    @property
    def draws_hand_trace(self):
        """bool: The run turns a crank or a circle, so its hand's X-Y trace is drawn."""
        return self.crank is not None or self.servo.reference.kind in TRACE_REFERENCES

    @property
    def compare_label(self):
        """str: Label of the comparison run ('compare' unless given), or None."""
        return None if self.compare is None else self.compare.get('label', 'compare')

    @property
    def cycles(self):
        """int: Number of servo cycles in the run (duration / period, rounded)."""
        return max(1, int(math.floor(self.duration_s / self.period_s + 0.5)))
