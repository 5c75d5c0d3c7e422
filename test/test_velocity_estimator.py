"""Tests of takegaki_control.law.velocity_estimator."""

import math

import numpy as np
import pytest

from takegaki_control.errors import ConfigError, InputError
from takegaki_control.law.velocity_estimator import VelocityEstimator

SLOPE = np.array([0.5, -2.0, 3.0])
OFFSET = np.array([1.0, 0.0, -0.25])


def test_first_call_returns_zeros():
    """The first reading (and the first after reset) gives a zero velocity."""
    estimator = VelocityEstimator(3)
    np.testing.assert_array_equal(estimator.update(0.0, OFFSET), 0.0)
    estimator.update(0.01, OFFSET + 0.01 * SLOPE)
    estimator.reset()
    np.testing.assert_array_equal(estimator.update(5.0, OFFSET), 0.0)
    assert estimator.update(5.0 + 0.02, OFFSET + 0.02 * SLOPE).shape == (3,)


def test_exact_on_linear_ramp_with_uneven_stamps():
    """Unfiltered, the estimate equals the slope of a linear ramp for any time step."""
    estimator = VelocityEstimator(3)
    stamps = np.cumsum([0.0, 0.001, 0.0013, 0.0007, 0.002, 0.001])
    for k, t_s in enumerate(stamps):
        velocity = estimator.update(t_s, OFFSET + SLOPE * t_s)
        if k > 0:
            np.testing.assert_allclose(velocity, SLOPE, rtol=1e-9)


def test_low_pass_converges_to_slope():
    """Filtered, the estimate rises monotonically and converges to the ramp's slope."""
    cutoff_hz, period_s = 5.0, 0.001
    estimator = VelocityEstimator(3, cutoff_hz=cutoff_hz)
    previous = np.zeros(3)
    for k in range(2001):
        t_s = k * period_s
        velocity = estimator.update(t_s, OFFSET + SLOPE * t_s)
        assert np.all(np.abs(velocity) >= np.abs(previous) - 1e-12)
        previous = velocity
        if k == 1:
            alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * period_s)
            np.testing.assert_allclose(velocity, alpha * SLOPE, rtol=1e-9)
    np.testing.assert_allclose(velocity, SLOPE, rtol=1e-9)


def test_returns_fresh_arrays():
    """Modifying a returned estimate does not change the estimator's state."""
    estimator = VelocityEstimator(1)
    estimator.update(0.0, [0.0])
    velocity = estimator.update(1.0, [1.0])
    velocity[:] = 50.0
    np.testing.assert_allclose(estimator.update(2.0, [2.0]), [1.0])


@pytest.mark.parametrize('bad_stamp', [0.02, 0.01, math.nan, 'x'])
def test_repeated_or_reordered_stamp_rejected_state_unchanged(bad_stamp):
    """A stamp not after the previous one raises InputError('stamp') and changes nothing."""
    estimator = VelocityEstimator(3, cutoff_hz=20.0)
    reference = VelocityEstimator(3, cutoff_hz=20.0)
    for t_s in (0.0, 0.01, 0.02):
        estimator.update(t_s, OFFSET + SLOPE * t_s)
        reference.update(t_s, OFFSET + SLOPE * t_s)
    with pytest.raises(InputError) as info:
        estimator.update(bad_stamp, OFFSET + 100.0)
    assert info.value.field == 'stamp'
    assert estimator.last_stamp_s == 0.02
    np.testing.assert_array_equal(estimator.update(0.03, OFFSET + SLOPE * 0.03),
                                  reference.update(0.03, OFFSET + SLOPE * 0.03))


@pytest.mark.parametrize('bad_position', [[0.0, 1.0], [0.0, math.inf, 1.0], ['a', 'b', 'c']])
def test_bad_position_rejected_state_unchanged(bad_position):
    """A mis-shaped or non-finite reading raises InputError('position') and changes nothing."""
    estimator = VelocityEstimator(3)
    estimator.update(0.0, OFFSET)
    with pytest.raises(InputError) as info:
        estimator.update(0.01, bad_position)
    assert info.value.field == 'position'
    assert estimator.last_stamp_s == 0.0
    np.testing.assert_allclose(estimator.update(0.01, OFFSET + 0.01 * SLOPE), SLOPE)


@pytest.mark.parametrize('size, cutoff_hz, field', [
    (0, None, 'velocity_estimator.size'),
    (-2, None, 'velocity_estimator.size'),
    (2.0, None, 'velocity_estimator.size'),
    (True, None, 'velocity_estimator.size'),
    (2, 0.0, 'velocity_estimator.cutoff_hz'),
    (2, -5.0, 'velocity_estimator.cutoff_hz'),
    (2, math.inf, 'velocity_estimator.cutoff_hz'),
    (2, math.nan, 'velocity_estimator.cutoff_hz'),
    (2, '10', 'velocity_estimator.cutoff_hz'),
])
def test_invalid_configuration_names_field(size, cutoff_hz, field):
    """An invalid size or cut-off is rejected naming its field."""
    with pytest.raises((ConfigError, TypeError)) as info:
        VelocityEstimator(size, cutoff_hz=cutoff_hz)
    assert info.value.field == field
