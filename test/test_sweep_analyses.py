"""Tests of the sweep analyses: the 3.5 region inside the simulated one, gain map, robustness."""

import json

import pytest

from takegaki_control.certificates.gain_certificates import check_gains
from takegaki_control.sweeps import run_sweep, SweepSpec
from takegaki_control.sweeps.process_pool import ProcessPoolExecutor
from takegaki_control.sweeps.results_table import read_rows


def _roa_spec():
    """Fig. 6-2's gains, a 5 x 5 grid of starts across the certified region and past it."""
    spec = SweepSpec.from_file('roa_fig6_2.yaml')
    values = dict(spec.raw, name='roa_test', base=spec.base_path)
    values['axes'] = [{'field': 'arm.initial_positions[1]', 'name': 'theta2',
                       'linspace': [-1.1, 2.4, 5]},
                      {'field': 'arm.initial_positions[2]', 'name': 'theta3',
                       'linspace': [-1.5, 2.9, 5]}]
    values['budget'] = {'max_runs': 25}
    return SweepSpec.from_dict(values)


@pytest.fixture(scope='module')
def roa(tmp_path_factory):
    """Run the region-of-attraction sweep of ``_roa_spec`` once for this module."""
    out = tmp_path_factory.mktemp('roa')
    outcome = run_sweep(_roa_spec(), str(out), ProcessPoolExecutor(), progress=False)
    return out, outcome


def test_the_certified_region_lies_inside_the_simulated_region_of_convergence(roa):
    """Every start the 3.5 region {V0 < mu} holds stays in A and converges in simulation."""
    out, outcome = roa
    analysis = outcome.analysis
    assert analysis['points'] == 25
    assert analysis['certified_points'] >= 6              # the test looks inside the region
    assert analysis['certified_points'] < 25              # and past its boundary
    assert analysis['certified_not_staying_in_box'] == []
    assert analysis['certified_not_converged'] == []
    assert analysis['certified_points'] <= analysis['converged_points']
    assert analysis['certificate']['mu'] == pytest.approx(
        check_gains('fig6_2.yaml')['checks']['(3-34)']['mu'], rel=1e-12)
    assert (out / 'region_of_attraction.png').stat().st_size > 10000
    assert json.loads((out / 'analysis.json').read_text())['figure'] == \
        'region_of_attraction.png'


def test_the_region_analysis_counts_certified_starts_from_the_certificate(roa):
    """certified_points is the count of rows whose start V0 is below mu inside A."""
    from takegaki_control.runners.scenario import Scenario
    from takegaki_control.sweeps.roa_analysis import certified_region

    out, outcome = roa
    rows = read_rows(outcome.table_path)
    region, _, _ = certified_region(str(out / rows[0]['scenario']))
    starts = [Scenario.from_file(str(out / row['scenario'])).initial_positions for row in rows]
    inside = [bool(region.in_box(q) and region.potential(q) < region.mu) for q in starts]
    assert sum(inside) == outcome.analysis['certified_points']
    target = [row for row in rows if abs(row['theta2'] - 0.65) < 1e-9
              and abs(row['theta3'] - 0.7) < 1e-9]
    assert target and inside[rows.index(target[0])]        # the start next to the target


def test_the_gain_map_overlays_check_gains_verdicts_on_every_cell(tmp_path):
    """Each cell's (4-13) verdict is check-gains's on its scenario; (3-40) is n/a for (3-19)."""
    spec = SweepSpec.from_file('gain_map_fig6_5.yaml')
    values = dict(spec.raw, name='gain_test', base=spec.base_path,
                  overrides=dict(spec.raw['overrides'], duration_s=0.5))
    values['axes'] = [dict(axis, values=[0.5, 2.0]) for axis in spec.raw['axes']]
    outcome = run_sweep(SweepSpec.from_dict(values), str(tmp_path), ProcessPoolExecutor(),
                        progress=False)
    analysis = outcome.analysis
    assert analysis['points'] == 4
    rows = read_rows(outcome.table_path)
    for cell, row in zip(analysis['by_point'], rows):
        checks = check_gains(str(tmp_path / row['scenario']))['checks']
        assert cell['(4-13)'] == ('holds' if checks['(4-13)']['thesis_conditions']
                                  else 'fails')
        assert cell['(3-40)'] == 'n/a'
        assert cell['overshoot'] == max(row[f'{c}.overshoot'] for c in 'xyz')
    assert (tmp_path / 'gain_map.png').is_file()


def test_robustness_summarises_each_law_over_the_same_samples(tmp_path):
    """Both laws meet the same payloads and plant masses; per-law statistics and a figure."""
    spec = SweepSpec.from_file('robustness_fig6_13.yaml')
    values = dict(spec.raw, name='robust_test', base=spec.base_path,
                  overrides=dict(spec.raw['overrides'], duration_s=0.3),
                  samples=dict(spec.raw['samples'], count=2))
    outcome = run_sweep(SweepSpec.from_dict(values), str(tmp_path), ProcessPoolExecutor(),
                        progress=False)
    rows = read_rows(outcome.table_path)
    assert [row['law'] for row in rows] == ['fixed', 'fixed', 'adaptive', 'adaptive']
    assert [row['payload_kg'] for row in rows[:2]] == [row['payload_kg'] for row in rows[2:]]
    assert all(row['error'] is None for row in rows)
    statistics = outcome.analysis['statistics']
    assert set(statistics) == {'fixed', 'adaptive'}
    assert statistics['fixed']['z.rms_error']['max'] == max(
        row['z.rms_error'] for row in rows[:2])
    assert (tmp_path / 'robustness.png').is_file()
