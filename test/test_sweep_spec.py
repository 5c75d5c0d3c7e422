"""Tests of takegaki_control.sweeps.spec, axes and point_scenarios: points, edits, errors."""

import os
import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest

from takegaki_control.errors import ConfigError, ConfigTypeError
from takegaki_control.runners.scenario import Scenario
from takegaki_control.sweeps.point_scenarios import point_scenarios
from takegaki_control.sweeps.spec import SweepSpec


def _spec(**values):
    base = {'name': 'test', 'base': 'fig6_2.yaml', 'overrides': {'duration_s': 0.2}}
    base.update(values)
    return SweepSpec.from_dict(base)


def test_grid_axes_span_their_product_with_the_last_axis_fastest():
    """Two grid axes of 3 and 2 values give 6 points, the second axis varying fastest."""
    spec = _spec(axes=[{'field': 'arm.initial_positions[1]', 'name': 'a',
                        'linspace': [0.0, 1.0, 3]},
                       {'field': 'servo.gains.W', 'mode': 'scale', 'name': 'w',
                        'values': [1.0, 2.0]}])
    assert [(p.columns['a'], p.columns['w']) for p in spec.points] == [
        (0.0, 1.0), (0.0, 2.0), (0.5, 1.0), (0.5, 2.0), (1.0, 1.0), (1.0, 2.0)]
    assert [p.index for p in spec.points] == list(range(6))


def test_point_scenarios_set_and_scale_the_fields_and_reproduce_from_their_files(tmp_path):
    """A set axis writes the value, a scale axis multiplies the base gain; the file reloads it."""
    spec = _spec(axes=[{'field': 'arm.initial_positions[1]', 'name': 'q1', 'values': [0.3]},
                       {'field': 'servo.gains.W', 'mode': 'scale', 'name': 'w',
                        'values': [2.0]}])
    tasks, _ = point_scenarios(spec, str(tmp_path))
    scenario = Scenario.from_file(tasks[0]['scenario_path'])
    assert scenario.initial_positions[1] == 0.3
    np.testing.assert_array_equal(np.diag(scenario.servo.gains.W), [0.0, 21.0, 19.0, 11.4])
    assert scenario.duration_s == 0.2                   # the overrides
    assert scenario.name == 'test.p00000'
    assert tasks[0]['scenario_file'] == os.path.join('scenarios', 'p00000.yaml')


def test_samples_depend_only_on_the_seed_and_their_number():
    """Every choice gets the same draws; another seed gives other draws, in range."""
    samples = {'count': 3, 'fields': [{'field': 'arm.initial_positions[1]', 'name': 'q1',
                                       'uniform': [-0.5, 0.5]}]}
    axes = [{'name': 'law', 'choices': {'a': {}, 'b': {'duration_s': 0.3}}}]
    spec = _spec(axes=axes, samples=samples, seed=4)
    draws = [(p.columns['law'], p.sample, p.columns['q1']) for p in spec.points]
    first = [q for law, _, q in draws if law == 'a']
    assert first == [q for law, _, q in draws if law == 'b']
    assert len(set(first)) == 3 and all(-0.5 <= q <= 0.5 for q in first)
    other = _spec(axes=axes, samples=samples, seed=5)
    assert [p.columns['q1'] for p in other.points][:3] != first


@pytest.mark.parametrize('values, field', [
    ({'axes': [{'field': 'servo.gains.W', 'values': [1]}] * 1, 'budget': {'max_runs': 0}},
     'budget.max_runs'),
    ({'axes': [{'field': 'arm.initial_positions[1]', 'linspace': [0, 1, 30]}],
      'budget': {'max_runs': 20}}, 'budget.max_runs'),
    ({'axes': [{'field': 'arm..x', 'values': [1]}]}, 'axes[0]'),
    ({'axes': [{'field': 'servo.gains.W', 'values': [1], 'linspace': [0, 1, 2]}]}, 'axes[0]'),
    ({'axes': [{'field': 'servo.gains.W', 'mode': 'double', 'values': [1]}]}, 'axes[0].mode'),
    ({'axes': [{'name': 'point', 'choices': {'a': {}}}]}, 'axes'),
    ({'colour': 'red'}, 'colour'),
    ({'base': 'no_such_scenario.yaml'}, 'base'),
    ({'samples': {'count': 2, 'fields': [{'field': 'x', 'uniform': [1.0, 0.0]}]}},
     'samples.fields[0].uniform'),
    ({'analysis': {'kind': 'heat'}}, 'analysis.kind'),
])
def test_bad_sweep_files_are_refused_naming_the_field(values, field):
    """Every bad entry is a field error naming it, at configuration time."""
    with pytest.raises((ConfigError, ConfigTypeError)) as error:
        _spec(**values)
    assert str(error.value.field) == field


def test_a_point_the_scenario_reader_refuses_is_named_before_any_run(tmp_path):
    """A point whose scenario is invalid names points[i] and the scenario's field."""
    spec = _spec(axes=[{'field': 'period_s', 'values': [0.001, -1.0]}])
    with pytest.raises(ConfigError) as error:
        point_scenarios(spec, str(tmp_path))
    assert str(error.value.field) == 'points[1].period_s'


def test_a_plant_mass_scale_is_a_model_error_the_servo_does_not_know(tmp_path):
    """plant.mass_scale.link3 scales the plant URDF's link3 mass and inertia, not the model's."""
    spec = _spec(axes=[{'field': 'plant.mass_scale.link3', 'values': [1.2]}])
    tasks, _ = point_scenarios(spec, str(tmp_path))
    scenario = Scenario.from_file(tasks[0]['scenario_path'])
    nominal = Scenario.from_file(spec.base_path)
    assert scenario.plant_urdf_path != scenario.urdf_path
    np.testing.assert_array_equal(scenario.model.body_masses, nominal.model.body_masses)

    def inertial(path, link):
        element = ElementTree.parse(path).getroot().find(f"link[@name='{link}']/inertial")
        return (float(element.find('mass').get('value')),
                float(element.find('inertia').get('izz')))

    scaled, base = inertial(scenario.plant_urdf_path, 'link3'), inertial(scenario.urdf_path,
                                                                         'link3')
    assert scaled == pytest.approx((1.2 * base[0], 1.2 * base[1]), rel=1e-12)
    assert inertial(scenario.plant_urdf_path, 'link2') == inertial(scenario.urdf_path, 'link2')
    with pytest.raises(ConfigError) as error:
        point_scenarios(_spec(axes=[{'field': 'plant.mass_scale.link9', 'values': [1.2]}]),
                        str(tmp_path / 'other'))
    assert str(error.value.field) == 'plant.mass_scale.link9'
