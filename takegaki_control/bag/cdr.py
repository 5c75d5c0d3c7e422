"""A fast CDR serializer compiled from ``ros2msg`` definitions, without rclpy.

The layout is the one rmw_fastrtps (Fast-CDR, XCDR version 1, little endian)
produces for ROS 2 messages: a 4-byte encapsulation header ``00 01 00 00``,
then the fields in order, each primitive aligned to its own size (8 for 64-bit
types) relative to the end of the header, strings as a ``uint32`` length that
counts the terminating NUL, sequences as a ``uint32`` count followed by the
elements (no alignment when empty), fixed arrays without a count. Padding
bytes are zero.

For each message type a Python function is generated once (``exec`` of a
straight-line encoder), which makes a JointState about ten times cheaper to
serialize than mcap_ros2's interpreted encoder. Messages may be dicts,
objects with attributes (rclpy messages, ``types.SimpleNamespace``, decoded
MCAP messages) or any mix; missing fields take their ``.msg`` default (else 0,
``''``, empty). Numeric sequences may be lists, tuples, ``array.array`` or
numpy arrays.
"""

import re
import struct

from mcap_ros2._vendor.rosidl_adapter.parser import parse_message_string

from takegaki_control.bag.message_definitions import message_definition, split_type_name
from takegaki_control.errors import ConfigError, InputError

#: Encapsulation header of little-endian plain CDR (``CDR_LE``).
CDR_LE_HEADER = b'\x00\x01\x00\x00'

# primitive -> (struct code, size)
_PRIMITIVES = {
    'bool': ('?', 1), 'byte': ('B', 1), 'char': ('B', 1), 'uint8': ('B', 1),
    'int8': ('b', 1), 'int16': ('h', 2), 'uint16': ('H', 2), 'int32': ('i', 4),
    'uint32': ('I', 4), 'int64': ('q', 8), 'uint64': ('Q', 8), 'float32': ('f', 4),
    'float64': ('d', 8),
}
_NUMPY_DTYPES = {
    '?': '?', 'B': 'u1', 'b': 'i1', 'h': '<i2', 'H': '<u2', 'i': '<i4', 'I': '<u4',
    'q': '<i8', 'Q': '<u8', 'f': '<f4', 'd': '<f8',
}
_SEPARATOR_RE = re.compile(r'^={3,}\s*$', re.MULTILINE)
_MSG_LINE_RE = re.compile(r'^\s*MSG:\s+(\S+)\s*$', re.MULTILINE)

_U32 = struct.Struct('<I').pack
_ZEROS = tuple(b'\x00' * n for n in range(8))


def _seq_bytes(code, values, count):
    """Return the packed elements of a numeric sequence."""
    dtype = getattr(values, 'dtype', None)
    if dtype is not None:
        return values.astype(_NUMPY_DTYPES[code], copy=False).tobytes()
    if code == 'B':
        if isinstance(values, (bytes, bytearray, memoryview)):
            return bytes(values)
        if isinstance(values[0], (bytes, bytearray)):
            # rclpy represents byte[] as a list of 1-byte bytes objects.
            return b''.join(values)
    return struct.pack(f'<{count}{code}', *values)


def _byte_value(value):
    """Return the integer of a ``byte``/``char`` scalar given as int, bytes or str."""
    if isinstance(value, (bytes, bytearray)):
        if len(value) != 1:
            raise ValueError(f'expected a single byte, got {len(value)}')
        return value[0]
    if isinstance(value, str):
        return ord(value)
    return value


def parse_definitions(type_name, definition_text):
    """Parse a complete ``ros2msg`` definition into message specifications.

    Args:
        type_name: The root type (``pkg/msg/Name`` or ``pkg/Name``).
        definition_text: Root text plus ``MSG:``-delimited dependencies.

    Returns:
        Dict ``'pkg/Name' -> MessageSpecification`` (vendored rosidl_adapter parser).
    """
    specs = {}
    name = type_name
    for index, block in enumerate(_SEPARATOR_RE.split(definition_text)):
        if index > 0:
            match = _MSG_LINE_RE.search(block)
            if match is None:
                raise ConfigError('message_definition', type_name,
                                  'a delimited block lacks its "MSG: pkg/Name" line')
            name = match.group(1)
            block = block[:match.start()] + block[match.end():]
        package, short = split_type_name(name)
        specs[f'{package}/{short}'] = parse_message_string(package, short, block)
    return specs


class _Compiler:
    """Generates one encoder function per message type."""

    def __init__(self, root_type, specs):
        self.root_type = root_type
        self.specs = dict(specs)
        self.functions = {}
        self.namespace = {
            '_U32': _U32, '_Z': _ZEROS, '_seq_bytes': _seq_bytes, '_byte': _byte_value,
            'InputError': InputError,
            'len': len, 'isinstance': isinstance, 'dict': dict, 'getattr': getattr,
        }
        self.counter = 0

    def spec(self, key):
        spec = self.specs.get(key)
        if spec is None:
            # Not in the schema text: complete it from the local definitions.
            self.specs.update(parse_definitions(key, message_definition(key)))
            spec = self.specs.get(key)
            if spec is None:
                raise ConfigError('message_definition', key, 'type not defined')
        return spec

    def function_for(self, key):
        name = self.functions.get(key)
        if name is not None:
            return name
        name = f'_enc_{self.counter}'
        self.counter += 1
        self.functions[key] = name
        spec = self.spec(key)
        source = self._source(name, key, spec)
        exec(compile(source, f'<cdr encoder {key}>', 'exec'), self.namespace)
        return name

    def constant(self, value):
        label = f'_k{len(self.namespace)}'
        self.namespace[label] = value
        return label

    def _source(self, name, key, spec):
        lines = [f'def {name}(m, b):']
        if not spec.fields:
            lines.append("    b += b'\\x00'")
            return '\n'.join(lines) + '\n'
        lines.append('    d = isinstance(m, dict)')
        for field in spec.fields:
            name = repr(field.name)
            lines.append(f'    v = m.get({name}) if d else getattr(m, {name}, None)')
            lines.extend('    ' + line for line in self._field(key, field))
        return '\n'.join(lines) + '\n'

    @staticmethod
    def _align(size):
        if size == 1:
            return []
        return [f'p = (4 - len(b)) % {size}', 'if p:', '    b += _Z[p]']

    def _field(self, key, field):
        ftype = field.type
        where = repr(f'{key}.{field.name}')
        if ftype.type == 'wstring':
            return [f"raise InputError({where}, v, 'wstring fields are not supported')"]
        if not ftype.is_primitive_type():
            nested = f'{ftype.pkg_name}/{ftype.type}'
            function = self.function_for(nested)
            if not ftype.is_array:
                return [f'{function}({{}} if v is None else v, b)']
            lines = ['if v is None:', '    v = ()']
            lines += self._count_check(ftype, where)
            lines += ['for x in v:', f'    {function}(x, b)']
            return lines
        if ftype.type == 'string':
            if not ftype.is_array:
                default = field.default_value if field.default_value is not None else ''
                return [f'if v is None: v = {default!r}'] + self._string('v')
            lines = ['if v is None:', '    v = ()']
            lines += self._count_check(ftype, where)
            lines += ['for x in v:'] + ['    ' + line for line in self._string('x')]
            return lines
        code, size = _PRIMITIVES[ftype.type]
        if not ftype.is_array:
            default = field.default_value
            if default is None:
                default = False if code == '?' else (0.0 if code in 'fd' else 0)
            pack = self.constant(struct.Struct('<' + code).pack)
            convert = ['v = _byte(v)'] if ftype.type in ('byte', 'char') else []
            return ([f'if v is None: v = {default!r}'] + convert + self._align(size) +
                    [f'b += {pack}(v)'])
        default = field.default_value
        lines = [f'if v is None: v = {tuple(default) if default else ()!r}', 'n = len(v)']
        lines += self._count_check(ftype, where, count_known=True)
        lines += ['if n:']
        lines += ['    ' + line for line in self._align(size)]
        lines += [f'    b += _seq_bytes({code!r}, v, n)']
        return lines

    def _count_check(self, ftype, where, count_known=False):
        lines = [] if count_known else ['n = len(v)']
        if ftype.is_fixed_size_array():
            lines += [f'if n != {ftype.array_size}:',
                      f'    raise InputError({where}, n, "expected {ftype.array_size} elements")']
        else:
            if ftype.is_upper_bound:
                lines += [f'if n > {ftype.array_size}:',
                          f'    raise InputError({where}, n, '
                          f'"expected at most {ftype.array_size} elements")']
            lines += self._align(4) + ['b += _U32(n)']
        return lines

    def _string(self, var):
        return [f'e = {var}.encode()'] + self._align(4) + [
            'b += _U32(len(e) + 1)', 'b += e', "b += b'\\x00'"]


class CdrSerializer:
    """Serializes one message type to CDR bytes.

    Args:
        type_name: ``pkg/msg/Name``.
        definition_text: Complete ``ros2msg`` definition; default: looked up with
            :func:`~takegaki_control.bag.message_definitions.message_definition`.

    Raises:
        ConfigError: the definition cannot be parsed or is incomplete.
    """

    def __init__(self, type_name, definition_text=None):
        package, short = split_type_name(type_name)
        self.type_name = f'{package}/msg/{short}'
        if definition_text is None:
            definition_text = message_definition(type_name)
        try:
            specs = parse_definitions(type_name, definition_text)
            compiler = _Compiler(self.type_name, specs)
            self._encode = compiler.namespace[compiler.function_for(f'{package}/{short}')]
        except ConfigError:
            raise
        except Exception as exc:  # the vendored parser raises assorted types
            raise ConfigError('message_definition', type_name, f'cannot be parsed: {exc}')

    def serialize(self, message):
        """Return the CDR bytes (with encapsulation header) of a message.

        Args:
            message: dict, object with attributes, or a mix of both.

        Returns:
            bytes.

        Raises:
            InputError: a field has the wrong type, range or length.
        """
        buffer = bytearray(CDR_LE_HEADER)
        try:
            self._encode(message, buffer)
        except InputError:
            raise
        except (struct.error, TypeError, ValueError, AttributeError, OverflowError) as exc:
            raise InputError(self.type_name, type(message).__name__, f'cannot serialize: {exc}')
        return bytes(buffer)

    __call__ = serialize
