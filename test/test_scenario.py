"""Tests of takegaki_control.runners.scenario: the scenario YAML schema and its validation."""

import copy
import glob
import os

import numpy as np
import pytest

from takegaki_control.errors import ConfigError, ConfigTypeError
from takegaki_control.runners.scenario import (absolute_to_joint, deep_merge, joint_to_absolute,
                                               parallel_runs, Scenario)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIO_FILES = sorted(glob.glob(os.path.join(ROOT, 'config', 'scenarios', '*.yaml')))
THETA4 = {'name': 'theta4', 'weights': {'joint2': 1, 'joint3': 1, 'joint4': 1}}
SI_SYSTEM = ['x', 'y', 'z', THETA4]
MINIMAL = {
    'name': 'minimal',
    'arm': {'urdf': 'si_4dof.urdf', 'initial_positions': [0.0, -0.3, 1.2, 1.57],
            'initial_positions_frame': 'absolute'},
    'servo': {'system': SI_SYSTEM, 'gains': {'W': [30, 30, 30, 5], 'Q2': [15, 20, 15, 5]},
              'reference': {'kind': 'step', 'delta': [0.1, 0.0, 0.0, 0.0]}},
    'duration_s': 1.0,
}


def _with(**changes):
    values = copy.deepcopy(MINIMAL)
    return deep_merge(values, changes)


def _field_of(values):
    with pytest.raises((ConfigError, ConfigTypeError)) as caught:
        Scenario.from_dict(values)
    return caught.value.field


def test_every_shipped_scenario_loads():
    """Every config/scenarios/*.yaml validates, is named after its file and has criteria."""
    assert len(SCENARIO_FILES) >= 12
    for path in SCENARIO_FILES:
        scenario = Scenario.from_file(path)
        assert scenario.name == os.path.splitext(os.path.basename(path))[0]
        assert scenario.pass_criteria, path
        # S.I (§6.2) rows on the 4-DOF arm, experiments (§7.4) on the 6-DOF one
        assert scenario.model.dof == (6 if scenario.name.startswith('fig7_') else 4)
        if scenario.compare is not None:
            assert scenario.compared().name == f'{scenario.name}.{scenario.compare_label}'


def test_shipped_scenarios_cover_every_si_row():
    """SPEC §2.6: a scenario for each S.I row (6-2 … 6-13, with 6-7 at r = 0.15 and 0.35 m)."""
    names = {os.path.splitext(os.path.basename(p))[0] for p in SCENARIO_FILES}
    for row in ('6_2', '6_3', '6_4', '6_5', '6_6', '6_7', '6_7_r015', '6_7_r035', '6_10',
                '6_11', '6_12', '6_13'):
        assert f'fig{row}' in names


def test_defaults():
    """Defaults: 1 ms period, 1 ms physics step, no delay, ideal devices, no events."""
    scenario = Scenario.from_dict(MINIMAL)
    assert scenario.period_s == 1e-3 and scenario.physics_step_s == 1e-3
    assert scenario.computation_delay_cycles == 0
    assert scenario.crank is None
    assert len(scenario.events) == 0
    assert not scenario.devices.enabled('amplifier')
    assert scenario.cycles == 1000
    assert scenario.component_names == ('x', 'y', 'z', 'theta4')
    assert scenario.analysis == {'tolerance': 1e-3, 'figures': True, 'save_series': True}


def test_absolute_initial_positions_are_converted_to_joint_angles():
    """S.I: theta = (0, -0.3, 1.2, 1.57) gives q = (0, -0.3, 1.5, 0.37); round trip exact."""
    scenario = Scenario.from_dict(MINIMAL)
    np.testing.assert_allclose(scenario.initial_positions, [0.0, -0.3, 1.5, 0.37], atol=1e-15)
    np.testing.assert_allclose(joint_to_absolute(scenario.model, scenario.initial_positions),
                               [0.0, -0.3, 1.2, 1.57], atol=1e-15)
    assert parallel_runs(scenario.model) == [(0, 1.0), (1, 1.0), (1, 1.0), (1, 1.0)]
    q = np.array([0.1, 0.2, 0.3, 0.4])
    np.testing.assert_allclose(absolute_to_joint(scenario.model,
                                                 joint_to_absolute(scenario.model, q)), q)


@pytest.mark.parametrize('values, field', [
    (_with(bogus=1), 'scenario.bogus'),
    (_with(arm={'colour': 'red'}), 'arm.colour'),
    (_with(servo={'gains': {'X': [1, 2, 3, 4]}}), 'servo.gains.X'),
    (_with(servo={'gains': {'W': [1, 2, 3]}}), 'servo.gains.W'),
    (_with(servo={'reference': {'kind': 'zigzag'}}), 'servo.reference.kind'),
    (_with(servo={'reference': {'duration': 2}}), 'servo.reference.duration'),
    (_with(servo={'system': ['x', 'bogus']}), 'servo.system'),
    (_with(servo={'system': [{'name': 'c', 'type': 'measured_crank', 'radius_m': -1}]}),
     'servo.system.crank_radius_m'),
    (_with(servo={'velocity': {'source': 'psychic'}}), 'servo.velocity.source'),
    (_with(period_s='fast'), 'period_s'),
    (_with(period_s=-1.0), 'period_s'),
    (_with(physics_step_s=0.01), 'physics_step_s'),
    (_with(duration_s=None), 'duration_s'),
    (_with(computation_delay_cycles=1.5), 'computation_delay_cycles'),
    (_with(computation_delay_cycles=-1), 'computation_delay_cycles'),
    (_with(arm={'initial_positions': [0.0, 1.0]}), 'arm.initial_positions'),
    (_with(arm={'initial_positions_frame': 'polar'}), 'arm.initial_positions_frame'),
    (_with(arm={'urdf': 'no_such_arm.urdf'}), 'arm.urdf'),
    (_with(arm={'tip_link': 'no_such_link'}), 'arm.urdf'),
    (_with(name=''), 'name'),
    (_with(description=3), 'description'),
    (_with(devices={'amplifier': {'current_limit_a': -1.0}}), 'devices.amplifier.current_limit_a'),
    (_with(devices={'laser': {}}), 'devices.laser'),
    (_with(events=[{'type': 'payload', 'time_s': 0.0, 'link': 'link4'}]), 'events[0].mass_kg'),
    (_with(events=[{'type': 'anvil'}]), 'events[0].type'),
    (_with(crank={'radius_m': 'big'}), 'crank.radius_m'),
    (_with(crank={'grip': 'glue'}), 'crank.grip'),
    (_with(crank={'spin': 1}), 'crank.spin'),
    (_with(sensors=[]), 'scenario.sensors'),
    (_with(pass_criteria={'x.bogus': {'max': 1}}), 'pass_criteria.x.bogus'),
    (_with(pass_criteria={'q9.rms_error': {'max': 1}}), 'pass_criteria.q9.rms_error'),
    (_with(pass_criteria={'x.rms_error': {'below': 1}}), 'pass_criteria.x.rms_error.below'),
    (_with(pass_criteria={'x.rms_error': {'max': True}}), 'pass_criteria.x.rms_error.max'),
    (_with(pass_criteria={'x.rms_error': {}}), 'pass_criteria.x.rms_error'),
    (_with(pass_criteria=[1]), 'pass_criteria'),
    (_with(analysis={'tolerance': {'q9': 0.1}}), 'analysis.tolerance.q9'),
    (_with(analysis={'figures': 'yes'}), 'analysis.figures'),
    (_with(compare={'servo': {'gains': {'W': 'stiff'}}}), 'compare.servo.gains.W'),
    (_with(compare={'name': 'other'}), 'compare.name'),
    (_with(compare={'pass_criteria': {'ratio.x.rms_error': {'min': 1}}}),
     'compare.pass_criteria.ratio.x.rms_error'),
])
def test_invalid_fields_are_named(values, field):
    """Unknown or ill-typed keys raise a ConfigError/ConfigTypeError naming the dotted field."""
    assert _field_of(values) == field


def test_error_messages_name_the_field():
    """The error text starts with the field, so a user sees what to fix."""
    with pytest.raises(ConfigError, match=r'^compare\.servo\.gains\.W'):
        Scenario.from_dict(_with(compare={'servo': {'gains': {'W': [-1, 0, 0, 0]}}}))


def test_measured_crank_component_needs_a_crank():
    """A measured_crank component without the crank enabled is rejected (field 'crank')."""
    system = ['r', {'name': 'phi', 'type': 'measured_crank', 'radius_m': 0.2}, 'z',
              SI_SYSTEM[3]]
    values = _with(servo={'system': system})
    assert _field_of(values) == 'crank'


def test_crank_section():
    """crank: enabled false drops it; values are checked and passed through."""
    assert Scenario.from_dict(_with(crank={'enabled': False, 'radius_m': 0.2})).crank is None
    crank = Scenario.from_dict(_with(crank={'radius_m': 0.175, 'grip': 'point',
                                            'centre_world': [0.5, 0.0, -0.7]})).crank
    assert crank == {'radius_m': 0.175, 'grip': 'point', 'centre_world': [0.5, 0.0, -0.7]}


def test_pass_criteria_keys():
    """Criteria keys: component metrics, '*', run metrics, compare. and ratio. prefixes."""
    criteria = {'x.rms_error': {'max': 1}, '*.final_error': {'max': 1e-3},
                'cycle.p99_s': {'max': 1e-3}, 'adaptive_change.K1.relative': {'max': 0.1},
                'compare.z.overshoot': {'min': 0.0}, 'ratio.z.rms_error': {'min': 2, 'max': 9},
                'lyapunov_max_increase': {'max': 0}}
    scenario = Scenario.from_dict(_with(pass_criteria=criteria))
    assert scenario.pass_criteria['ratio.z.rms_error'] == {'min': 2.0, 'max': 9.0}


def test_compare_section_makes_the_comparison_run():
    """compare: overrides are deep-merged; None removes a key; the label names the run."""
    values = _with(servo={'adaptive': {'K1': 15, 'K2': 20, 'K3': -1, 'gamma': [30, 30, 20, 1],
                                       'alpha': 10, 'beta': 10}},
                   compare={'label': 'fixed', 'servo': {'adaptive': {'gamma': [0, 0, 0, 0]}},
                            'pass_criteria': {'x.final_error': {'max': 1}}},
                   pass_criteria={'x.rms_error': {'max': 1}})
    values['servo'].pop('gains')
    scenario = Scenario.from_dict(values)
    fixed = scenario.compared()
    assert fixed.name == 'minimal.fixed' and scenario.compare_label == 'fixed'
    np.testing.assert_array_equal(fixed.servo.adaptive.gamma_beta, 0.0)
    np.testing.assert_array_equal(fixed.servo.adaptive.K1, 15.0 * np.eye(4))
    assert fixed.compare is None
    assert set(fixed.pass_criteria) == {'x.final_error'}
    plain = scenario.variant({'servo': {'adaptive': None, 'gains': {'W': 30}}, 'compare': None})
    assert plain.servo.adaptive is None and plain.compare is None
    assert Scenario.from_dict(MINIMAL).compared() is None


def test_from_file_and_relative_urdf(tmp_path):
    """A file loads; a URDF path relative to the file is found; YAML errors are ConfigErrors."""
    import shutil

    import yaml

    shutil.copy(os.path.join(ROOT, 'config', 'urdf', 'si_4dof.urdf'), tmp_path / 'arm.urdf')
    values = _with(arm={'urdf': 'arm.urdf'})
    path = tmp_path / 'scenario.yaml'
    path.write_text(yaml.safe_dump(values))
    scenario = Scenario.from_file(str(path))
    assert scenario.urdf_path == str(tmp_path / 'arm.urdf')
    assert scenario.source_path == str(path)
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: [unclosed\n')
    with pytest.raises(ConfigError) as caught:
        Scenario.from_file(str(bad))
    assert caught.value.field == 'scenario'
    with pytest.raises(ConfigError):
        Scenario.from_file(str(tmp_path / 'missing.yaml'))
    with pytest.raises(ConfigTypeError):
        Scenario.from_dict(['not', 'a', 'mapping'])


def test_deep_merge():
    """Mappings merge recursively, other values replace, None deletes; inputs untouched."""
    base = {'a': {'b': 1, 'c': [1, 2]}, 'd': 4}
    merged = deep_merge(base, {'a': {'c': [3], 'e': 5}, 'd': None})
    assert merged == {'a': {'b': 1, 'c': [3], 'e': 5}}
    assert base == {'a': {'b': 1, 'c': [1, 2]}, 'd': 4}
