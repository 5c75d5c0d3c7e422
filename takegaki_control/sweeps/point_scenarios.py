"""Each point of a sweep as a scenario file: what a worker runs and a person re-runs.

Every point's scenario is the base (with the sweep's overrides and pass
criteria) with the point's edits applied, named ``<sweep>.<point>``, its URDF
paths absolute, validated by ``Scenario.from_dict`` and written to
``OUT/scenarios/<point>.yaml`` before the first run, so
``takegaki run OUT/scenarios/p00042.yaml --transport inprocess --out RUN``
gives that row's metrics. A model error (``plant.mass_scale.<link>``) writes the
plant's URDF to ``OUT/urdf/<point>.urdf`` and names it ``arm.plant_urdf``.
"""

import os

import numpy as np

from takegaki_control.errors import ConfigError, ConfigTypeError
from takegaki_control.runners.scenario import deep_merge, Scenario
from takegaki_control.sweeps.field_paths import get_field, set_field
from takegaki_control.sweeps.plant_urdf import scaled_mass_urdf
import yaml

SCENARIO_DIR = 'scenarios'
URDF_DIR = 'urdf'


def apply_edits(values, edits, field='axes'):
    """The scenario mapping ``values`` with ``edits`` applied (see ``sweeps.axes``).

    Returns:
        tuple: (mapping, {link: mass factor} of the plant).
    """
    masses = {}
    for edit in edits:
        kind = edit[0]
        if kind == 'merge':
            values = deep_merge(values, edit[1])
        elif kind == 'plant_mass':
            masses[edit[1]] = masses.get(edit[1], 1.0) * edit[2]
        elif kind == 'set':
            values = set_field(values, field, edit[1], edit[2])
        else:
            base = get_field(values, field, edit[1])
            try:
                scaled = (np.asarray(base, dtype=float) * edit[2]).tolist()
            except (TypeError, ValueError):
                raise ConfigTypeError(field, edit[1], 'a number, list or matrix to scale '
                                      f'(the base has {base!r})') from None
            values = set_field(values, field, edit[1], scaled)
    return values, masses


def _plain(values):
    """The mapping as YAML writes and reads it back (what a re-run will read)."""
    return yaml.safe_load(yaml.safe_dump(values, sort_keys=False))


def point_scenarios(spec, out_dir):
    """Write every point's scenario (and plant URDF) and return what the workers need.

    Args:
        spec: ``SweepSpec``.
        out_dir: The sweep's output directory.

    Returns:
        tuple: (list of task mappings ``{point, scenario, scenario_path, columns}``,
        the task component names of the base).

    Raises:
        ConfigError: A point whose scenario is invalid, its field prefixed ``points[i]``.
    """
    base_dir = os.path.dirname(spec.base_path)
    base = Scenario.from_dict(spec.base, base_dir=base_dir, source_path=spec.base_path)
    scenario_dir = os.path.join(out_dir, SCENARIO_DIR)
    os.makedirs(scenario_dir, exist_ok=True)
    tasks = []
    for point in spec.points:
        values, masses = apply_edits(spec.base, point.edits)
        values = dict(values, name=f'{spec.name}.{point.point_id}')
        arm = dict(values.get('arm') or {})
        arm['urdf'] = base.urdf_path
        if masses:
            urdf_dir = os.path.join(out_dir, URDF_DIR)
            os.makedirs(urdf_dir, exist_ok=True)
            plant_path = os.path.abspath(os.path.join(urdf_dir, f'{point.point_id}.urdf'))
            text = scaled_mass_urdf(base.plant_urdf_path, masses)
            _write_if_changed(plant_path, text)
            arm['plant_urdf'] = plant_path
        values['arm'] = arm
        values = _plain(values)
        path = os.path.abspath(os.path.join(scenario_dir, f'{point.point_id}.yaml'))
        try:
            Scenario.from_dict(values, base_dir=scenario_dir, source_path=path)
        except (ConfigError, ConfigTypeError) as error:
            raise error.prefixed(f'points[{point.index}]') from None
        _write_if_changed(path, yaml.safe_dump(values, sort_keys=False))
        tasks.append({'point': point.index, 'sample': point.sample, 'scenario': values,
                      'scenario_path': path,
                      'scenario_file': os.path.join(SCENARIO_DIR, f'{point.point_id}.yaml'),
                      'columns': dict(point.columns)})
    return tasks, base.component_names


def _write_if_changed(path, text):
    if os.path.isfile(path):
        with open(path, encoding='utf-8') as stream:
            if stream.read() == text:
                return
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write(text)
