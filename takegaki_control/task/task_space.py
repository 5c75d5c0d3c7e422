"""A servo system: an ordered list of task coordinates, stacked into y and J."""

from typing import Mapping, Optional, Sequence, Union

import numpy as np
from numpy.typing import ArrayLike

from takegaki_control.errors import ConfigError, ConfigTypeError
from takegaki_control.model.chain_kernel import (gather_task, pack_servo, PYTHON, servo_pass,
                                                 servo_pass_size)
from takegaki_control.model.kinematics import Kinematics
from takegaki_control.model.robot_model import RobotModel
from takegaki_control.task.cylindrical import COMPONENTS as CYLINDRICAL_COMPONENTS
from takegaki_control.task.cylindrical import Cylindrical
from takegaki_control.task.hand_orientation import COMPONENT_PATTERN, HandOrientation
from takegaki_control.task.hand_position import AXES, HandPosition
from takegaki_control.task.joint_coordinate import JointCoordinate
from takegaki_control.task.linear_joint_map import LinearJointMap
from takegaki_control.task.measured_crank_angle import MeasuredCrankAngle
from takegaki_control.task.task_coordinate import TaskCoordinate

PRESETS = ('joint', 'cartesian', 'cylindrical')
ORIENTATION_PRESET = ('e2x', 'e2y', 'e3x')


def preset_components(model: RobotModel, preset: str) -> list[str]:
    """Component names of a named servo system for ``model``.

    ``joint``: every joint. ``cartesian``: x, y, z, plus the thesis's
    orientation components (e2x, e2y, e3x) on arms with 6 or more joints.
    ``cylindrical``: r, phi, z, plus the same orientation components.
    """
    if preset == 'joint':
        return list(model.joint_names)
    orientation = list(ORIENTATION_PRESET) if model.dof >= 6 else []
    if preset == 'cartesian':
        return ['x', 'y', 'z'] + orientation
    if preset == 'cylindrical':
        return ['r', 'phi', 'z'] + orientation
    raise ConfigError('servo_system', preset, f'named servo systems are {PRESETS}')


def _component(model, spec, cylinder_centre):
    if isinstance(spec, dict):
        spec = dict(spec)
        name = spec.pop('name', None)
        kind = spec.pop('type', 'linear' if 'weights' in spec else None)
        if not isinstance(name, str):
            raise ConfigError('servo_system[].name', name, 'every component needs a name')
        if kind == 'linear':
            weights = spec.pop('weights', {})
            if spec:
                key = sorted(spec)[0]
                raise ConfigError(f'servo_system.{name}.{key}', spec[key],
                                  'unknown key; a linear component takes name and weights')
            return LinearJointMap.from_weights(model, name, weights)
        if kind == 'measured_crank':
            unknown = sorted(set(spec) - {'radius_m', 'zero_angle_rad'})
            if unknown:
                raise ConfigError(f'servo_system.{name}.{unknown[0]}', spec[unknown[0]],
                                  'measured_crank takes radius_m and zero_angle_rad')
            for key, value in spec.items():
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ConfigError(f'servo_system.{name}.{key}', value, 'expected a number')
            return MeasuredCrankAngle(model, name, **spec)
        raise ConfigError(f'servo_system.{name}.type', kind,
                          "component types are 'linear' and 'measured_crank'")
    if not isinstance(spec, str):
        raise ConfigTypeError('servo_system[]', spec, 'a component name or mapping')
    if spec in model.joint_names:
        return JointCoordinate(model, spec)
    if spec in AXES:
        return HandPosition(model, spec)
    if COMPONENT_PATTERN.match(spec):
        return HandOrientation(model, [spec])
    if spec in CYLINDRICAL_COMPONENTS:
        return Cylindrical(model, [spec], cylinder_centre)
    if spec == 'crank':
        return MeasuredCrankAngle(model, spec)
    raise ConfigError('servo_system', spec,
                      f'unknown component; use a joint name {list(model.joint_names)}, '
                      'x|y|z, e1x..e3z, r|phi (cylindrical), crank, or a mapping')


def _merged(coordinates):
    # Adjacent components of one kind (hand position, orientation, cylindrical)
    # share one evaluation.
    merged = []
    for coordinate in coordinates:
        previous = merged[-1] if merged else None
        if type(coordinate) is type(previous) and isinstance(coordinate, HandPosition):
            merged[-1] = HandPosition(coordinate.model, ''.join(previous.names + coordinate.names))
        elif type(coordinate) is type(previous) and isinstance(coordinate, HandOrientation):
            merged[-1] = HandOrientation(coordinate.model, previous.names + coordinate.names)
        elif (type(coordinate) is type(previous) and isinstance(coordinate, Cylindrical)
              and np.array_equal(coordinate.centre_world, previous.centre_world)):
            merged[-1] = Cylindrical(coordinate.model, previous.names + coordinate.names,
                                     coordinate.centre_world)
        else:
            merged.append(coordinate)
    return merged


class TaskSpace:
    """The task coordinates of one servo system, evaluated together.

    Args:
        model: The robot model.
        coordinates: ``TaskCoordinate`` objects in component order.

    Attributes:
        names: All component names in order.
        periodic: (m,) bool, components that are angles modulo 2 pi.
    """

    def __init__(self, model: RobotModel, coordinates: Sequence[TaskCoordinate]) -> None:
        """Stack the coordinates; component names must be unique."""
        self.model = model
        self.coordinates = tuple(coordinates)
        if not self.coordinates:
            raise ConfigError('servo_system', [], 'needs at least one component')
        for coordinate in self.coordinates:
            if not isinstance(coordinate, TaskCoordinate):
                raise ConfigTypeError('servo_system[]', coordinate, 'a TaskCoordinate')
        self.names = tuple(name for c in self.coordinates for name in c.names)
        self.periodic = np.array([flag for c in self.coordinates for flag in c.periodic])
        duplicates = sorted({n for n in self.names if self.names.count(n) > 1})
        if duplicates:
            raise ConfigError('servo_system', duplicates, 'component names must be unique')
        linear_rows: list = []
        plan: list = []
        self._python = []
        for coordinate in self.coordinates:
            rows = slice(len(plan), len(plan) + coordinate.dimension)
            coordinate_plan = coordinate._plan(linear_rows)
            if any(kind == PYTHON for kind, _, _ in coordinate_plan):
                self._python.append((coordinate, rows))
            plan.extend(coordinate_plan)
        self._plan = np.array(plan, dtype=np.int64)
        self._linear = np.array(linear_rows or [np.zeros(model.dof)], dtype=np.float64)
        # Where servo_pass puts y and J after the forward-pass buffer.
        start = model._layout_size
        m = len(plan)
        self._value_slice = slice(start, start + m)
        self._jacobian_slice = slice(start + m, start + m + m * model.dof)
        self._jacobian_shape = (m, model.dof)
        self._pass_size = servo_pass_size(model.dof, m)
        self._constants = pack_servo(model._chain, model._extra, self._plan, self._linear)

    @classmethod
    def from_spec(cls, model: RobotModel, spec: Union[str, Sequence],
                  cylinder_centre: ArrayLike = (0.0, 0.0, 0.0)) -> 'TaskSpace':
        """Build from a preset name or a list of component names/mappings.

        Args:
            model: The robot model.
            spec: ``'joint'``, ``'cartesian'``, ``'cylindrical'``, or a list of
                components: joint names, ``x``/``y``/``z``, ``e1x``..``e3z``,
                ``r``/``phi`` (about ``cylinder_centre``; the cylindrical z is
                the hand ``z``, same rows), ``crank`` (measured), or mappings
                ``{name, weights: {joint: w}}`` (linear) and
                ``{name, type: measured_crank, radius_m, zero_angle_rad}``.
            cylinder_centre: Axis point of cylindrical components, m.
        """
        if isinstance(spec, str):
            spec = preset_components(model, spec)
        if not isinstance(spec, (list, tuple)):
            raise ConfigTypeError('servo_system', spec, 'a preset name or a list')
        return cls(model, _merged([_component(model, item, cylinder_centre) for item in spec]))

    @property
    def dimension(self) -> int:
        """Number of task components m."""
        return len(self.names)

    @property
    def needs_measurements(self) -> tuple[str, ...]:
        """Names of sensor readings the coordinates need (e.g. ``('crank',)``)."""
        return tuple(c.names[0] for c in self.coordinates if isinstance(c, MeasuredCrankAngle))

    def evaluate(self, q: Union[ArrayLike, Kinematics],
                 measured: Optional[Mapping[str, float]] = None) -> tuple[np.ndarray, np.ndarray]:
        """Task value and Jacobian at ``q`` (positions or a ``Kinematics``).

        Returns:
            tuple: y (m,), J (m x dof).
        """
        kinematics = self.coordinates[0]._kinematics(q)
        m, n = self.dimension, self.model.dof
        stacked = gather_task(kinematics._buffer, kinematics.q, self._plan, self._linear)
        value, jacobian = stacked[:m], stacked[m:].reshape(m, n)
        for coordinate, rows in self._python:
            value[rows], jacobian[rows] = coordinate._evaluate(kinematics, measured)
        return value, jacobian

    def evaluate_at(self, q: np.ndarray, measured: Optional[Mapping[str, float]] = None
                    ) -> tuple[Kinematics, np.ndarray, np.ndarray]:
        """Forward pass, task value and Jacobian at ``q`` in one compiled call (servo cycle).

        Args:
            q: (dof,) float64 joint positions, rad or m, already checked (``StateBounds``).
            measured: Sensor readings a coordinate needs.

        Returns:
            tuple: the ``Kinematics`` at ``q`` (gravity, hand pose), y (m,), J (m x dof).
        """
        if not q.flags.c_contiguous:  # the compiled kernel's one layout (no recompiling)
            q = np.ascontiguousarray(q)
        buffer = np.empty(self._pass_size)
        servo_pass(q, self._constants, buffer)
        kinematics = Kinematics(self.model, q, buffer)
        value = buffer[self._value_slice]
        jacobian = buffer[self._jacobian_slice].reshape(self._jacobian_shape)
        for coordinate, rows in self._python:
            value[rows], jacobian[rows] = coordinate._evaluate(kinematics, measured)
        return kinematics, value, jacobian

    def value(self, q: Union[ArrayLike, Kinematics],
              measured: Optional[Mapping[str, float]] = None) -> np.ndarray:
        """Task value y (m,) at ``q``."""
        return self.evaluate(q, measured)[0]

    def jacobian(self, q: Union[ArrayLike, Kinematics],
                 measured: Optional[Mapping[str, float]] = None) -> np.ndarray:
        """Task Jacobian (m x dof) at ``q``."""
        return self.evaluate(q, measured)[1]
