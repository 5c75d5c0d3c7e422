"""Complete ``ros2msg`` message definitions, as rosbag2 stores them in MCAP schemas.

A complete definition is the root type's ``.msg`` text followed by every type it
depends on, recursively, each preceded by a line of 80 ``=`` and a line
``MSG: pkg/Name``. The dependency order and the delimiter are the ones of
rosbag2's ``LocalMessageDefinitionSource`` (Jazzy): dependencies of a type are
visited in sorted order, depth first, each type once, and nested types are
named as written in the ``.msg`` files (``pkg/Name``, no ``/msg/``).

``.msg`` files are looked up in ``<prefix>/share/<pkg>/msg/<Name>.msg`` for
every prefix in ``AMENT_PREFIX_PATH`` and then ``sys.prefix``; verbatim copies
of the few definitions this package records ship under ``bag/msg/`` as a
fallback, so bags can be written and read without any ROS installation.
"""

import functools
import json
import os
import re
import sys

from takegaki_control.errors import ConfigError

#: The line that separates concatenated definitions (80 ``=``).
DEFINITION_SEPARATOR = '=' * 80

_FALLBACK_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'msg')

# Same expression as rosbag2's MSG_FIELD_TYPE_REGEX: the first token of a line
# (optionally followed by an array suffix) is a field type.
_FIELD_TYPE_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')

_PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16',
    'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring',
))

_NAME = r'[a-zA-Z][a-zA-Z0-9_]*'
_TYPE_NAME_RE = re.compile(rf'^({_NAME})/(?:(msg)/)?({_NAME})$')

_MAX_DEPTH = 50

# RIHS01 type description hashes of the fallback definitions (from the
# rosidl-generated .json files of the same Jazzy packages).
_FALLBACK_TYPE_HASHES = {
    'sensor_msgs/msg/JointState':
        'RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e',
    'std_msgs/msg/Header':
        'RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01',
    'builtin_interfaces/msg/Time':
        'RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197',
    'std_msgs/msg/Float64MultiArray':
        'RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f',
    'std_msgs/msg/MultiArrayLayout':
        'RIHS01_4c66e6f78e740ac103a94cf63259f968e48c617e7699e829b63c21a5cb50dac6',
    'std_msgs/msg/MultiArrayDimension':
        'RIHS01_5e773a60a4c7fc8a54985f307c7837aa2994252a126c301957a24e31282c9cbe',
    'rosgraph_msgs/msg/Clock':
        'RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564',
    'diagnostic_msgs/msg/DiagnosticArray':
        'RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e',
    'diagnostic_msgs/msg/DiagnosticStatus':
        'RIHS01_b0e3e692ea2d54a8af2f4ef1930e81556a2db55216b771f8a7d2724ed47bf0e4',
    'diagnostic_msgs/msg/KeyValue':
        'RIHS01_d68081eaa540288c5440753baecef0c4e16e81a5f78ad68902ded5100413bb42',
    'rcl_interfaces/msg/ParameterEvent':
        'RIHS01_043e627780fcad87a22d225bc2a037361dba713fca6a6b9f4b869a5aa0393204',
    'rcl_interfaces/msg/Parameter':
        'RIHS01_ddfe6442cffc462317adb5c92536a7b6dd55858c5c3e1e328165a6b73c2831af',
    'rcl_interfaces/msg/ParameterValue':
        'RIHS01_115fc089a387e23c7ecd3525c9189c379109119d6ab82e8dfbde0fdf6a7f9b68',
    'geometry_msgs/msg/WrenchStamped':
        'RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77',
    'geometry_msgs/msg/Wrench':
        'RIHS01_018e8519d57c16adbe97c9fe1460ef21fec7e31bc541de3d653a35895677ce52',
    'geometry_msgs/msg/Vector3':
        'RIHS01_cc12fe83e4c02719f1ce8070bfd14aecd40f75a96696a67a2a1f37f7dbb0765d',
}


def split_type_name(type_name):
    """Split a message type name into package and message name.

    Args:
        type_name: ``pkg/msg/Name`` or ``pkg/Name``.

    Returns:
        ``(package, name)``.

    Raises:
        ConfigError: the name is not a ROS message type name.
    """
    match = _TYPE_NAME_RE.match(type_name) if isinstance(type_name, str) else None
    if match is None:
        raise ConfigError('type_name', type_name,
                          "expected a message type name like 'sensor_msgs/msg/JointState'")
    return match.group(1), match.group(3)


def canonical_type_name(type_name):
    """Return ``pkg/msg/Name`` for ``pkg/Name`` or ``pkg/msg/Name``."""
    package, name = split_type_name(type_name)
    return f'{package}/msg/{name}'


def _share_dirs():
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    seen = []
    for prefix in prefixes:
        share = os.path.join(prefix, 'share')
        if share not in seen:
            seen.append(share)
    return seen


def _installed_path(package, name, extension):
    for share in _share_dirs():
        path = os.path.join(share, package, 'msg', name + extension)
        if os.path.isfile(path):
            return path
    return None


def message_definition_path(type_name):
    """Return the ``.msg`` file used for a type.

    Args:
        type_name: ``pkg/msg/Name`` or ``pkg/Name``.

    Returns:
        Path of the installed ``.msg`` file, else of the shipped fallback copy.

    Raises:
        ConfigError: no definition is found for the type.
    """
    package, name = split_type_name(type_name)
    path = _installed_path(package, name, '.msg')
    if path is not None:
        return path
    path = os.path.join(_FALLBACK_DIR, package, name + '.msg')
    if os.path.isfile(path):
        return path
    raise ConfigError('type_name', type_name,
                      'no .msg definition in AMENT_PREFIX_PATH, sys.prefix or the shipped '
                      f'fallback ({", ".join(_share_dirs())})')


@functools.lru_cache(maxsize=None)
def _msg_text(package, name):
    with open(message_definition_path(f'{package}/{name}'), encoding='utf-8') as stream:
        return stream.read()


def _dependencies(text, package_context):
    dependencies = set()
    for match in _FIELD_TYPE_RE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVE_TYPES:
            continue
        if '/' not in field_type:
            field_type = f'{package_context}/{field_type}'
        dependencies.add(field_type)
    return sorted(dependencies)


@functools.lru_cache(maxsize=None)
def _complete_definition(package, name):
    seen = set()
    root = f'{package}/msg/{name}'

    def append_recursive(package, name, depth):
        if depth <= 0:
            raise ConfigError('type_name', root, 'message definition nests too deeply')
        text = _msg_text(package, name)
        parts = [text]
        for dependency in _dependencies(text, package):
            if dependency in seen:
                continue
            seen.add(dependency)
            dep_package, dep_name = split_type_name(dependency)
            parts.append(f'\n{DEFINITION_SEPARATOR}\nMSG: {dependency}\n')
            parts.append(append_recursive(dep_package, dep_name, depth - 1))
        return ''.join(parts)

    return append_recursive(package, name, _MAX_DEPTH)


def message_definition(type_name):
    """Return the complete ``ros2msg`` definition of a message type.

    Args:
        type_name: ``pkg/msg/Name`` (e.g. ``sensor_msgs/msg/JointState``) or
            ``pkg/Name``.

    Returns:
        The definition text, as rosbag2 writes it into an MCAP schema record.
        Results are cached per type.

    Raises:
        ConfigError: the name is malformed or a definition is missing.
    """
    package, name = split_type_name(type_name)
    return _complete_definition(package, name)


@functools.lru_cache(maxsize=None)
def type_description_hash(type_name):
    """Return the RIHS01 type description hash of a message type.

    Read from the rosidl-generated ``<Name>.json`` next to the installed
    ``.msg`` when there is one, else from a table for the shipped fallbacks.

    Args:
        type_name: ``pkg/msg/Name`` or ``pkg/Name``.

    Returns:
        ``'RIHS01_<64 hex>'``, or ``''`` if unknown (rosbag2 accepts an empty hash).
    """
    package, name = split_type_name(type_name)
    full_name = f'{package}/msg/{name}'
    path = _installed_path(package, name, '.json')
    if path is not None:
        try:
            with open(path, encoding='utf-8') as stream:
                hashes = json.load(stream).get('type_hashes', [])
            for entry in hashes:
                if entry.get('type_name') == full_name:
                    return str(entry.get('hash_string', ''))
        except (OSError, ValueError, AttributeError):
            pass
    return _FALLBACK_TYPE_HASHES.get(full_name, '')


def clear_caches():
    """Forget cached definitions (e.g. after changing ``AMENT_PREFIX_PATH``)."""
    _msg_text.cache_clear()
    _complete_definition.cache_clear()
    type_description_hash.cache_clear()
