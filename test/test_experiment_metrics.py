"""Tests of takegaki_control.analysis.experiment_metrics (the §7.4 experiment metrics)."""

import math

import numpy as np
import pytest

from takegaki_control.analysis.experiment_metrics import (
    crank_turn_time, EXPERIMENT_METRICS, experiment_metrics, POTENTIOMETER_STEP_RAD,
    reference_end_index, time_within)
from takegaki_control.analysis.metrics import (check_criterion_key, compute_metrics,
                                               evaluate_criteria)
from takegaki_control.analysis.time_series import TimeSeries
from takegaki_control.errors import ConfigError

JOINTS = ('joint1', 'joint2')


def _joint_series(q, y_ref, t_s, **columns):
    values = {'t_s': t_s, 'q': q, 'y': q, 'y_ref': y_ref}
    values.update(columns)
    return TimeSeries(values, JOINTS, JOINTS)


def test_time_within_is_the_time_after_the_last_sample_outside():
    """time_within: the time after the last sample outside the bound.

    time_within: 0 if never outside, the next sample's time after the last one outside, None
    if outside at the end; a NaN counts as outside.
    """
    t_s = np.arange(6) * 0.5
    assert time_within(t_s, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 1.0) == 0.0
    assert time_within(t_s, [3.0, 2.0, 0.5, 2.0, 0.5, 0.1], 1.0) == 2.0
    assert time_within(t_s, [0.0, 0.0, 0.0, 0.0, 0.0, 1.5], 1.0) is None
    assert time_within(t_s, [0.0, np.nan, 0.0, 0.0, 0.0, 0.0], 1.0) == 1.0


def test_crank_turn_time_interpolates_the_full_turn():
    """The crank turn time is interpolated to the full turn, either way.

    A crank turning at 0.5 rad/s (either way) turns once in 4 pi s, interpolated between
    samples; one that never turns fully has no turn time.
    """
    t_s = np.arange(0.0, 30.0, 0.7)
    assert crank_turn_time(t_s, 1.0 + 0.5 * t_s) == pytest.approx(4.0 * math.pi, rel=1e-12)
    assert crank_turn_time(t_s, -0.5 * t_s) == pytest.approx(4.0 * math.pi, rel=1e-12)
    assert crank_turn_time(t_s, 0.1 * t_s) is None


def test_crank_rate_smoothness_is_the_coefficient_of_variation_over_the_turn():
    """Crank-rate smoothness is std/mean of the differenced reading over the first turn.

    An even turn has CV 0 and min/mean 1; a rate w0 (1 + a sin(2 pi t / T)) over whole
    periods has CV a / sqrt(2) and min/mean 1 - a. The rate is the crank reading
    differenced (the thesis's measurement), whatever a true-rate column says: a series
    whose true rate is constant still shows the reading's variation.
    """
    t_s = np.linspace(0.0, 20.0, 20001)
    even = experiment_metrics(_joint_series(np.zeros((t_s.size, 2)), np.zeros((t_s.size, 2)),
                                            t_s, crank_angle=0.5 * t_s))
    assert even['crank_rate_cv'] == pytest.approx(0.0, abs=1e-9)
    assert even['crank_rate_min_over_mean'] == pytest.approx(1.0, abs=1e-9)
    assert even['crank_rate_mean_rad_s'] == pytest.approx(0.5)
    w0, a = 2.0 * math.pi / 10.0, 0.4  # one turn in 10 s, five modulation periods
    even_rate = np.full(t_s.size, w0)  # a true-rate column the metric must not use
    angle = w0 * (t_s - a * (np.cos(2.0 * math.pi * t_s / 2.0) - 1.0) * 2.0 / (2.0 * math.pi))
    uneven = experiment_metrics(_joint_series(np.zeros((t_s.size, 2)),
                                              np.zeros((t_s.size, 2)), t_s,
                                              crank_angle=angle, crank_rate_rad_s=even_rate))
    assert uneven['crank_turn_time_s'] == pytest.approx(10.0, abs=1e-3)
    assert uneven['crank_rate_cv'] == pytest.approx(a / math.sqrt(2.0), rel=1e-3)
    assert uneven['crank_rate_min_over_mean'] == pytest.approx(1.0 - a, rel=1e-3)


def test_joint_metrics_use_the_true_error_in_potentiometer_steps():
    """Joint metrics use the true joint error, in potentiometer steps.

    For a joint system the band is 2 pi/2048 rad on q - y_ref (not on the readings y); a
    non-joint system has no joint metrics.
    """
    t_s = np.arange(5) * 1.0
    y_ref = np.zeros((5, 2))
    q = np.zeros((5, 2))
    q[:, 1] = np.array([10.0, 5.0, 3.0, 1.5, 1.0]) * POTENTIOMETER_STEP_RAD
    series = _joint_series(q, y_ref, t_s)
    metrics = experiment_metrics(series)
    assert metrics['joint_time_within_2_steps_s'] == 3.0
    assert metrics['joint_final_error_steps'] == pytest.approx(1.0)
    # Readings far off do not matter: the metric is on the true q.
    noisy = TimeSeries({'t_s': t_s, 'q': q, 'y': q + 1.0, 'y_ref': y_ref}, JOINTS, JOINTS)
    assert experiment_metrics(noisy)['joint_final_error_steps'] == pytest.approx(1.0)
    task = TimeSeries({'t_s': t_s, 'q': q, 'y': q, 'y_ref': y_ref}, ('x', 'z'), JOINTS)
    assert experiment_metrics(task)['joint_time_within_2_steps_s'] is None


def test_hand_time_within_bands_use_the_norm_of_the_hand_errors():
    """The hand bands are on |(e_x, e_z)| of the servo's hand components: 0.5 mm and 2 mm."""
    t_s = np.arange(5) * 0.25
    error = np.zeros((5, 3))
    error[:, 0] = [3e-3, 1.5e-3, 1e-3, 0.3e-3, 0.1e-3]
    error[:, 1] = [0.0, 1.5e-3, 0.2e-3, 0.3e-3, 0.1e-3]
    series = TimeSeries({'t_s': t_s, 'y': error, 'y_ref': np.zeros((5, 3)), 'error': error},
                        ('x', 'z', 'e2x'))
    metrics = experiment_metrics(series)
    assert metrics['hand_time_within_2mm_s'] == 0.5     # |e| = 2.12 mm at t = 0.25 s
    assert metrics['hand_time_within_0_5mm_s'] == 0.75
    joint = _joint_series(np.zeros((5, 2)), np.zeros((5, 2)), t_s)
    assert experiment_metrics(joint)['hand_time_within_2mm_s'] is None


def test_handle_force_saturation_and_reference_end():
    """Handle force, saturation fractions and the end of the reference.

    Handle force max/RMS of |F|; saturation per (cycle, joint) and its worst joint; the
    reference ends at the first sample from which y_ref stays constant.
    """
    t_s = np.arange(4) * 0.1
    force = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    saturated = np.array([[False, False], [True, False], [True, True], [False, False]])
    y_ref = np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.1], [0.2, 0.1]])
    q = y_ref + np.array([0.0, 0.05])
    metrics = experiment_metrics(_joint_series(q, y_ref, t_s, handle_force_n=force,
                                               saturated=saturated))
    assert metrics['handle_force_max_n'] == pytest.approx(5.0)
    assert metrics['handle_force_rms_n'] == pytest.approx(math.sqrt(26.0 / 4.0))
    assert metrics['torque_saturation_fraction'] == pytest.approx(3.0 / 8.0)
    assert metrics['torque_saturation_fraction_max_joint'] == pytest.approx(0.5)
    assert reference_end_index(y_ref) == 2
    assert metrics['reference_end_s'] == pytest.approx(0.2)
    assert metrics['error_at_reference_end'] == pytest.approx(0.05)
    assert metrics['rms_error_norm'] == pytest.approx(0.05)
    assert metrics['crank_turn_time_s'] is None  # no crank column


def test_pass_criteria_name_experiment_metrics():
    """Pass criteria name the experiment metrics; unknown names are refused.

    compute_metrics puts them under run.experiment; pass criteria name them
    experiment.<name> (also compare./ratio.) and an unknown name is refused.
    """
    t_s = np.arange(0.0, 20.0, 0.05)
    q = np.zeros((t_s.size, 2))
    series = _joint_series(q, q, t_s, crank_angle=0.5 * t_s)
    metrics = compute_metrics(series)
    assert set(metrics['run']['experiment']) == set(EXPERIMENT_METRICS)
    names = JOINTS
    for key in ('experiment.crank_turn_time_s', 'compare.experiment.handle_force_max_n',
                'ratio.experiment.rms_error_norm'):
        check_criterion_key('pass_criteria', key, names)
    with pytest.raises(ConfigError) as error:
        check_criterion_key('pass_criteria', 'experiment.spill_margin', names)
    assert error.value.field == 'pass_criteria'
    result = evaluate_criteria(metrics, {'experiment.crank_turn_time_s': {'max': 12.0}}, names)
    assert result['criteria']['experiment.crank_turn_time_s']['value'] == pytest.approx(
        4.0 * math.pi, abs=0.05)
    assert not result['passed']
    windowed = compute_metrics(series, window_s=(0.0, 5.0))
    assert windowed['run']['experiment']['crank_turn_time_s'] is None
