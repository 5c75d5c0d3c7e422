"""Tests of takegaki_control.analysis.cup_tilt (liquid tilt of a carried cup)."""

import math
import os

import numpy as np
import pytest

from takegaki_control.analysis.cup_tilt import (cup_config, hand_acceleration, liquid_tilt_rad,
                                                spill_threshold_rad, with_cup_columns)
from takegaki_control.analysis.experiment_metrics import CUP_METRICS, experiment_metrics
from takegaki_control.analysis.time_series import TimeSeries
from takegaki_control.errors import ConfigError, ConfigTypeError
from takegaki_control.validation import yaml_file

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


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


class _TurningSlider:
    """A fake arm model: q = (heading about z, x of the hand); the hand frame turns about z."""

    class _Kinematics:
        def __init__(self, q):
            c, s = math.cos(q[0]), math.sin(q[0])
            self.hand_rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            self.hand_position = np.array([q[1], 0.0, 0.0])

    def kinematics(self, q):
        return self._Kinematics(np.asarray(q, dtype=float))


def _series(t_s, q, q_dot):
    return TimeSeries({'t_s': t_s, 'q': q, 'q_dot': q_dot, 'y': q, 'y_ref': q},
                      ('a', 'b'), ('heading', 'slide'))


def test_cup_columns_give_the_tilt_of_an_accelerating_cup_and_its_yaw():
    """The cup columns: tilt of a - g for an accelerating upright cup, yaw about the vertical.

    An upright cup (axis +z in the hand frame) carried along x with a = g tan 20 deg tilts
    its surface by 20 deg; turning the hand about z by 4 rad (past pi) gives an unwrapped
    yaw of 4 rad at the end; the metrics report the largest tilt, the margin to
    atan((H - h) / R) = 40.6 deg and the yaw drift in degrees.
    """
    cup = cup_config('analysis.cup', {'radius_m': 0.035, 'height_m': 0.10, 'fill_m': 0.07,
                                      'axis': [0.0, 0.0, 2.0]})
    t_s = np.linspace(0.0, 2.0, 201)
    accel = 9.8 * math.tan(math.radians(20.0))
    heading = 2.0 * t_s
    q = np.stack([heading, 0.5 * accel * t_s ** 2], axis=1)
    q_dot = np.stack([np.full_like(t_s, 2.0), accel * t_s], axis=1)
    series = with_cup_columns(_series(t_s, q, q_dot), _TurningSlider(), cup, 9.8)
    np.testing.assert_allclose(series['cup_acceleration'][:, 0], accel, rtol=1e-6)
    np.testing.assert_allclose(series['cup_tilt_rad'], math.radians(20.0), atol=1e-6)
    np.testing.assert_allclose(series['cup_axis_tilt_rad'], 0.0, atol=1e-7)
    np.testing.assert_allclose(series['cup_yaw_rad'], heading, atol=1e-9)
    assert series.metadata['cup']['spill_threshold_rad'] == pytest.approx(math.atan(30 / 35))
    metrics = experiment_metrics(series)
    assert metrics['cup_tilt_max_deg'] == pytest.approx(20.0, abs=1e-4)
    assert metrics['cup_spill_margin_deg'] == pytest.approx(
        math.degrees(math.atan(30 / 35)) - 20.0, abs=1e-4)
    assert metrics['cup_yaw_drift_deg'] == pytest.approx(math.degrees(4.0))
    assert metrics['cup_yaw_final_deg'] == pytest.approx(math.degrees(4.0))


def test_cup_offset_moves_with_the_hand_and_a_tilted_cup_at_rest_shows_its_tilt():
    """The cup's centre is offset in the hand frame; a cup whose axis leans 10 deg tilts 10 deg.

    At rest the liquid tilt equals the axis tilt; the cup position is the hand point plus
    the rotated offset.
    """
    lean = math.radians(10.0)
    cup = cup_config('analysis.cup', {'radius_m': 0.035, 'height_m': 0.10, 'fill_m': 0.07,
                                      'offset_m': [0.05, 0.0, 0.0],
                                      'axis': [math.sin(lean), 0.0, math.cos(lean)]})
    t_s = np.linspace(0.0, 1.0, 11)
    q = np.tile([math.pi / 2, 0.3], (11, 1))
    series = with_cup_columns(_series(t_s, q, np.zeros_like(q)), _TurningSlider(), cup, 9.8)
    np.testing.assert_allclose(series['cup_position'], np.tile([0.3, 0.05, 0.0], (11, 1)),
                               atol=1e-12)
    np.testing.assert_allclose(series['cup_tilt_rad'], lean, atol=1e-9)
    np.testing.assert_allclose(series['cup_axis_tilt_rad'], lean, atol=1e-9)
    assert experiment_metrics(series)['cup_yaw_drift_deg'] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize('section, field', [
    ({'radius_m': 0.035, 'height_m': 0.10, 'fill_m': 0.12, 'axis': [0, 0, 1]}, 'fill_m'),
    ({'radius_m': 0.035, 'height_m': 0.10, 'fill_m': 0.07}, 'axis'),
    ({'radius_m': 0.035, 'height_m': 0.10, 'fill_m': 0.07, 'axis': [0, 0, 0]}, 'axis'),
    ({'radius_m': -1.0, 'height_m': 0.10, 'fill_m': 0.07, 'axis': [0, 0, 1]}, 'radius_m'),
    ({'radius_m': 0.035, 'height_m': 0.10, 'fill_m': 0.07, 'axis': [0, 0, 1], 'mass': 1},
     None),
])
def test_a_bad_cup_section_is_refused_naming_the_field(section, field):
    """An invalid analysis.cup section raises a ConfigError naming its field."""
    with pytest.raises((ConfigError, ConfigTypeError)) as error:
        cup_config('analysis.cup', section)
    if field is not None:
        assert error.value.field == f'analysis.cup.{field}'


def test_without_cup_columns_the_cup_metrics_are_none():
    """A series without the cup columns has every cup metric None."""
    t_s = np.linspace(0.0, 1.0, 5)
    q = np.zeros((5, 2))
    metrics = experiment_metrics(_series(t_s, q, q))
    assert all(metrics[name] is None for name in CUP_METRICS)


def test_a_scenario_names_a_bad_cup_field_and_keeps_a_good_cup_section():
    """A scenario's analysis.cup is validated at load time (field analysis.cup.<key>).

    fig7_3.yaml's cup has the 40.6 deg threshold and a unit axis; a cup without an axis is
    refused naming ``analysis.cup.axis``; a scenario without one has no ``cup`` entry.
    """
    from takegaki_control.runners.scenario import Scenario

    path = os.path.join(ROOT, 'config', 'scenarios', 'fig7_3.yaml')
    cup = Scenario.from_file(path).analysis['cup']
    assert cup['spill_threshold_rad'] == pytest.approx(math.atan(30.0 / 35.0))
    assert np.linalg.norm(cup['axis']) == pytest.approx(1.0)
    values = yaml_file('scenario', path)
    del values['analysis']['cup']['axis']
    with pytest.raises(ConfigError) as error:
        Scenario.from_dict(values, base_dir=os.path.dirname(path))
    assert error.value.field == 'analysis.cup.axis'
    del values['analysis']['cup']
    assert 'cup' not in Scenario.from_dict(values, base_dir=os.path.dirname(path)).analysis
