"""Build a reference from its configuration (kind name and parameters)."""

from typing import Any

from numpy.typing import ArrayLike
from takegaki_control.errors import ConfigError, ConfigTypeError
from takegaki_control.references.base import Reference
from takegaki_control.references.circle import CircleReference
from takegaki_control.references.crank_carrot import CrankCarrotReference
from takegaki_control.references.cubic import CubicReference
from takegaki_control.references.linear import LinearReference
from takegaki_control.references.ramp import RampReference
from takegaki_control.references.step import StepReference

_REQUIRED = object()

# kind -> (class, {parameter: default or _REQUIRED}) in constructor order.
_KINDS = {
    'step': (StepReference, {}),
    'ramp': (RampReference, {
        'steps_n': _REQUIRED, 'cycles_per_step': _REQUIRED, 'period_s': _REQUIRED}),
    'linear': (LinearReference, {'duration_s': _REQUIRED}),
    'cubic': (CubicReference, {'duration_s': _REQUIRED}),
    'circle': (CircleReference, {
        'angle_index': _REQUIRED, 'period_s': 10.0, 'turns': 1.0, 'direction': 1,
        'ramp_s': 0.0}),
    'crank_carrot': (CrankCarrotReference, {'angle_index': _REQUIRED, 'lead_rad': _REQUIRED}),
}

REFERENCE_KINDS = tuple(_KINDS)
"""tuple[str, ...]: Valid values of ``reference.kind``."""


def reference_parameters(kind: str) -> dict[str, Any]:
    """Return the parameter names and defaults of ``kind``.

    Args:
        kind: One of :data:`REFERENCE_KINDS`.

    Returns:
        dict: parameter name -> default, or None where the parameter is required.

    Raises:
        ConfigError: ``kind`` is unknown (field ``reference.kind``).
    """
    _check_kind(kind)
    return {name: (None if default is _REQUIRED else default)
            for name, default in _KINDS[kind][1].items()}


def make_reference(kind: str, start: ArrayLike, target: ArrayLike, start_time_s: float = 0.0,
                   **params: Any) -> Reference:
    """Build and validate a reference.

    Args:
        kind: One of :data:`REFERENCE_KINDS`.
        start: ȳ at ``start_time_s``, shape (m,).
        target: Final value, shape (m,).
        start_time_s: Servo time at which the reference starts, s.
        **params: Kind-specific parameters (see :func:`reference_parameters`).

    Returns:
        Reference: The validated reference.

    Raises:
        ConfigError, ConfigTypeError: An invalid, missing or unknown value;
            ``field`` is ``reference.<name>``.
    """
    _check_kind(kind)
    cls, defaults = _KINDS[kind]
    for name in params:
        if name not in defaults:
            valid = ', '.join(defaults) or 'none'
            raise ConfigError(f'reference.{name}', params[name],
                              f'unknown parameter for kind {kind!r}; valid: {valid}')
    arguments = {}
    for name, default in defaults.items():
        value = params.get(name, default)
        if value is _REQUIRED:
            raise ConfigError(f'reference.{name}', None, f'required for kind {kind!r}')
        arguments[name] = value
    return cls(start, target, start_time_s=start_time_s, **arguments)


def _check_kind(kind):
    if not isinstance(kind, str):
        raise ConfigTypeError('reference.kind', kind, 'a string')
    if kind not in _KINDS:
        raise ConfigError('reference.kind', kind,
                          f'expected one of {", ".join(REFERENCE_KINDS)}')
