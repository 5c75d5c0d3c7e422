"""Tests of takegaki_control.analysis.metrics on hand-built time series."""

import json

import numpy as np
import pytest

from takegaki_control.analysis import (compute_metrics, evaluate_criteria, lyapunov_max_increase,
                                       metric_value, RUN_METRICS, settling_time, TimeSeries)
from takegaki_control.analysis.metrics import check_criterion_key
from takegaki_control.errors import ConfigError

T = np.arange(0.0, 2.001, 0.001)


def _series(y, y_ref, **columns):
    y = np.column_stack(y)
    y_ref = np.column_stack(y_ref)
    names = ('a', 'b')[:y.shape[1]]
    return TimeSeries(dict(t_s=T[:len(y)], y=y, y_ref=y_ref, **columns), names, ('j1',),
                      {'period_s': 0.001})


def _step_response(delta=1.0, overshoot=0.1):
    """A second-order-like step: y rises to delta, overshoots by overshoot*delta, settles."""
    unit = 1.0 - np.exp(-3.0 * T) * np.cos(2.0 * np.pi * T)
    peak = np.max(unit - 1.0)
    unit = 1.0 + (unit - 1.0) * np.where(unit > 1.0, overshoot / peak, 1.0)
    return delta * unit, np.full_like(T, delta)


def test_step_metrics():
    """rms, max, final error, overshoot of a hand-made step response match direct formulas."""
    y, ref = _step_response(1.0, 0.1)
    metrics = compute_metrics(_series([y], [ref]))['components']['a']
    error = y - ref
    assert metrics['rms_error'] == pytest.approx(np.sqrt(np.mean(error ** 2)))
    assert metrics['max_error'] == pytest.approx(1.0)
    assert metrics['final_error'] == pytest.approx(abs(error[-1]))
    assert metrics['overshoot'] == pytest.approx(0.1)


def test_overshoot_follows_the_direction_of_motion():
    """A downward move overshoots when y goes below the target; Δy is taken from y(0)."""
    y, ref = _step_response(-0.5, 0.2)
    metrics = compute_metrics(_series([y], [ref]))['components']['a']
    assert metrics['overshoot'] == pytest.approx(0.2)
    undershooting = compute_metrics(_series([np.minimum(-y, 0.5)], [-ref]))['components']['a']
    assert undershooting['overshoot'] == 0.0


def test_overshoot_of_a_wrapped_angle_is_taken_on_the_reference_branch():
    """A periodic phi recorded wrapped to (-pi, pi] overshoots an unwrapped final reference."""
    turn = np.minimum(T / 1.5, 1.0) * 2.0 * np.pi + np.pi
    y_unwrapped = turn + 0.032 * 2.0 * np.pi * np.exp(-((T - 1.7) / 0.1) ** 2)
    wrapped = np.remainder(y_unwrapped + np.pi, 2.0 * np.pi) - np.pi
    columns = {'t_s': T, 'y': wrapped[:, None], 'y_ref': turn[:, None]}
    series = TimeSeries(columns, ('phi',), ('j1',),
                        {'period_s': 0.001, 'periodic_components': ['phi']})
    metrics = compute_metrics(series)['components']['phi']
    assert metrics['overshoot'] == pytest.approx(0.032, rel=1e-3)
    assert metrics['max_error'] == pytest.approx(0.032 * 2.0 * np.pi, rel=1e-3)


def test_non_finite_samples_do_not_hide_overshoot_or_count_as_settled():
    """A NaN in y gives a null overshoot and never counts as inside the settling band."""
    y = np.array([0.0, 0.5, 1.2, 1.0, 1.0, np.nan, 1.0])
    metrics = compute_metrics(_series([y], [np.ones_like(y)]))['components']['a']
    assert metrics['overshoot'] is None
    assert metrics['settling_time_s'] == pytest.approx(T[6])
    assert metrics['max_error'] is None


def test_empty_series_gives_null_metrics():
    """A series without samples gives null component metrics, not an exception."""
    metrics = compute_metrics(_series([np.zeros(0)], [np.zeros(0)]))['components']['a']
    assert set(metrics.values()) == {None}


def test_held_component_has_no_overshoot():
    """With |Δy| <= tolerance the overshoot is undefined (None) and the band is the tolerance."""
    y = 1e-4 * np.sin(10 * T)
    metrics = compute_metrics(_series([y], [np.zeros_like(T)]))['components']['a']
    assert metrics['overshoot'] is None
    assert metrics['settling_time_s'] == 0.0
    big = compute_metrics(_series([y], [np.zeros_like(T)]), tolerance=1e-5)['components']['a']
    assert big['settling_time_s'] is None  # still leaving the 1e-5 band at the end


def test_settling_time_definition():
    """The sample after the last one outside max(2 % |Δy|, tolerance); 0 never out; None at end."""
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    assert settling_time(t, np.array([1.0, 0.5, 0.03, 0.01, 0.0]), 0.02) == 3.0
    assert settling_time(t, np.zeros(5), 0.02) == 0.0
    assert settling_time(t, np.array([0.0, 0.0, 0.0, 0.0, 0.5]), 0.02) is None
    y = np.where(T < 1.0, T, 1.0)
    ref = np.ones_like(T)
    metrics = compute_metrics(_series([y], [ref]), tolerance=1e-6)['components']['a']
    assert metrics['settling_time_s'] == pytest.approx(0.981, abs=1e-9)  # |e| <= 0.02 from 0.98


def test_tolerance_per_component():
    """A tolerance mapping sets each component's settling band floor."""
    y = [np.full_like(T, 0.01), np.full_like(T, 0.01)]
    ref = [np.zeros_like(T), np.zeros_like(T)]
    metrics = compute_metrics(_series(y, ref), tolerance={'a': 0.1, 'b': 1e-3})['components']
    assert metrics['a']['settling_time_s'] == 0.0
    assert metrics['b']['settling_time_s'] is None


def test_lyapunov_max_increase():
    """max_t H(t) - min_{s<=t} H(s): the largest rise after any dip; 0 for monotone H."""
    assert lyapunov_max_increase([3.0, 2.0, 2.5, 1.0, 1.2]) == pytest.approx(0.5)
    assert lyapunov_max_increase([3.0, 2.0, 1.0]) == 0.0
    assert lyapunov_max_increase([1.0, np.nan, 2.0]) == pytest.approx(1.0)
    assert lyapunov_max_increase([np.nan]) is None


def test_run_metrics():
    """Saturation fraction, latency percentiles, missed cycles, max torque, finiteness."""
    count = T.size
    saturated = np.zeros((count, 1), dtype=bool)
    saturated[:count // 4] = True
    latency = np.full(count, 1e-4)
    latency[:10] = 2e-3
    series = _series([T], [T], saturated=saturated, cycle_latency_s=latency,
                     torque=np.column_stack([np.linspace(-3, 1, count)]),
                     lyapunov=np.linspace(1.0, 0.0, count))
    run = compute_metrics(series)['run']
    assert run['duration_s'] == pytest.approx(2.0)
    assert run['effort_saturation_fraction'] == pytest.approx((count // 4) / count)
    assert run['cycle']['p50_s'] == pytest.approx(1e-4)
    assert run['cycle']['max_s'] == pytest.approx(2e-3)
    assert run['missed_cycles'] == 10
    assert run['max_abs_torque_nm'] == pytest.approx(3.0)
    assert run['lyapunov_max_increase'] == 0.0
    assert run['finite'] is True
    assert run['adaptive_change']['K1'] == {'absolute': None, 'relative': None}
    missed = np.zeros(count, dtype=bool)
    missed[5] = True
    assert compute_metrics(_series([T], [T], missed=missed))['run']['missed_cycles'] == 1
    json.dumps(compute_metrics(series), allow_nan=False)


def test_missing_columns_give_none():
    """Metrics the series cannot give are None (JSON null), not errors."""
    run = compute_metrics(_series([T], [T]))['run']
    assert run['effort_saturation_fraction'] is None
    assert run['lyapunov_max_increase'] is None
    assert run['cycle'] == {'p50_s': None, 'p99_s': None, 'max_s': None}
    assert run['missed_cycles'] is None


def test_adaptive_change():
    """Absolute change max_t ||K(t) - K(0)||_F and relative to ||K(0)||_F (None from zero)."""
    count = T.size
    k1 = np.repeat(np.eye(2)[None] * 2.0, count, axis=0)
    k1[-1, 0, 0] = 2.02
    k3 = np.zeros((count, 2, 2))
    k3[-1, 1, 1] = 0.5
    series = _series([T, T], [T, T], K1=k1, K3=k3)
    change = compute_metrics(series)['run']['adaptive_change']
    assert change['K1']['absolute'] == pytest.approx(0.02)
    assert change['K1']['relative'] == pytest.approx(0.02 / np.sqrt(8.0))
    assert change['K3'] == {'absolute': pytest.approx(0.5), 'relative': None}


def test_window_uses_the_whole_run_for_the_move():
    """A window restricts the statistics; Δy (for overshoot and the band) stays the run's."""
    y, ref = _step_response(1.0, 0.1)
    series = _series([y], [ref])
    late = compute_metrics(series, window_s=(1.0, 2.0))['components']['a']
    whole = compute_metrics(series)['components']['a']
    assert late['max_error'] < whole['max_error']
    assert late['overshoot'] <= whole['overshoot']
    assert compute_metrics(series, window_s=(1.0, 2.0))['run']['duration_s'] == pytest.approx(1.0)


def test_criteria_evaluation():
    """Bounds pass and fail as given; '*' expands; compare./ratio. look into the comparison."""
    metrics = {'components': {'a': {'rms_error': 1.0, 'overshoot': None},
                              'b': {'rms_error': 2.0, 'overshoot': 0.1}},
               'run': {'cycle': {'p99_s': 1e-4}, 'lyapunov_max_increase': 0.0},
               'compare': {'components': {'a': {'rms_error': 5.0}, 'b': {'rms_error': 2.0}},
                           'run': {}}}
    criteria = {'*.rms_error': {'max': 1.5}, 'cycle.p99_s': {'max': 1e-3},
                'ratio.a.rms_error': {'min': 4.0}, 'compare.b.rms_error': {'min': 2.0},
                'a.overshoot': {'max': 1.0}}
    result = evaluate_criteria(metrics, criteria, ('a', 'b'))
    passed = {key: value['passed'] for key, value in result['criteria'].items()}
    assert passed == {'a.rms_error': True, 'b.rms_error': False, 'cycle.p99_s': True,
                      'ratio.a.rms_error': True, 'compare.b.rms_error': True,
                      'a.overshoot': False}
    assert result['passed'] is False
    assert metric_value(metrics, 'ratio.a.rms_error') == 5.0
    assert metric_value(metrics, 'ratio.b.overshoot') is None
    assert metric_value(metrics, 'missed_cycles') is None


def test_criterion_keys():
    """Criterion keys must name a metric; every run metric is a valid key."""
    for key in RUN_METRICS:
        check_criterion_key('k', key, ('a',))
    for key in ('a.rms_error', '*.overshoot', 'compare.a.max_error', 'ratio.*.rms_error',
                'ratio.cycle.p99_s'):
        check_criterion_key('k', key, ('a',))
    for key in ('a.bogus', 'b.rms_error', 'bogus', 'cycle', 'compare.bogus',
                'ratio.ratio.a.rms_error', 'compare.compare.a.max_error'):
        with pytest.raises(ConfigError):
            check_criterion_key('k', key, ('a',))
