"""A node's parameters as data: a :class:`ParameterTable` of :class:`ParameterSpec` entries.

ROS-free: the servo and the recorder (and the bridge) declare their
parameters from a table (:func:`takegaki_control.ros.node_runtime.declare_table`),
and the same table checks a value (type and bounds, with
:mod:`takegaki_control.validation`'s vocabulary), gives the descriptor fields
and the documentation table. Every error is a ``ConfigError`` whose
``field`` is the parameter's name.
"""

from dataclasses import dataclass
import math
import numbers

from takegaki_control.errors import ConfigError, ConfigTypeError
from takegaki_control.validation import boolean, finite_float, integer, string

#: Parameter types, named as rcl_interfaces/ParameterType names them (lower case).
TYPES = ('bool', 'integer', 'double', 'string', 'integer_array', 'double_array',
         'string_array')
#: The array types whose entries are numbers (bounds apply to each entry).
NUMBER_ARRAYS = ('integer_array', 'double_array')

_INF = math.inf


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter of a node.

    Attributes:
        name: Parameter name.
        value_type: One of :data:`TYPES`.
        default: Default value (an empty list for "not given" arrays).
        units: Units, or ``''`` for none.
        description: What it does; the node's ParameterDescriptor.description.
        minimum, maximum: Bounds of an ``integer`` or ``double`` (FloatingPointRange for
            a double) or of each entry of a number array; None for none.
        apply: How a run-time change applies (the servo's ``APPLY_KINDS``);
            ``startup`` makes the parameter read-only.
        section: Where it lands in a ServoConfig section (key path), or None.
        constraints: Extra constraint text (ParameterDescriptor.additional_constraints).
        above_minimum: The value must be strictly greater than ``minimum`` (a period > 0 s).
    """

    name: str
    value_type: str
    default: object
    units: str
    description: str
    minimum: float = None
    maximum: float = None
    apply: str = 'rebuild'
    section: tuple = None
    constraints: str = ''
    above_minimum: bool = False

    @property
    def read_only(self):
        """bool: Whether the parameter can only be set at start-up."""
        return self.apply == 'startup'


class ParameterTable:
    """The parameters of one node, in declaration order.

    Args:
        specs: The :class:`ParameterSpec` entries.
        owner: What the parameters belong to, for the unknown-parameter reason
            (``servo node``).
    """

    def __init__(self, specs, owner):
        self.specs = tuple(specs)
        self.owner = owner
        self.by_name = {spec.name: spec for spec in self.specs}

    def __iter__(self):
        """Iterate over the specs in declaration order."""
        return iter(self.specs)

    def __len__(self):
        """Return the number of parameters."""
        return len(self.specs)

    def __contains__(self, name):
        """Whether ``name`` is a parameter of the table."""
        return name in self.by_name

    def get(self, name):
        """The spec of ``name``, or None."""
        return self.by_name.get(name)

    def defaults(self):
        """Return a fresh dict of every parameter's default value."""
        return {spec.name: (list(spec.default) if isinstance(spec.default, list)
                            else spec.default) for spec in self.specs}

    def check(self, name, value):
        """Check one value against its entry (type and bounds) and normalise it.

        Integers are accepted for doubles (``30`` for ``30.0``).

        Returns:
            The value as the declared type (a list of ints or floats for number arrays).

        Raises:
            ConfigError: Unknown parameter, non-finite or out of bounds.
            ConfigTypeError: Wrong type.
        """
        spec = self.by_name.get(name)
        if spec is None:
            raise ConfigError(name, value, f'unknown parameter of the {self.owner}')
        kind = spec.value_type
        if kind == 'bool':
            return boolean(name, value)
        if kind == 'string':
            return string(name, value)
        if kind in ('integer', 'double'):
            number = integer if kind == 'integer' else finite_float
            result = number(name, value, spec.minimum, spec.maximum)
            _check_above(spec, result, value)
            return result
        if isinstance(value, (str, bytes, dict)) or not hasattr(value, '__len__'):
            raise ConfigTypeError(name, value, f'a list of {_ENTRY_TYPE[kind]}')
        if kind == 'string_array':
            if not all(isinstance(entry, str) for entry in value):
                raise ConfigTypeError(name, list(value), 'a list of strings')
            return list(value)
        entry_type = numbers.Integral if kind == 'integer_array' else numbers.Real
        result = []
        for entry in value:
            if isinstance(entry, bool) or not isinstance(entry, entry_type):
                raise ConfigTypeError(name, list(value), f'a list of {_ENTRY_TYPE[kind]}')
            if kind == 'integer_array':
                _check_bounds(spec, int(entry), list(value))
                result.append(int(entry))
                continue
            entry = float(entry)
            if not math.isfinite(entry):
                raise ConfigError(name, list(value), 'entries must be finite')
            _check_bounds(spec, entry, list(value))
            result.append(entry)
        return result

    def coerce(self, name, value):
        """:meth:`check`, taking a number for a string and integers or empty lists for doubles.

        For what ROS hands over typed differently from the declaration:
        ``integral_start: 1.6`` in a params file or ``[30, 30]`` (integers) from
        ``ros2 param set``; an empty list of any type is an empty number array,
        and one integer an integer array of it (``cpu_affinity: 1``).
        """
        spec = self.by_name.get(name)
        if (spec is not None and spec.value_type == 'string'
                and isinstance(value, numbers.Real) and not isinstance(value, bool)):
            value = repr(value)
        return self.check(name, value)

    def convert(self, name, value):
        """``value`` in ``name``'s declared type where ROS typed it otherwise; not checked.

        A number for a string (``integral_start: 1.6``), an integer for a double,
        integers or an empty list of any type for a double array, one integer or
        an empty list of any type for an integer array (as ros2_control reads
        ``cpu_affinity``); anything else (and an unknown name) is returned as it
        is, for the check to refuse.
        """
        spec = self.by_name.get(name)
        if spec is None or isinstance(value, bool):
            return value
        kind = spec.value_type
        if kind == 'string' and isinstance(value, numbers.Real):
            return repr(value)
        if kind == 'double' and isinstance(value, numbers.Integral):
            return float(value)
        if (kind == 'double_array' and hasattr(value, '__len__')
                and not isinstance(value, (str, bytes, dict))
                and all(isinstance(entry, numbers.Real) and not isinstance(entry, bool)
                        for entry in value)):
            return [float(entry) for entry in value]
        if kind == 'integer_array':
            if isinstance(value, numbers.Integral):
                return [int(value)]
            if hasattr(value, '__len__') and not isinstance(value, (str, bytes, dict)) \
                    and not len(value):
                return []
        return value

    def checked(self, values):
        """Return the defaults overridden by ``values``, each checked by :meth:`check`."""
        result = self.defaults()
        for name, value in values.items():
            result[name] = self.check(name, value)
        return result

    def markdown(self):
        """Return the table as README-ready Markdown, one row per parameter."""
        lines = ['| name | type | default | units | bounds | at run time | description |',
                 '|---|---|---|---|---|---|---|']
        for spec in self.specs:
            description = spec.description
            if spec.constraints:
                description += f' ({spec.constraints})'
            description = description.replace('|', '\\|')
            lines.append(f'| `{spec.name}` | {spec.value_type} | `{_format(spec.default)}` | '
                         f'{spec.units} | {_bounds(spec)} | {spec.apply} | {description} |')
        return '\n'.join(lines) + '\n'


_ENTRY_TYPE = {'integer_array': 'integers', 'double_array': 'real numbers',
               'string_array': 'strings'}


def _check_bounds(spec, number, value):
    entries = 'entries ' if spec.value_type in NUMBER_ARRAYS else ''
    if spec.minimum is not None and number < spec.minimum:
        raise ConfigError(spec.name, value, f'{entries}must be >= {spec.minimum}')
    if spec.maximum is not None and number > spec.maximum:
        raise ConfigError(spec.name, value, f'{entries}must be <= {spec.maximum}')
    _check_above(spec, number, value)


def _check_above(spec, number, value):
    if spec.above_minimum and number <= spec.minimum:
        raise ConfigError(spec.name, value, f'must be > {spec.minimum}')


def descriptor_fields(spec):
    """The ParameterDescriptor fields of ``spec`` as plain values (no rclpy).

    Returns:
        dict: ``description``, ``additional_constraints``, ``read_only`` and
        ``range`` ((from, to) for a bounded double, else None).
    """
    units = f' [{spec.units}]' if spec.units else ''
    constraints = spec.constraints
    if spec.value_type in NUMBER_ARRAYS and spec.minimum is not None:
        constraints = ', '.join(c for c in (constraints, f'entries >= {spec.minimum}') if c)
    has_bound = spec.minimum is not None or spec.maximum is not None
    bounded = spec.value_type == 'double' and has_bound
    value_range = None
    if bounded:
        value_range = (-_INF if spec.minimum is None else spec.minimum,
                       _INF if spec.maximum is None else spec.maximum)
    return {'description': spec.description + units, 'additional_constraints': constraints,
            'read_only': spec.read_only, 'range': value_range}


def _format(value):
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return f"'{value}'" if value else "''"
    if isinstance(value, list):
        return '[' + ', '.join(_format(v) for v in value) + ']'
    return repr(value)


def _bounds(spec):
    if spec.minimum is None and spec.maximum is None:
        return ''
    low = '-inf' if spec.minimum is None else _format(spec.minimum)
    high = 'inf' if spec.maximum is None or spec.maximum == _INF else _format(spec.maximum)
    prefix = 'each ' if spec.value_type in NUMBER_ARRAYS else ''
    return f'{prefix}[{low}, {high}]'
