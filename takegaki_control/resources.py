"""Where the package's shipped files (URDFs, parameter YAMLs, scenarios) live."""

import os
import sys

from takegaki_control.errors import ConfigError

PACKAGE = 'takegaki_control'


def _config_roots():
    source = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'config')
    roots = [source, os.path.join(sys.prefix, 'share', PACKAGE, 'config')]
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            roots.append(os.path.join(prefix, 'share', PACKAGE, 'config'))
    return roots


def config_path(*parts, field='config'):
    """Absolute path of a shipped file under ``config/``.

    Looks in the source checkout first, then the install prefix of this
    interpreter (a virtual environment), then every ``AMENT_PREFIX_PATH``
    entry (a colcon install).

    Args:
        *parts: Path components below ``config/``, e.g. ``('urdf', 'si_4dof.urdf')``.
        field: Name of the setting that asked for it, reported in the error.

    Raises:
        ConfigError: No such shipped file.
    """
    for root in _config_roots():
        candidate = os.path.join(root, *parts)
        if os.path.exists(candidate):
            return candidate
    raise ConfigError(field, os.path.join(*parts), 'no such file shipped with the package')


def resolve_path(path, *default_dirs, field='path'):
    """Return ``path`` if it exists, else the shipped file of that name.

    Args:
        path: A file path, or a name relative to ``config/<default_dirs>``.
        *default_dirs: Sub-directory of ``config/`` to look in.
        field: Name of the setting that gave ``path``, reported in the error.

    Raises:
        ConfigError: Neither a file nor a shipped name.
    """
    if os.path.exists(path):
        return os.path.abspath(path)
    try:
        return config_path(*default_dirs, path, field=field)
    except ConfigError:
        raise ConfigError(field, path, 'no such file, nor a file of that name shipped in '
                          f'config/{"/".join(default_dirs)}') from None
