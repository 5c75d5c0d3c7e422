"""The validation vocabulary shared by every configuration parser: errors name the field.

Scalars (:func:`real`, :func:`positive`, :func:`integer`, :func:`boolean`,
:func:`string`, :func:`choice`), mappings (:func:`mapping`, :func:`keys`),
arrays (:func:`float_vector`, :func:`channel_array`, :func:`real_list`),
matrices (:func:`gain_matrix`, :func:`signed_matrix`), documents
(:func:`yaml_file`, :func:`yaml_text`), :func:`whole_nanoseconds` and
:func:`wrap_angle`.
Every check raises ``ConfigTypeError`` for a wrong type and ``ConfigError``
for a wrong value, both naming the dotted field.
"""

import math
import numbers

import numpy as np

from takegaki_control.errors import ConfigError, ConfigTypeError
import yaml

TWO_PI = 2.0 * math.pi
#: Nanoseconds per second (integer sim time, e.g. the bridge's stamps t_k = k P).
NANOSECONDS_PER_SECOND = 1_000_000_000


def wrap_angle(angle_rad):
    """Wrap an angle (or an array of angles) into [-pi, pi), rad.

    Args:
        angle_rad: Angle(s), rad; a float or a numpy array.

    Returns:
        The same angle(s) modulo 2 pi in [-pi, pi), as numpy values.
    """
    return np.remainder(angle_rad + math.pi, TWO_PI) - math.pi


def real(field, value, minimum=None, *, maximum=None, strict=False):
    """A finite real number within optional bounds (bools are rejected).

    Args:
        field: Dotted field name reported in an error.
        value: The value to check.
        minimum: Lower bound, or None for none.
        maximum: Upper bound, or None for none (keyword only, as ``strict``).
        strict: True if ``value`` must exceed ``minimum`` and stay below
            ``maximum`` (not equal them).

    Returns:
        float: ``value``.

    Raises:
        ConfigTypeError: Not a real number.
        ConfigError: Non-finite or out of bounds.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigTypeError(field, value, 'a real number')
    result = float(value)
    if not math.isfinite(result):
        raise ConfigError(field, value, 'must be finite')
    if minimum is not None:
        if strict and not result > minimum:
            raise ConfigError(field, value, f'must be > {minimum}')
        if not strict and result < minimum:
            raise ConfigError(field, value, f'must be >= {minimum}')
    if maximum is not None:
        if strict and not result < maximum:
            raise ConfigError(field, value, f'must be < {maximum}')
        if not strict and result > maximum:
            raise ConfigError(field, value, f'must be <= {maximum}')
    return result


def finite_float(field, value, minimum=None, maximum=None):
    """A finite real number within optional inclusive bounds (:func:`real`)."""
    return real(field, value, minimum, maximum=maximum)


def positive(field, value, maximum=None):
    """A finite real number > 0 (and <= ``maximum`` if given)."""
    result = real(field, value, 0.0, strict=True)
    if maximum is not None and result > maximum:
        raise ConfigError(field, value, f'must be <= {maximum}')
    return result


def integer(field, value, minimum=None, maximum=None):
    """An integer within optional inclusive bounds (bools are rejected).

    Raises:
        ConfigTypeError: Not an integer.
        ConfigError: Out of bounds.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ConfigTypeError(field, value, 'an integer')
    result = int(value)
    if minimum is not None and result < minimum:
        raise ConfigError(field, value, f'expected an integer >= {minimum}')
    if maximum is not None and result > maximum:
        raise ConfigError(field, value, f'expected an integer <= {maximum}')
    return result


def boolean(field, value):
    """A bool (``true`` or ``false``; 0 and 1 are rejected)."""
    if not isinstance(value, bool):
        raise ConfigTypeError(field, value, 'true or false')
    return value


def string(field, value, non_empty=False):
    """A str value, non-empty if ``non_empty``."""
    if not isinstance(value, str) or (non_empty and not value):
        raise ConfigTypeError(field, value, 'a non-empty string' if non_empty else 'a string')
    return value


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


def _matrix_entries(field, value, size):
    """``value`` as a float array, a scalar broadcast to ``size`` diagonal entries."""
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigTypeError(field, value, 'a list of numbers or a matrix') from None
    return np.full(size, float(array)) if array.ndim == 0 else array


def gain_matrix(field, value, size, maximum=None):
    """A symmetric positive semi-definite gain matrix from a diagonal list or full matrix.

    Args:
        field: Name in errors (``W``, ``adaptive.K2`` ...).
        value: Scalar, list of ``size`` diagonal entries, or ``size`` x ``size`` nested list.
        size: Dimension.
        maximum: Largest |entry|, or None.
    """
    array = _matrix_entries(field, value, size)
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
    array = _matrix_entries(field, value, size)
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


def keys(field, value, allowed):
    """Raise ``ConfigError`` naming the first (sorted) key of mapping ``value`` not in ``allowed``.

    Args:
        field: Dotted name of the mapping; the error names ``field.key``
            (just ``key`` when ``field`` is empty: a top-level document).
        value: The mapping.
        allowed: Valid keys.

    Returns:
        ``value``, unchanged.
    """
    unknown = sorted(set(value) - set(allowed), key=str)
    if unknown:
        key = unknown[0]
        raise ConfigError(f'{field}.{key}' if field else str(key), value[key],
                          f'unknown key; valid keys are {sorted(allowed, key=str)}')
    return value


def mapping(field, value, allowed=None, required=False):
    """A dict, with keys all in ``allowed`` if given; returns a shallow copy.

    Args:
        field: Dotted field name reported in an error.
        value: The value to check; None gives ``{}`` unless ``required``.
        allowed: Valid keys, or None for any.
        required: True if None is rejected as not a mapping.
    """
    if value is None and not required:
        return {}
    if not isinstance(value, dict):
        raise ConfigTypeError(field, value, 'a mapping')
    if allowed is not None:
        keys(field, value, allowed)
    return dict(value)


def real_list(field, value):
    """A sequence of finite reals as a list of floats, entries named ``field[i]``."""
    if isinstance(value, (str, bytes, dict)) or not hasattr(value, '__len__'):
        raise ConfigTypeError(field, value, 'an array of numbers')
    return [real(f'{field}[{i}]', v) for i, v in enumerate(value)]


def channel_array(field, value, channel_count=None, minimum=None, strict=False):
    """A per-channel parameter as a fresh float64 array.

    Args:
        field: Dotted field name reported in an error.
        value: A real number (the same for every channel) or a sequence with
            one real number per channel.
        channel_count: Required number of channels, or None if not known
            yet (a scalar then gives shape (1,)).
        minimum: Lower bound of every entry, or None.
        strict: True if every entry must exceed ``minimum``.

    Returns:
        np.ndarray: Shape (channel_count,), or (1,) / (k,) when
        ``channel_count`` is None.

    Raises:
        ConfigTypeError, ConfigError: As :func:`real`, or a wrong length.
    """
    if isinstance(value, (list, tuple, np.ndarray)):
        entries = [real(f'{field}[{i}]', v, minimum, strict=strict)
                   for i, v in enumerate(value)]
        if not entries:
            raise ConfigError(field, value, 'expected a number or a non-empty list')
        if channel_count is not None and len(entries) != channel_count:
            raise ConfigError(field, value,
                              f'expected {channel_count} entries, one per joint')
        return np.array(entries, dtype=np.float64)
    scalar = real(field, value, minimum, strict=strict)
    return np.full(1 if channel_count is None else channel_count, scalar, dtype=np.float64)


def yaml_file(field, path):
    """The document of a YAML (or JSON) file.

    Raises:
        ConfigError: The file cannot be read or parsed; ``field`` names it.
    """
    try:
        with open(path, encoding='utf-8') as stream:
            return yaml.safe_load(stream)
    except OSError as error:
        raise ConfigError(field, str(path), f'cannot read it ({error})') from None
    except yaml.YAMLError as error:
        raise ConfigError(field, str(path), f'not valid YAML ({error})') from None


def yaml_text(field, text):
    """Parse a YAML-string parameter; an empty (or blank) string gives None.

    Raises:
        ConfigTypeError: Not a string.
        ConfigError: Not YAML (the parser's reason on one line).
    """
    if not string(field, text).strip():
        return None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as error:
        reason = ' '.join(str(error).split())
        raise ConfigError(field, text, f'expected YAML text ({reason})') from None


def whole_nanoseconds(field, seconds):
    """``seconds`` as integer nanoseconds; ConfigError unless it is a whole number of them."""
    nanoseconds = round(seconds * NANOSECONDS_PER_SECOND)
    if abs(seconds * NANOSECONDS_PER_SECOND - nanoseconds) > 1e-3:
        raise ConfigError(field, seconds, 'expected a whole number of nanoseconds')
    return nanoseconds
