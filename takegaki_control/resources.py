"""Where the package's shipped files (URDFs, parameter YAMLs, scenarios) live.

One resolver, :func:`resolve_path`, serves every command and node setting that
takes a file (``takegaki run/check-gains/model/analyze``, the ``urdf_path``
parameters of the servo and the bridge, a scenario's ``arm.urdf``): an
existing path is taken as it is, anything else as the name of a shipped file.

Shipped files are found as ROS 2 packages find their resources: in a source
checkout (development: the ``config/`` beside this package's code), else in
the package's share directory from the ament index
(``ament_index_python.get_package_share_directory``, the first
``AMENT_PREFIX_PATH`` prefix holding the package, so an overlay workspace
shadows its underlays). Only when the index knows no ``takegaki_control`` at
all (``AMENT_PREFIX_PATH`` unset, e.g. a virtual environment used without
``scripts/env.sh``) is the install prefix of this interpreter tried.
"""

import os
import sys

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from takegaki_control.errors import ConfigError, ConfigTypeError

PACKAGE = 'takegaki_control'


def source_config_dir():
    """The ``config/`` of the source checkout this code runs from, or None if installed."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    config = os.path.join(root, 'config')
    if os.path.isfile(os.path.join(root, 'package.xml')) and os.path.isdir(config):
        return config
    return None


def share_directory():
    """The package's share directory: the ament index's, else this interpreter's prefix.

    Returns:
        str: ``<prefix>/share/takegaki_control`` of the first ``AMENT_PREFIX_PATH``
        prefix with the package's ament index marker; if none has it,
        ``sys.prefix``'s (which may not exist).
    """
    try:
        return get_package_share_directory(PACKAGE, print_warning=False)
    except (PackageNotFoundError, OSError):    # OSError: AMENT_PREFIX_PATH unset
        return os.path.join(sys.prefix, 'share', PACKAGE)


def config_dir():
    """The ``config/`` directory shipped files are read from (see the module docstring)."""
    return source_config_dir() or os.path.join(share_directory(), 'config')


def config_path(*parts, field='config'):
    """Absolute path of a shipped file under ``config/``.

    Args:
        *parts: Path components below ``config/``, e.g. ``('urdf', 'si_4dof.urdf')``.
        field: Name of the setting that asked for it, reported in the error.

    Raises:
        ConfigError: No such shipped file.
    """
    root = config_dir()
    candidate = os.path.join(root, *parts)
    if os.path.exists(candidate):
        return candidate
    raise ConfigError(field, os.path.join(*parts), f'no such file shipped in {root}')


def resolve_path(path, *shipped_dirs, field='path'):
    """Return ``path`` if it exists, else the shipped file of that name.

    Args:
        path: A file path, or the name of a file in one of ``config/<shipped_dirs>``.
        *shipped_dirs: Sub-directories of ``config/`` to look in, in order
            (e.g. ``'scenarios', 'params'``); none: ``path`` must exist.
        field: Name of the setting that gave ``path``, reported in the error.

    Returns:
        str: An absolute path.

    Raises:
        ConfigError: Neither an existing path nor a shipped name; ``field`` is ``field``.
    """
    if not isinstance(path, (str, os.PathLike)) or not os.fspath(path):
        raise ConfigTypeError(field, path, 'a file path or the name of a shipped file')
    path = os.fspath(path)
    if os.path.exists(path):
        return os.path.abspath(path)
    for directory in shipped_dirs:
        candidate = os.path.join(config_dir(), directory, path)
        if os.path.exists(candidate):
            return candidate
    if not shipped_dirs:
        raise ConfigError(field, path, 'no such file or directory')
    where = ' or '.join(f'config/{directory}' for directory in shipped_dirs)
    raise ConfigError(field, path, f'no such file, nor a file of that name shipped in {where}')
