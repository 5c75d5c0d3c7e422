"""Tests of takegaki_control.analysis.time_series: building, checking, saving, loading."""

import numpy as np
import pytest

from takegaki_control.analysis import TimeSeries, TimeSeriesBuilder
from takegaki_control.errors import InputError

NAMES = ('x', 'z')
JOINTS = ('j1', 'j2', 'j3')


def _row(k):
    return {'t_s': 0.01 * k, 'y': np.array([k, -k], dtype=float), 'q': np.full(3, 0.1 * k),
            'saturated': np.array([k % 2 == 0, False, True]), 'K1': np.eye(2) * k,
            'lyapunov': 1.0 / (k + 1)}


def test_rows_become_columns():
    """Per-cycle dict rows stack into (N, ...) columns of the documented shapes and dtypes."""
    series = TimeSeries.from_rows([_row(k) for k in range(5)], NAMES, JOINTS, {'period_s': 0.01})
    assert len(series) == 5
    assert series['y'].shape == (5, 2) and series['q'].shape == (5, 3)
    assert series['K1'].shape == (5, 2, 2)
    assert series['saturated'].dtype == np.bool_
    np.testing.assert_allclose(series.t_s, 0.01 * np.arange(5))
    assert series.component_index('z') == 1
    assert 'y' in series and 'torque' not in series
    assert series.get('torque') is None
    assert series.metadata == {'period_s': 0.01}


def test_missing_entries_are_filled():
    """A column absent from some rows is NaN there (False if boolean); columns may start late."""
    builder = TimeSeriesBuilder(NAMES, JOINTS)
    builder.append({'t_s': 0.0, 'y': np.zeros(2)})
    builder.append({'t_s': 0.1, 'crank_angle': 0.5, 'missed': True})
    builder.append({'t_s': 0.2, 'y': np.ones(2), 'custom': 7.0})
    series = builder.build()
    assert np.all(np.isnan(series['y'][1]))
    np.testing.assert_array_equal(series['y'][2], [1.0, 1.0])
    assert np.isnan(series['crank_angle'][0]) and series['crank_angle'][1] == 0.5
    np.testing.assert_array_equal(series['missed'], [False, True, False])
    assert np.isnan(series['custom'][0]) and series['custom'][2] == 7.0


def test_save_and_load_round_trip(tmp_path):
    """save() then load() returns identical columns, names and metadata (no pickles)."""
    series = TimeSeries.from_rows([_row(k) for k in range(4)], NAMES, JOINTS,
                                  {'scenario': 'demo', 'units': {'x': 'm'}})
    path = tmp_path / 'series.npz'
    series.save(str(path))
    loaded = TimeSeries.load(str(path))
    assert loaded.component_names == NAMES and loaded.joint_names == JOINTS
    assert loaded.metadata == {'scenario': 'demo', 'units': {'x': 'm'}}
    assert loaded.columns == series.columns
    for name in series.columns:
        np.testing.assert_array_equal(loaded[name], series[name])
    np.savez(str(tmp_path / 'other.npz'), a=np.zeros(2))
    with pytest.raises(InputError):
        TimeSeries.load(str(tmp_path / 'other.npz'))


def test_window():
    """window() keeps the samples in [start, end] of every column."""
    series = TimeSeries.from_rows([_row(k) for k in range(10)], NAMES, JOINTS)
    part = series.window(0.02, 0.05)
    np.testing.assert_allclose(part.t_s, [0.02, 0.03, 0.04, 0.05])
    np.testing.assert_array_equal(part['y'][:, 0], [2, 3, 4, 5])


@pytest.mark.parametrize('columns, field', [
    ({'y': np.zeros((3, 2))}, 'series.t_s'),
    ({'t_s': [0.0, 0.2, 0.1]}, 'series.t_s'),
    ({'t_s': [0.0, 0.1], 'y': np.zeros((2, 3))}, 'series.y'),
    ({'t_s': [0.0, 0.1], 'q': np.zeros((3, 3))}, 'series.q'),
    ({'t_s': [0.0, 0.1], 'custom': np.zeros(5)}, 'series.custom'),
])
def test_invalid_columns_are_rejected(columns, field):
    """Missing or decreasing times and mis-shaped columns raise InputError naming the column."""
    with pytest.raises(InputError) as caught:
        TimeSeries(columns, NAMES, JOINTS)
    assert caught.value.field == field


def test_builder_rejects_rows_without_time():
    """Rows must be mappings with t_s; an unknown column name is an error on lookup."""
    builder = TimeSeriesBuilder(NAMES)
    with pytest.raises(InputError):
        builder.append({'y': np.zeros(2)})
    with pytest.raises(InputError):
        builder.append([0.0])
    builder.append({'t_s': 0.0})
    with pytest.raises(InputError):
        builder.build()['nothing']


def test_task_error_wraps_periodic_components_without_an_error_column():
    """Without an error column, periodic components' y - y_ref is taken modulo 2 pi."""
    import math
    series = TimeSeries.from_rows(
        [{'t_s': 0.0, 'y': [3.1, 1.0], 'y_ref': [-3.1, 0.5]}], ['phi', 'x'],
        metadata={'periodic_components': ['phi']})
    error = series.task_error()
    assert error[0, 0] == pytest.approx(6.2 - 2 * math.pi)
    assert error[0, 1] == pytest.approx(0.5)
