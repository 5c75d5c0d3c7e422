"""Dotted field paths into a scenario mapping: ``servo.gains.W[1]``, ``events[0].mass_kg``.

A path is a sequence of mapping keys separated by dots, each optionally
followed by ``[i]`` list indices, as the scenario's own errors name fields
(``arm.initial_positions``, ``events[0].mass_kg``). :func:`get_field` reads the
value there, :func:`set_field` writes one into a deep copy.
"""

import copy
import re

from takegaki_control.errors import ConfigError, ConfigTypeError

_PART = re.compile(r'^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$')


def parse_path(field, path):
    """The steps of a path: mapping keys (str) and list indices (int).

    Args:
        field: Dotted name of the sweep-file entry holding the path (for errors).
        path: The path, e.g. ``servo.gains.W[1]``.

    Raises:
        ConfigError: Not a path of that form.
    """
    if not isinstance(path, str) or not path:
        raise ConfigTypeError(field, path, 'a dotted field path such as servo.gains.W[1]')
    steps = []
    for part in path.split('.'):
        match = _PART.match(part)
        if match is None:
            raise ConfigError(field, path, f"'{part}' is not a key with optional [i] indices")
        steps.append(match.group(1))
        steps.extend(int(index) for index in re.findall(r'\[(\d+)\]', match.group(2)))
    return steps


def get_field(values, field, path):
    """The value at ``path`` in the mapping ``values``.

    Raises:
        ConfigError: The path does not lead to a value (names ``field``).
    """
    value = values
    for step in parse_path(field, path):
        if isinstance(step, int):
            if not isinstance(value, list) or step >= len(value):
                raise ConfigError(field, path, f'[{step}] is not an entry of {value!r}')
        elif not isinstance(value, dict) or step not in value:
            raise ConfigError(field, path, f"no key '{step}' in the base scenario (after "
                              'the overrides)')
        value = value[step]
    return value


def set_field(values, field, path, new_value):
    """A deep copy of ``values`` with ``path`` set to ``new_value``.

    Missing mapping keys are created; a list index must exist.

    Raises:
        ConfigError: An index past the end of a list, or a step into a non-container.
    """
    result = copy.deepcopy(values)
    steps = parse_path(field, path)
    container = result
    for step, following in zip(steps[:-1], steps[1:]):
        if isinstance(step, int):
            if not isinstance(container, list) or step >= len(container):
                raise ConfigError(field, path, f'[{step}] is not an entry of {container!r}')
            container = container[step]
            continue
        if not isinstance(container, dict):
            raise ConfigError(field, path, f"'{step}' is not inside a mapping")
        if step not in container or container[step] is None:
            if isinstance(following, int):
                raise ConfigError(field, path, f"no list '{step}' in the base scenario")
            container[step] = {}
        container = container[step]
    last = steps[-1]
    if isinstance(last, int):
        if not isinstance(container, list) or last >= len(container):
            raise ConfigError(field, path, f'[{last}] is not an entry of {container!r}')
    elif not isinstance(container, dict):
        raise ConfigError(field, path, f"'{last}' is not inside a mapping")
    container[last] = copy.deepcopy(new_value)
    return result
