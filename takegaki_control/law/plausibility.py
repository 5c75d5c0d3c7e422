"""Plausibility bounds of the servo's inputs: states, targets and gains.

A finite number can still be absurd: a joint at 1e300 rad or a target 5 m
away from a 1.4 m arm overflows the law into a non-finite torque. These
bounds reject such values where they enter, naming the field and the bound:

- State positions: a joint with limits [lower, upper] is *far* outside them
  beyond one joint range, i.e. outside [lower - s, upper + s] with
  s = max(upper - lower, 0.1 rad or m). A continuous (or unlimited) joint
  has no position limit; only |q| <= ``UNLIMITED_POSITION_MAX`` (1e6 rad,
  some 160 000 turns) keeps its float resolution below 1e-9 rad.
- State velocities: |q_dot| <= ``VELOCITY_FACTOR`` (10) times the URDF's
  velocity limit, or ``UNLIMITED_VELOCITY_MAX`` (1e6) where it gives none.
- Sensor readings (the crank angle): |reading| <= ``UNLIMITED_POSITION_MAX``.
- Stamps: |t| <= ``STAMP_MAX_S`` (1e10 s; a ROS stamp's int32 seconds reach 2.1e9).
- Targets (and a ``delta``'s final value), per task component: a joint
  within its limits [lower, upper] (continuous: |y| <= 1e6 rad); a linear
  map of joints within the map of their ranges; the hand position within
  the arm's reach (|(x, y, z)| <= ``RobotModel.reach_m`` over the given
  components); r in [0, reach + |centre_xy|], cylindrical z in
  [-reach - centre_z, reach - centre_z], an orientation component in [-1, 1], phi and the
  crank within +-1e6 rad. A ``delta`` entry may not exceed the width of
  its component's range.
- Gains: every entry of W, Q1, Q2, S and of the adaptive K1, K2, K3, k and
  rates, in absolute value, at most ``GAIN_MAX`` (1e6 in the gain's task
  units; the thesis's largest is S = 6000). With errors bounded by the
  reach and the joint ranges, no gain within it can overflow a torque.
"""

import math
from operator import le as _le
from typing import Optional

import numpy as np
from numpy.typing import ArrayLike

from takegaki_control.errors import InputError
from takegaki_control.model.robot_model import RobotModel
from takegaki_control.task.cylindrical import Cylindrical
from takegaki_control.task.hand_orientation import HandOrientation
from takegaki_control.task.hand_position import HandPosition
from takegaki_control.task.joint_coordinate import JointCoordinate
from takegaki_control.task.linear_joint_map import LinearJointMap
from takegaki_control.task.task_space import TaskSpace

#: Largest |entry| of any gain or adaptation rate, in the gain's units.
GAIN_MAX = 1e6
#: A measured velocity may exceed the URDF's velocity limit by this factor.
VELOCITY_FACTOR = 10.0
#: Bound of a position (or angle, or crank reading) with no URDF limit, rad or m.
UNLIMITED_POSITION_MAX = 1e6
#: Bound of a velocity with no URDF velocity limit, rad/s or m/s.
UNLIMITED_VELOCITY_MAX = 1e6
#: Smallest margin beyond a limit, rad or m (for a joint whose range is tiny).
MARGIN_MIN = 0.1
#: Largest |stamp|, s.
STAMP_MAX_S = 1e10
_TOLERANCE = 1e-9


def _format(values):
    return '[' + ', '.join(f'{v:.6g}' for v in values) + ']'


class StateBounds:
    """Plausible joint positions, velocities and stamps for one robot model.

    Args:
        model: ``RobotModel``.

    Attributes:
        position_low, position_high: (n,) plausible position interval.
        velocity_max: (n,) largest plausible |velocity|.
    """

    def __init__(self, model: RobotModel) -> None:
        lower, upper = model.lower_limits, model.upper_limits
        limited = np.isfinite(lower) & np.isfinite(upper)
        margin = np.where(limited, np.maximum(upper - lower, MARGIN_MIN), 0.0)
        self.names = tuple(model.joint_names)
        self.position_low = np.where(limited, lower - margin, -UNLIMITED_POSITION_MAX)
        self.position_high = np.where(limited, upper + margin, UNLIMITED_POSITION_MAX)
        velocity = model.velocity_limits
        self.velocity_max = np.where(np.isfinite(velocity) & (velocity > 0.0),
                                     VELOCITY_FACTOR * velocity, UNLIMITED_VELOCITY_MAX)
        self._position_low = self.position_low.tolist()
        self._position_high = self.position_high.tolist()
        self._velocity_max = self.velocity_max.tolist()
        self._velocity_min = (-self.velocity_max).tolist()
        self._shape = self.position_low.shape

    def check_stamp(self, t_s: float) -> float:
        """Return ``t_s`` as a float; raise InputError (field ``stamp``) unless plausible."""
        try:
            t_s = float(t_s)
        except (TypeError, ValueError):
            raise InputError('stamp', t_s, 'must be a finite time in s') from None
        if not math.isfinite(t_s):
            raise InputError('stamp', t_s, 'must be a finite time in s')
        if abs(t_s) > STAMP_MAX_S:
            raise InputError('stamp', t_s, f'|stamp| must be <= {STAMP_MAX_S:g} s')
        return t_s

    def check_position(self, q: ArrayLike) -> np.ndarray:
        """Return q as a float array; raise InputError (field ``position``) unless plausible."""
        q = np.asarray(q, dtype=np.float64)
        if q.shape == self._shape:
            values = q.tolist()
            if all(map(_le, self._position_low, values)) and all(
                    map(_le, values, self._position_high)):
                return q  # the cycle's fast path (a few floats): NaN fails the comparisons
        q = _vector('position', q, len(self.names), 'joint positions')
        outside = (q < self.position_low) | (q > self.position_high)
        if outside.any():
            j = int(np.flatnonzero(outside)[0])
            raise InputError('position', q.tolist(),
                             f'{self.names[j]} = {q[j]:.6g} is far outside its limits '
                             f'(plausible [{self.position_low[j]:.6g}, '
                             f'{self.position_high[j]:.6g}]: one joint range beyond)')
        return q

    def check_velocity(self, q_dot: ArrayLike) -> np.ndarray:
        """Return q_dot as a float array; raise InputError (``velocity``) unless plausible."""
        q_dot = np.asarray(q_dot, dtype=np.float64)
        if q_dot.shape == self._shape:
            values = q_dot.tolist()
            if all(map(_le, self._velocity_min, values)) and all(
                    map(_le, values, self._velocity_max)):
                return q_dot  # the cycle's fast path: NaN fails the comparisons
        q_dot = _vector('velocity', q_dot, len(self.names), 'joint velocities')
        outside = np.abs(q_dot) > self.velocity_max
        if outside.any():
            j = int(np.flatnonzero(outside)[0])
            raise InputError('velocity', q_dot.tolist(),
                             f'{self.names[j]} = {q_dot[j]:.6g} exceeds the plausible '
                             f'{self.velocity_max[j]:.6g} ({VELOCITY_FACTOR:g} x the URDF '
                             'velocity limit)')
        return q_dot

    @staticmethod
    def check_reading(name: str, value: float) -> float:
        """Return a sensor reading as a float; raise InputError (``measured.<name>``)."""
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise InputError(f'measured.{name}', value, 'must be a finite number') from None
        if not math.isfinite(value) or abs(value) > UNLIMITED_POSITION_MAX:
            raise InputError(f'measured.{name}', value,
                             f'must be finite with |value| <= {UNLIMITED_POSITION_MAX:g}')
        return value


def _vector(field, value, size, what):
    try:
        vector = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(field, value, f'expected {size} finite {what}') from None
    if vector.shape != (size,) or not np.isfinite(vector).all():
        raise InputError(field, np.asarray(vector).tolist(), f'expected {size} finite {what}')
    return vector


class TargetBounds:
    """Reachable task values of one servo system (see the module docstring).

    Args:
        task: ``TaskSpace``.

    Attributes:
        low, high: (m,) per-component interval of a reachable target.
    """

    def __init__(self, task: TaskSpace) -> None:
        model = task.model
        reach = model.reach_m
        self.names = task.names
        low: list[float] = []
        high: list[float] = []
        self._norms: list = []
        joint_low = np.where(np.isfinite(model.lower_limits), model.lower_limits,
                             -UNLIMITED_POSITION_MAX)
        joint_high = np.where(np.isfinite(model.upper_limits), model.upper_limits,
                              UNLIMITED_POSITION_MAX)
        for coordinate in task.coordinates:
            start = len(low)
            if isinstance(coordinate, JointCoordinate):
                low.append(joint_low[coordinate.index])
                high.append(joint_high[coordinate.index])
            elif isinstance(coordinate, LinearJointMap):
                for row in coordinate.matrix:
                    low.append(float(np.minimum(row * joint_low, row * joint_high).sum()))
                    high.append(float(np.maximum(row * joint_low, row * joint_high).sum()))
            elif isinstance(coordinate, HandPosition):
                low.extend([-reach] * coordinate.dimension)
                high.extend([reach] * coordinate.dimension)
                self._norms.append((slice(start, start + coordinate.dimension), reach))
            elif isinstance(coordinate, HandOrientation):
                low.extend([-1.0] * coordinate.dimension)
                high.extend([1.0] * coordinate.dimension)
            elif isinstance(coordinate, Cylindrical):
                centre = coordinate.centre_world
                for name in coordinate.names:
                    if name == 'r':
                        low.append(0.0)
                        high.append(reach + math.hypot(centre[0], centre[1]))
                    elif name == 'z':
                        low.append(-reach - centre[2])
                        high.append(reach - centre[2])
                    else:
                        low.append(-UNLIMITED_POSITION_MAX)
                        high.append(UNLIMITED_POSITION_MAX)
            else:  # a measured angle (the crank)
                low.extend([-UNLIMITED_POSITION_MAX] * coordinate.dimension)
                high.extend([UNLIMITED_POSITION_MAX] * coordinate.dimension)
        self.low = np.array(low, dtype=float) - _TOLERANCE
        self.high = np.array(high, dtype=float) + _TOLERANCE

    def problem(self, target: np.ndarray) -> Optional[str]:
        """Why ``target`` (m,) is not reachable, or None if it is."""
        outside = (target < self.low) | (target > self.high)
        if outside.any():
            i = int(np.flatnonzero(outside)[0])
            return (f'{self.names[i]} = {target[i]:.6g} is outside what the arm can reach '
                    f'[{self.low[i]:.6g}, {self.high[i]:.6g}]')
        for rows, reach in self._norms:
            distance = float(np.linalg.norm(target[rows]))
            if distance > reach + _TOLERANCE:
                return (f'hand position {_format(target[rows])} is {distance:.6g} m from the '
                        f"base, beyond the arm's reach of {reach:.6g} m")
        return None

    def delta_problem(self, delta: np.ndarray) -> Optional[str]:
        """Why ``delta`` (m,) moves further than any component's range, or None."""
        width = self.high - self.low
        outside = np.abs(delta) > width
        if outside.any():
            i = int(np.flatnonzero(outside)[0])
            return (f'{self.names[i]}: a move of {delta[i]:.6g} exceeds the width '
                    f'{width[i]:.6g} of what the arm can reach')
        return None
