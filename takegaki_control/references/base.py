"""Common shape of every task-space reference ȳ(t) (SPEC §2.4).

A reference maps servo time to a sample (ȳ, ẏ̄, ÿ̄) in task coordinates.
Construction validates every parameter (``ConfigError``/``ConfigTypeError``
naming ``reference.<field>``); :meth:`Reference.sample` only checks what
arrives at run time and raises ``InputError``.

Convention shared by every kind: for ``t_s < start_time_s`` the reference
holds ``start`` with zero velocity and acceleration.
"""

from abc import ABC, abstractmethod
from dataclasses import dataclass
import math
import numbers
from typing import Optional

import numpy as np
from numpy.typing import ArrayLike

from takegaki_control.errors import ConfigError, ConfigTypeError, InputError
from takegaki_control.validation import finite_float


@dataclass(frozen=True, eq=False)
class ReferenceSample:
    """One reference sample in task coordinates.

    Attributes:
        position: ȳ, shape (m,), task units.
        velocity: ẏ̄, shape (m,), task units per second.
        acceleration: ÿ̄, shape (m,), task units per second squared.
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


def as_task_vector(field: str, value: ArrayLike, size: Optional[int] = None,
                   error: type = ConfigError) -> np.ndarray:
    """Convert ``value`` to a fresh finite float64 vector.

    Args:
        field: Name reported in the error (e.g. ``reference.start``).
        value: Sequence of numbers.
        size: Required length, or None for any length ≥ 1.
        error: Error class raised for a wrong shape or a non-finite entry
            (``ConfigError`` at configuration time, ``InputError`` at run time).

    Returns:
        np.ndarray: Float64 array of shape (size,), owned by the caller.

    Raises:
        ConfigTypeError: ``value`` is not numeric (configuration time).
        ConfigError, InputError: Wrong shape or non-finite entry.
    """
    try:
        vector = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        if error is ConfigError:
            raise ConfigTypeError(field, value, 'a sequence of floats') from None
        raise error(field, value, 'expected a sequence of floats') from None
    if vector.ndim != 1 or vector.size == 0:
        raise error(field, value, 'expected a non-empty 1-D sequence of floats')
    if size is not None and vector.size != size:
        raise error(field, value, f'expected {size} entries, one per task component')
    if not np.all(np.isfinite(vector)):
        raise error(field, value, 'expected finite entries')
    return vector


def as_finite_float(field: str, value: float) -> float:
    """Return ``value`` as a finite float or raise a configuration error."""
    return finite_float(field, value)


def as_positive_float(field: str, value: float) -> float:
    """Return ``value`` as a finite float > 0 or raise a configuration error."""
    result = as_finite_float(field, value)
    if result <= 0.0:
        raise ConfigError(field, value, 'expected a finite number > 0')
    return result


def as_positive_int(field: str, value: int) -> int:
    """Return ``value`` as an int > 0 or raise a configuration error."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ConfigTypeError(field, value, 'an integer')
    result = int(value)
    if result <= 0:
        raise ConfigError(field, value, 'expected an integer > 0')
    return result


def as_component_index(field: str, value: int, size: int) -> int:
    """Return ``value`` as an index into a task vector of length ``size``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ConfigTypeError(field, value, 'an integer')
    result = int(value)
    if not 0 <= result < size:
        raise ConfigError(field, value, f'expected an index in [0, {size - 1}]')
    return result


def check_time(t_s: float) -> float:
    """Return ``t_s`` as a float, raising ``InputError`` if it is not finite."""
    try:
        result = float(t_s)
    except (TypeError, ValueError):
        raise InputError('t_s', t_s, 'expected a finite time in seconds') from None
    if not math.isfinite(result):
        raise InputError('t_s', t_s, 'expected a finite time in seconds')
    return result


class Reference(ABC):
    """A reference trajectory ȳ(t) from ``start`` toward ``target``.

    Args:
        start: ȳ at ``start_time_s``, shape (m,), task units.
        target: Final value, shape (m,), task units.
        start_time_s: Servo time at which the reference starts, s.

    Raises:
        ConfigError, ConfigTypeError: A parameter is invalid; ``field`` names it.
    """

    def __init__(self, start: ArrayLike, target: ArrayLike, start_time_s: float = 0.0) -> None:
        self._start = as_task_vector('reference.start', start)
        self._target = as_task_vector('reference.target', target, size=self._start.size)
        self._start_time_s = as_finite_float('reference.start_time_s', start_time_s)
        self._delta = self._target - self._start

    @property
    def size(self) -> int:
        """int: Number m of task components."""
        return self._start.size

    @property
    def start(self) -> np.ndarray:
        """np.ndarray: ȳ at ``start_time_s`` (a copy), shape (m,)."""
        return self._start.copy()

    @property
    def target(self) -> np.ndarray:
        """np.ndarray: Final value of ȳ (a copy), shape (m,)."""
        return self._target.copy()

    @property
    def start_time_s(self) -> float:
        """float: Servo time at which the reference starts, s."""
        return self._start_time_s

    @property
    @abstractmethod
    def duration_s(self) -> float:
        """float: Time after ``start_time_s`` at which ``target`` is reached, s.

        ``math.inf`` where it is not known in advance.
        """

    @abstractmethod
    def sample(self, t_s: float, measured: Optional[ArrayLike] = None) -> ReferenceSample:
        """Evaluate the reference at servo time ``t_s``.

        Args:
            t_s: Servo time, s.
            measured: Current task value y, shape (m,); only kinds that
                follow the measurement need it.

        Returns:
            ReferenceSample: Fresh arrays the caller may keep.
        """

    @abstractmethod
    def _with_start(self, start, target, start_time_s):
        """Return a reference of the same kind and parameters."""

    def restarted(self, t_s: float, new_target: ArrayLike,
                  measured: Optional[ArrayLike] = None) -> 'Reference':
        """Start a new reference of this kind from the current ȳ.

        A new target mid-run starts a new reference from the current ȳ
        (SPEC §3.3, ``/servo/target``), so ȳ is continuous at ``t_s``; ẏ̄ and
        ÿ̄ restart as the kind defines them at its start.

        Args:
            t_s: Servo time of the restart, s; the new ``start_time_s``.
            new_target: New final value, shape (m,).
            measured: Current task value y, where the kind needs it.

        Returns:
            Reference: Same kind and parameters, from ȳ(t_s) to ``new_target``.

        Raises:
            InputError: ``new_target`` (field ``target``), ``t_s`` or
                ``measured`` is rejected.
        """
        t_s = check_time(t_s)
        new_target = as_task_vector('target', new_target, size=self.size, error=InputError)
        position = self._restart_position(t_s, measured)
        return self._with_start(position, new_target, t_s)

    def _restart_position(self, t_s, measured):
        """Return ȳ at ``t_s`` without changing any state of this reference."""
        return self.sample(t_s, measured).position

    def _held(self, position):
        """Return a sample holding ``position`` (copied) at rest."""
        return ReferenceSample(position.copy(), np.zeros(self.size), np.zeros(self.size))

    def __repr__(self) -> str:
        """Return a short description with the kind, start, target and timing."""
        return (f'{type(self).__name__}(start={self._start.tolist()}, '
                f'target={self._target.tolist()}, start_time_s={self._start_time_s}, '
                f'duration_s={self.duration_s})')


class TimedReference(Reference):
    """A reference that moves during [start_time_s, start_time_s + duration_s).

    It holds ``start`` before and ``target`` from the end on; subclasses give
    the motion in between.
    """

    def sample(self, t_s: float, measured: Optional[ArrayLike] = None) -> ReferenceSample:
        """Return (ȳ, ẏ̄, ÿ̄) at ``t_s``; ``measured`` is not used."""
        elapsed_s = check_time(t_s) - self._start_time_s
        if elapsed_s < 0.0:
            return self._held(self._start)
        if elapsed_s >= self.duration_s:
            return self._held(self._target)
        return self._moving(elapsed_s)

    @abstractmethod
    def _moving(self, elapsed_s):
        """Return the sample at 0 ≤ ``elapsed_s`` < duration_s after the start."""


class RestToRestReference(TimedReference):
    """A timed reference set by its duration T alone: from ``start`` to ``target`` in T.

    Args:
        start: ȳ at ``start_time_s``, shape (m,).
        target: Final value, shape (m,).
        duration_s: T, s.
        start_time_s: Servo time at which the motion starts, s.
    """

    def __init__(self, start: ArrayLike, target: ArrayLike, duration_s: float,
                 start_time_s: float = 0.0) -> None:
        super().__init__(start, target, start_time_s)
        self._duration_s = as_positive_float('reference.duration_s', duration_s)

    @property
    def duration_s(self) -> float:
        """float: T, s."""
        return self._duration_s

    def _with_start(self, start, target, start_time_s):
        return type(self)(start, target, self._duration_s, start_time_s)
