"""The axes of a sweep and the points they span.

An axis is a list of settings; each setting has the table columns it fills
and the edits it makes to the base scenario. The points of a sweep are the
Cartesian product of its grid axes (the last axis varies fastest) times its
samples (each grid point gets every sample, the same draws for each, so two
laws meet the same payloads).

Edits (applied in order to the scenario mapping):

- ``('set', path, value)``: the field at ``path`` becomes ``value``;
- ``('scale', path, factor)``: the number, list or matrix there is multiplied;
- ``('merge', overrides)``: ``overrides`` deep-merged in (None deletes a key);
- ``('plant_mass', link, factor)``: link ``link`` of the *plant* gets ``factor``
  times its URDF mass and inertia, the servo's model keeps the URDF's (a
  model error, ``arm.plant_urdf``).

Field paths are those of :mod:`takegaki_control.sweeps.field_paths`; the
pseudo-path ``plant.mass_scale.<link>`` makes a ``plant_mass`` edit.
"""

from dataclasses import dataclass
import itertools

import numpy as np

from takegaki_control.errors import ConfigError, ConfigTypeError
from takegaki_control.sweeps.field_paths import parse_path
from takegaki_control.validation import (choice, finite_float, float_vector, integer, mapping,
                                         string)

PLANT_MASS_PREFIX = 'plant.mass_scale.'
MODES = ('set', 'scale')
GRID_KEYS = ('field', 'name', 'mode', 'values', 'linspace')
CHOICE_KEYS = ('name', 'choices')
SAMPLE_KEYS = ('count', 'fields')
SAMPLE_FIELD_KEYS = ('field', 'name', 'mode', 'uniform', 'normal')
#: Columns every row has before its axis columns.
RESERVED_COLUMNS = ('point', 'sample', 'seed', 'passed', 'error', 'scenario')


@dataclass(frozen=True)
class Setting:
    """One value of an axis: the columns it fills and the edits it makes.

    Attributes:
        columns: Column name -> value (a number, a string or a list).
        edits: Edits of the base scenario (see the module docstring).
    """

    columns: dict
    edits: tuple


@dataclass(frozen=True)
class SweepPoint:
    """One run of a sweep.

    Attributes:
        index: Point number, 0 … N-1 (the ``point`` column).
        sample: Sample number, or None for a sweep without samples.
        columns: The varied values, column name -> value.
        edits: Every edit of the base scenario this point makes.
    """

    index: int
    sample: int
    columns: dict
    edits: tuple

    @property
    def point_id(self):
        """str: File-name stem of the point (``p00042``)."""
        return f'p{self.index:05d}'


def _edit(field, path, mode, value):
    if path.startswith(PLANT_MASS_PREFIX):
        link = path[len(PLANT_MASS_PREFIX):]
        if not link:
            raise ConfigError(field, path, 'name the link: plant.mass_scale.<link>')
        return ('plant_mass', link, finite_float(f'{field}.value', value, minimum=0.0))
    parse_path(field, path)
    return (mode, path, value)


def grid_axis(field, values):
    """Settings of a grid axis ``{field, name?, mode?, values | linspace}``.

    Raises:
        ConfigError: A bad entry, naming it.
    """
    values = mapping(field, values, GRID_KEYS, required=True)
    if 'field' not in values:
        raise ConfigError(f'{field}.field', None, 'name the scenario field this axis varies')
    path = string(f'{field}.field', values['field'], non_empty=True)
    name = string(f'{field}.name', values.get('name', path), non_empty=True)
    mode = choice(f'{field}.mode', values.get('mode', 'set'), MODES)
    given = [key for key in ('values', 'linspace') if key in values]
    if len(given) != 1:
        raise ConfigError(field, values, 'give exactly one of values or linspace')
    if given[0] == 'linspace':
        spec = values['linspace']
        if not isinstance(spec, list) or len(spec) != 3:
            raise ConfigTypeError(f'{field}.linspace', spec, '[start, stop, count]')
        start = finite_float(f'{field}.linspace[0]', spec[0])
        stop = finite_float(f'{field}.linspace[1]', spec[1])
        count = integer(f'{field}.linspace[2]', spec[2], minimum=1)
        entries = [float(v) for v in np.linspace(start, stop, count)]
    else:
        entries = values['values']
        if not isinstance(entries, list) or not entries:
            raise ConfigTypeError(f'{field}.values', entries, 'a non-empty list')
    if mode == 'scale':
        entries = [finite_float(f'{field}.values[{i}]', v) for i, v in enumerate(entries)]
    return name, [Setting({name: entry}, (_edit(field, path, mode, entry),))
                  for entry in entries]


def choice_axis(field, values):
    """Settings of a choice axis ``{name, choices: {label: overrides}}``."""
    values = mapping(field, values, CHOICE_KEYS, required=True)
    name = string(f'{field}.name', values.get('name'), non_empty=True)
    choices = mapping(f'{field}.choices', values.get('choices'), required=True)
    if not choices:
        raise ConfigError(f'{field}.choices', choices, 'give at least one labelled choice')
    settings = []
    for label, overrides in choices.items():
        overrides = mapping(f'{field}.choices.{label}', overrides)
        settings.append(Setting({name: str(label)}, (('merge', overrides),)))
    return name, settings


@dataclass(frozen=True)
class SampleField:
    """One sampled field: ``uniform: [low, high]`` or ``normal: [mean, std]``."""

    name: str
    path: str
    mode: str
    distribution: str
    parameters: tuple
    field: str

    def draw(self, rng):
        """A value drawn from ``rng`` (a numpy Generator)."""
        first, second = self.parameters
        if self.distribution == 'uniform':
            return float(rng.uniform(first, second))
        return float(rng.normal(first, second))


def sample_fields(field, values):
    """(count, [SampleField]) of a ``samples`` section."""
    values = mapping(field, values, SAMPLE_KEYS, required=True)
    count = integer(f'{field}.count', values.get('count'), minimum=1)
    entries = values.get('fields')
    if not isinstance(entries, list) or not entries:
        raise ConfigTypeError(f'{field}.fields', entries, 'a non-empty list of sampled fields')
    fields = []
    for i, entry in enumerate(entries):
        name_i = f'{field}.fields[{i}]'
        entry = mapping(name_i, entry, SAMPLE_FIELD_KEYS, required=True)
        path = string(f'{name_i}.field', entry.get('field'), non_empty=True)
        _edit(name_i, path, 'set', 1.0)
        given = [key for key in ('uniform', 'normal') if key in entry]
        if len(given) != 1:
            raise ConfigError(name_i, entry, 'give exactly one of uniform or normal')
        parameters = float_vector(f'{name_i}.{given[0]}', entry[given[0]], 2)
        if given[0] == 'uniform' and parameters[1] < parameters[0]:
            raise ConfigError(f'{name_i}.uniform', entry['uniform'], 'needs low <= high')
        if given[0] == 'normal' and parameters[1] < 0.0:
            raise ConfigError(f'{name_i}.normal', entry['normal'], 'the std must be >= 0')
        fields.append(SampleField(string(f'{name_i}.name', entry.get('name', path),
                                         non_empty=True), path,
                                  choice(f'{name_i}.mode', entry.get('mode', 'set'), MODES),
                                  given[0], tuple(float(v) for v in parameters), name_i))
    return count, fields


def sample_settings(count, fields, seed):
    """The ``count`` samples: sample j draws from ``default_rng([seed, j])``, field by field.

    Sample j's values depend only on (seed, j), not on the grid or the other points.
    """
    settings = []
    for j in range(count):
        rng = np.random.default_rng([seed, j])
        columns, edits = {}, []
        for sampled in fields:
            value = sampled.draw(rng)
            columns[sampled.name] = value
            edits.append(_edit(sampled.field, sampled.path, sampled.mode, value))
        settings.append(Setting(columns, tuple(edits)))
    return settings


def sweep_points(axes, samples):
    """Every point: the product of the axes' settings, times the samples.

    Args:
        axes: List of setting lists, one per grid or choice axis.
        samples: List of sample settings, or None.

    Returns:
        list of SweepPoint.
    """
    sample_list = list(enumerate(samples)) if samples else [(None, Setting({}, ()))]
    points = []
    for combination in itertools.product(*axes, sample_list):
        *settings, (sample, drawn) = combination
        columns, edits = {}, []
        for setting in (*settings, drawn):
            columns.update(setting.columns)
            edits.extend(setting.edits)
        points.append(SweepPoint(len(points), sample, columns, tuple(edits)))
    return points
