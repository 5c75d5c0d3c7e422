"""Tests of takegaki_control.analysis.run_outputs without a scenario (the bag-replay use)."""

import json

import numpy as np

from takegaki_control.analysis import TimeSeriesBuilder, write_run_outputs


def _series(offset=0.0):
    builder = TimeSeriesBuilder(('x',), ('j1',), {'scenario': 'replayed', 'period_s': 0.01})
    for k in range(200):
        t = 0.01 * k
        builder.append({'t_s': t, 'y': np.array([1.0 - np.exp(-3.0 * t) + offset]),
                        'y_ref': np.array([1.0]), 'torque': np.array([0.1]),
                        'saturated': np.array([False]), 'cycle_latency_s': 2e-4,
                        'lyapunov': float(np.exp(-t))})
    return builder.build()


def test_outputs_without_a_scenario(tmp_path):
    """Defaults: metrics named from the series metadata, no criteria (pass), all files written."""
    metrics = write_run_outputs(_series(), str(tmp_path), compare_series=_series(0.01),
                                extra={'source': 'bag'})
    with open(tmp_path / 'metrics.json') as stream:
        assert json.load(stream) == metrics
    assert metrics['scenario']['name'] == 'replayed'
    assert metrics['pass'] == {'passed': True, 'criteria': {}}
    assert metrics['compare']['label'] == 'compare'
    assert metrics['run']['cycle']['p99_s'] == 2e-4
    assert metrics['run']['missed_cycles'] == 0
    assert metrics['source'] == 'bag'
    assert metrics['figures'] == ['summary.png', 'response.png', 'errors.png', 'torques.png',
                                  'lyapunov.png']
    for name in metrics['figures'] + ['series.npz', 'series_compare.npz']:
        assert (tmp_path / name).stat().st_size > 0
