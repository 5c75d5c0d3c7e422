"""Validation helpers shared by every configuration parser: errors name the field."""

import math
import numbers

import numpy as np

from takegaki_control.errors import ConfigError, ConfigTypeError


def finite_float(field, value, minimum=None, maximum=None):
    """A finite real number within optional bounds.

    Raises:
        ConfigTypeError: Not a real number.
        ConfigError: Non-finite or out of bounds.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigTypeError(field, value, 'a real number')
    result = float(value)
    if not math.isfinite(result):
        raise ConfigError(field, value, 'must be finite')
    if minimum is not None and result < minimum:
        raise ConfigError(field, value, f'must be >= {minimum}')
    if maximum is not None and result > maximum:
        raise ConfigError(field, value, f'must be <= {maximum}')
    return result


def _check_magnitude(field, value, array, maximum):
    if maximum is not None and np.any(np.abs(array) > maximum):
        raise ConfigError(field, value, f'entries must be within +-{maximum:g} (the documented '
                          'plausibility bound, docs/servo_node.md)')


def float_vector(field, value, size=None, minimum=None, maximum=None):
    """A finite float vector, optionally of a given size, lower bound and largest |entry|.

    A scalar is broadcast to ``size`` entries when ``size`` is given.
    """
    if isinstance(value, numbers.Real) and not isinstance(value, bool) and size is not None:
        value = [value] * size
    try:
        vector = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigTypeError(field, value, 'a list of numbers') from None
    if vector.ndim != 1:
        raise ConfigError(field, value, 'expected a flat list of numbers')
    if size is not None and vector.size != size:
        raise ConfigError(field, value, f'expected {size} entries')
    if not np.all(np.isfinite(vector)):
        raise ConfigError(field, value, 'entries must be finite')
    if minimum is not None and np.any(vector < minimum):
        raise ConfigError(field, value, f'entries must be >= {minimum}')
    _check_magnitude(field, value, vector, maximum)
    return vector


def gain_matrix(field, value, size, maximum=None):
    """A symmetric positive semi-definite gain matrix from a diagonal list or full matrix.

    Args:
        field: Name in errors (``W``, ``adaptive.K2`` ...).
        value: Scalar, list of ``size`` diagonal entries, or ``size`` x ``size`` nested list.
        size: Dimension.
        maximum: Largest |entry|, or None.
    """
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigTypeError(field, value, 'a list of numbers or a matrix') from None
    if array.ndim == 0:
        array = np.full(size, float(array))
    if array.ndim == 1:
        if array.size != size:
            raise ConfigError(field, value, f'expected {size} diagonal entries')
        array = np.diag(array)
    if array.shape != (size, size):
        raise ConfigError(field, value, f'expected {size} entries or a {size}x{size} matrix')
    if not np.all(np.isfinite(array)):
        raise ConfigError(field, value, 'entries must be finite')
    _check_magnitude(field, value, array, maximum)
    if not np.allclose(array, array.T, rtol=0.0, atol=1e-12):
        raise ConfigError(field, value, 'must be symmetric')
    if np.linalg.eigvalsh(array).min() < -1e-12:
        raise ConfigError(field, value, 'must be positive semi-definite (no negative gains)')
    return array


def signed_matrix(field, value, size, maximum=None):
    """A finite ``size`` x ``size`` matrix (diagonal list accepted), sign unrestricted.

    ``maximum`` bounds |entry| (None: no bound).
    """
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigTypeError(field, value, 'a list of numbers or a matrix') from None
    if array.ndim == 0:
        array = np.full(size, float(array))
    if array.ndim == 1 and array.size == size:
        array = np.diag(array)
    if array.shape != (size, size) or not np.all(np.isfinite(array)):
        raise ConfigError(field, value,
                          f'expected {size} finite entries or a {size}x{size} matrix')
    _check_magnitude(field, value, array, maximum)
    return array


def choice(field, value, choices):
    """One of ``choices``."""
    if value not in choices:
        raise ConfigError(field, value, f'must be one of {list(choices)}')
    return value


def mapping(field, value, allowed):
    """A dict whose keys are all in ``allowed``; returns a shallow copy."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigTypeError(field, value, 'a mapping')
    unknown = sorted(set(value) - set(allowed))
    if unknown:
        raise ConfigError(f'{field}.{unknown[0]}', value[unknown[0]],
                          f'unknown key; valid keys are {sorted(allowed)}')
    return dict(value)
