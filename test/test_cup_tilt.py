"""Tests of takegaki_control.analysis.cup_tilt (liquid tilt of a carried cup)."""

import math

import numpy as np
import pytest

from takegaki_control.analysis.cup_tilt import (hand_acceleration, liquid_tilt_rad,
                                                spill_threshold_rad)


def test_spill_threshold_of_a_cylindrical_cup():
    """The spill threshold is atan((H - h) / R).

    R = 35 mm, H = 100 mm filled to 70 mm spills at atan(30/35) = 40.6 deg, a full cup at 0;
    invalid geometry is refused.
    """
    assert spill_threshold_rad(0.035, 0.10, 0.07) == pytest.approx(math.atan(30.0 / 35.0))
    assert spill_threshold_rad(0.035, 0.10, 0.10) == 0.0
    with pytest.raises(ValueError):
        spill_threshold_rad(0.035, 0.10, 0.12)


def test_tilt_of_a_tilted_cup_at_rest_and_of_an_upright_cup_accelerating():
    """The tilt is the angle between the cup axis and a - g.

    At rest it is the cup's own tilt (10 deg); upright and accelerating sideways at
    a = g tan(20 deg) the surface tilts by 20 deg.
    """
    tilt = math.radians(10.0)
    axis = np.array([[math.sin(tilt), 0.0, math.cos(tilt)]])
    assert liquid_tilt_rad(axis, np.zeros((1, 3)))[0] == pytest.approx(tilt)
    side = 9.8 * math.tan(math.radians(20.0))
    upright = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    accelerations = np.array([[side, 0.0, 0.0], [0.0, -side, 0.0]])
    np.testing.assert_allclose(liquid_tilt_rad(upright, accelerations), math.radians(20.0))


def test_hand_acceleration_of_a_parabola():
    """The second difference of x = t^2 / 2 is 1 m/s^2 away from the ends."""
    t_s = np.linspace(0.0, 1.0, 51)
    position = np.stack([0.5 * t_s ** 2, np.zeros_like(t_s), np.zeros_like(t_s)], axis=1)
    acceleration = hand_acceleration(t_s, position)
    np.testing.assert_allclose(acceleration[2:-2, 0], 1.0, atol=1e-9)
