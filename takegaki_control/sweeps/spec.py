"""Sweep files: a base scenario, the axes to vary, the metrics to keep and a run budget.

Schema (``docs/sweeps.md``)::

    name: roa_fig6_2                  # the sweep's name (tables, figures)
    description: free text
    base: fig6_2.yaml                 # scenario: a path (tried next to this file first)
                                      # or the name of a shipped one
    overrides: {duration_s: 6.0}      # deep-merged into every point (None deletes a key)
    pass_criteria: {...}              # replaces the base's: each row's pass/fail
    metrics: ['*.final_error', lyapunov_max_increase]   # columns kept (criterion keys)
    axes:                             # grid: the Cartesian product, last fastest
      - {field: arm.initial_positions[1], linspace: [-2.6, 3.6, 20]}
      - {field: servo.gains.W, mode: scale, values: [0.5, 1, 2], name: W_scale}
      - {name: law, choices: {fixed: {servo: {adaptive: {gamma: [0, 0, 0, 0]}}}, adaptive: {}}}
    samples:                          # each grid point gets every sample
      count: 200
      fields:
        - {field: 'events[0].mass_kg', uniform: [0.0, 3.0]}
        - {field: plant.mass_scale.link2, uniform: [0.8, 1.2]}
    seed: 0                           # sample j draws from default_rng([seed, j])
    budget: {max_runs: 500}           # refused at configuration time if exceeded
    executor: {dask: null, workers: null}   # defaults of --dask / --workers
    analysis: {kind: region_of_attraction, ...}  # what is drawn beside the table

Everything is validated when the file is read; every point's scenario is
validated by ``Scenario.from_dict`` before the first run (``points``).
"""

from dataclasses import dataclass
import os

from takegaki_control.analysis.metrics import check_bounds, check_criterion_key
from takegaki_control.errors import ConfigError, ConfigTypeError
from takegaki_control.resources import resolve_path
from takegaki_control.sweeps.axes import (choice_axis, grid_axis, RESERVED_COLUMNS,
                                          sample_fields, sample_settings, sweep_points)
from takegaki_control.validation import integer, mapping, string, yaml_file

SPEC_KEYS = ('name', 'description', 'base', 'overrides', 'pass_criteria', 'metrics', 'axes',
             'samples', 'seed', 'budget', 'executor', 'analysis')
BUDGET_KEYS = ('max_runs',)
EXECUTOR_KEYS = ('dask', 'workers')
ANALYSIS_KINDS = ('region_of_attraction', 'gain_map', 'robustness', 'none')


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep file.

    Attributes:
        name: Sweep name.
        description: Free text.
        base_path: Absolute path of the base scenario file.
        base: The base scenario mapping with ``overrides`` and ``pass_criteria`` merged in.
        metrics: Metric keys kept as columns, '*' not yet expanded.
        axis_names: Column names of the grid axes, in order.
        sample_names: Column names of the sampled fields.
        points: Every ``SweepPoint``.
        seed: Seed of the samples.
        max_runs: The run budget.
        dask: Default Dask scheduler address (or 'local'), or None for the process pool.
        workers: Default worker count, or None for every core.
        analysis: The ``analysis`` section (kind and its settings).
        source_path: The sweep file, or None.
        raw: The sweep file as read.
    """

    name: str
    description: str
    base_path: str
    base: dict
    metrics: tuple
    axis_names: tuple
    sample_names: tuple
    points: tuple
    seed: int
    max_runs: int
    dask: str
    workers: int
    analysis: dict
    source_path: str
    raw: dict

    @classmethod
    def from_file(cls, path):
        """Read and validate a sweep YAML (a path or the name of a shipped one)."""
        source = resolve_path(path, 'sweeps', field='sweep')
        return cls.from_dict(yaml_file('sweep', source), source_path=source)

    @classmethod
    def from_dict(cls, values, source_path=None):
        """Validate a sweep mapping (see the module docstring).

        Raises:
            ConfigError, ConfigTypeError: A bad entry, naming its dotted field.
        """
        from takegaki_control.runners.scenario import deep_merge

        values = mapping('', values, SPEC_KEYS, required=True)
        name = string('name', values.get('name'), non_empty=True)
        description = string('description', values.get('description', ''))
        base_dir = None if source_path is None else os.path.dirname(source_path)
        base_path = _base_path(values.get('base'), base_dir)
        base = yaml_file('base', base_path)
        overrides = mapping('overrides', values.get('overrides'))
        base = deep_merge(base, overrides)
        if 'pass_criteria' in values:
            criteria = mapping('pass_criteria', values['pass_criteria'])
            for key, bounds in criteria.items():
                check_bounds(f'pass_criteria.{key}', bounds)
            base['pass_criteria'] = dict(criteria)
        metrics = values.get('metrics', ['*.final_error'])
        if not isinstance(metrics, list) or not metrics:
            raise ConfigTypeError('metrics', metrics, 'a non-empty list of metric keys')
        for i, key in enumerate(metrics):
            string(f'metrics[{i}]', key, non_empty=True)
        seed = integer('seed', values.get('seed', 0), minimum=0)
        axes, axis_names = [], []
        entries = values.get('axes', [])
        if not isinstance(entries, list):
            raise ConfigTypeError('axes', entries, 'a list of axes')
        for i, entry in enumerate(entries):
            field = f'axes[{i}]'
            kind = choice_axis if isinstance(entry, dict) and 'choices' in entry else grid_axis
            axis_name, settings = kind(field, entry)
            axis_names.append(axis_name)
            axes.append(settings)
        samples, sample_names = None, []
        if values.get('samples') is not None:
            count, fields = sample_fields('samples', values['samples'])
            sample_names = [sampled.name for sampled in fields]
            samples = sample_settings(count, fields, seed)
        names = axis_names + sample_names
        for i, column in enumerate(names):
            if column in RESERVED_COLUMNS or names.index(column) != i:
                raise ConfigError('axes', column, 'each axis and sampled field needs its own '
                                  f'column name, none of {list(RESERVED_COLUMNS)}: give name')
        points = sweep_points(axes, samples)
        budget = mapping('budget', values.get('budget'), BUDGET_KEYS)
        max_runs = integer('budget.max_runs', budget.get('max_runs', 1000), minimum=1)
        if len(points) > max_runs:
            raise ConfigError('budget.max_runs', max_runs,
                              f'the axes span {len(points)} runs; raise the budget or '
                              'coarsen the axes')
        executor = mapping('executor', values.get('executor'), EXECUTOR_KEYS)
        dask = executor.get('dask')
        if dask is not None:
            dask = string('executor.dask', dask, non_empty=True)
        workers = executor.get('workers')
        if workers is not None:
            workers = integer('executor.workers', workers, minimum=1)
        analysis = mapping('analysis', values.get('analysis'))
        kind = analysis.get('kind', 'none')
        if kind not in ANALYSIS_KINDS:
            raise ConfigError('analysis.kind', kind, f'expected one of {list(ANALYSIS_KINDS)}')
        return cls(name=name, description=description, base_path=base_path, base=base,
                   metrics=tuple(metrics), axis_names=tuple(axis_names),
                   sample_names=tuple(sample_names), points=tuple(points), seed=seed,
                   max_runs=max_runs, dask=dask, workers=workers,
                   analysis=dict(analysis, kind=kind), source_path=source_path, raw=values)

    def metric_columns(self, component_names):
        """The metric columns: ``metrics`` with '*' expanded to every component.

        Raises:
            ConfigError: A key that names no metric (``metrics[i]``).
        """
        columns = []
        for i, key in enumerate(self.metrics):
            check_criterion_key(f'metrics[{i}]', key, component_names)
            head, _, rest = key.partition('.')
            expanded = ([f'{name}.{rest}' for name in component_names] if head == '*'
                        else [key])
            columns.extend(column for column in expanded if column not in columns)
        return tuple(columns)


def _base_path(base, base_dir):
    base = string('base', base, non_empty=True)
    if base_dir is not None and not os.path.isabs(base):
        candidate = os.path.join(base_dir, base)
        if os.path.isfile(candidate):
            return os.path.abspath(candidate)
    return resolve_path(base, 'scenarios', field='base')
