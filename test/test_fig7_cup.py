"""The cup-carrying experiments of thesis §7.4(2) (Figs. 7-3 ... 7-5): fig7_3..5.yaml, lock-step.

Ca.C.S. on the 6-DOF arm, y = (x, y, z, (e2^6)x, (e2^6)y, (e3^6)x) with
the (e3^6)x gain zero (free yaw), a 0.3 kg cup held in the hand: a payload
of the plant, unknown to the controller's g(x). The runs are in-process
(the ROS equality is test_fig7_cup_ros.py); each claim is checked with the
numbers its YAML states. Claims of the thesis these runs do not reproduce
are strict xfails whose reason gives the measured numbers.
"""

import functools
import math
import os

import numpy as np
import pytest
from sim_bridge import HARDWARE_SECTIONS

from takegaki_control.analysis.cup_tilt import spill_threshold_rad
from takegaki_control.analysis.metrics import compute_metrics, evaluate_criteria
from takegaki_control.runners.inprocess_runner import run_inprocess
from takegaki_control.runners.scenario import Scenario

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIOS = os.path.join(ROOT, 'config', 'scenarios')
CUPS = ('fig7_3', 'fig7_4', 'fig7_5')
#: The move of Fig. 7-3, m: (-18, 17, 4) cm, orientation held.
DELTA_M = [-0.18, 0.17, 0.04, 0.0, 0.0, 0.0]
SPILL_DEG = math.degrees(spill_threshold_rad(0.035, 0.10, 0.07))  # 40.6 deg


def _scenario(name, overrides=None):
    scenario = Scenario.from_file(os.path.join(SCENARIOS, f'{name}.yaml'))
    return scenario if overrides is None else scenario.variant(overrides)


def _metrics(scenario):
    """(series, metrics) of an in-process run of ``scenario``."""
    series = run_inprocess(scenario).series
    return series, compute_metrics(series, scenario.analysis['tolerance'])


@functools.lru_cache(maxsize=None)
def _full_run(name, ideal=False):
    """(series, metrics) of a shipped cup scenario's full run (or its ideal compare), cached."""
    scenario = _scenario(name)
    return _metrics(scenario.compared() if ideal else scenario)


def _time_y_first_within_s(series, band_m):
    """Time of the first sample with |y - y_ref(end)| <= band_m, s (the arrival)."""
    i = series.component_index('y')
    error = np.abs(series['y'][:, i] - series['y_ref'][-1, i])
    return float(series.t_s[np.flatnonzero(error <= band_m)[0]])


@pytest.mark.parametrize('name', CUPS)
def test_cup_scenarios_carry_the_cup_in_the_plant_only_with_a_free_yaw(name):
    """Each cup scenario: the move, a free yaw, the cup a payload only, emulation and ideal.

    The servo system is (x, y, z, e2x, e2y, e3x) with W and S zero on e3x (free yaw), the
    reference moves the hand by (-18, 17, 4) cm with the orientation held, the integral
    starts after T; the 50 ms cycle and the 1981 hardware are emulated; the cup is a
    payload event at the hand whose mass and point are the analysis section's cup (the
    servo section has no load term: g(x) is the bare arm's); its comparison run is the same
    law without hardware devices, on the same arm (rotor inertia) with the same cup.
    """
    scenario = _scenario(name)
    assert scenario.component_names == ('x', 'y', 'z', 'e2x', 'e2y', 'e3x')
    gains = scenario.raw['servo']['gains']
    assert gains['W'][5] == 0.0 and gains['S'][5] == 0.0
    assert scenario.raw['servo']['reference']['delta'] == DELTA_M
    assert scenario.raw['servo']['integral']['start'] == 'after_reference'
    assert 'adaptive' not in scenario.raw['servo']
    assert scenario.period_s == pytest.approx(0.05)
    assert scenario.computation_delay_cycles == 1
    for section in ('amplifier', 'friction', 'backlash', 'potentiometer', 'rotor_inertia'):
        assert scenario.devices.enabled(section), section
    assert scenario.servo.velocity_source == 'difference'
    (payload,) = scenario.events.events
    cup = scenario.analysis['cup']
    assert payload.link == 'hand' and payload.time_s == 0.0
    assert payload.mass_kg == pytest.approx(0.3)
    assert list(payload.offset_m) == cup['offset_m']
    assert math.degrees(cup['spill_threshold_rad']) == pytest.approx(SPILL_DEG)
    ideal = scenario.compared()
    assert scenario.compare_label == 'ideal'
    assert not any(ideal.devices.enabled(section) for section in HARDWARE_SECTIONS)
    assert ideal.devices.rotor_inertia == scenario.devices.rotor_inertia
    assert ideal.events.events == scenario.events.events
    assert ideal.servo.velocity_source == 'measured'
    assert ideal.computation_delay_cycles == 0


def test_fig7_3_carries_the_cup_without_spilling_while_the_yaw_drifts():
    """7-3: the cup is carried without spilling, level within 8.7 deg, its yaw drifting ~53 deg.

    Over the ramp move (T = 4 s) and 10 s of integral action, emulated: the liquid tilt
    (cup axis against g - a) stays under 8.7 deg (measured 7.99), a margin of over 31 deg
    to the 40.6 deg spill; the cup axis itself within 8.7 deg of vertical; the free yaw
    (e3x, zero gain) turns the cup by more than 30 deg (measured 53.3 deg, no gain holds
    it). The hand moves by the full (-18, 17, 4) cm: by 14 s within 40 mm per axis.
    """
    scenario = _scenario('fig7_3', {'duration_s': 14.0})
    series, metrics = _metrics(scenario)
    experiment = metrics['run']['experiment']
    assert experiment['cup_tilt_max_deg'] < 8.7
    assert experiment['cup_spill_margin_deg'] > 31.0
    assert experiment['cup_spill_margin_deg'] == pytest.approx(
        SPILL_DEG - experiment['cup_tilt_max_deg'])
    assert experiment['cup_axis_tilt_max_deg'] < 8.7
    assert experiment['cup_yaw_drift_deg'] > 30.0
    assert experiment['torque_saturation_fraction'] == 0.0
    moved = series['hand_position'][-1] - series['hand_position'][0]
    np.testing.assert_allclose(moved, DELTA_M[:3], atol=0.04)
    # the metric is the largest sample of the series' liquid-tilt column
    assert np.max(np.degrees(series['cup_tilt_rad'])) == pytest.approx(
        experiment['cup_tilt_max_deg'])


def test_fig7_3_without_the_rotor_inertia_the_cup_is_tipped():
    """7-3's gains need the drives' rotor inertia: without it the cup tips over (spills).

    The same run on the bare Table 7-1 links (rotor inertia off, devices on) turns the
    light wrist over: the liquid tilt passes the 40.6 deg spill threshold (margin < 0).
    """
    scenario = _scenario('fig7_3', {'duration_s': 4.0, 'devices': {'rotor_inertia': None}})
    assert not scenario.devices.enabled('rotor_inertia')
    _, metrics = _metrics(scenario)
    assert metrics['run']['experiment']['cup_spill_margin_deg'] < 0.0


def test_fig7_3_integral_action_brings_the_ideal_hand_within_half_a_millimetre():
    """7-3 on ideal hardware: the integral brings the hand within 0.5 mm of the target.

    The comparison run (no hardware devices, true velocity, no delay), 30 s: the true
    hand-position error at the end is below 0.5 mm (measured 0.23 mm) and the cup's
    margin to spilling stays over 30 deg; the YAML's criteria on the compare run pass.
    """
    scenario = _scenario('fig7_3')
    _, metrics = _full_run('fig7_3', ideal=True)
    experiment = metrics['run']['experiment']
    assert experiment['hand_final_error_mm'] < 0.5
    assert experiment['cup_spill_margin_deg'] > 30.0
    assert experiment['cup_yaw_drift_deg'] > 20.0
    compare_only = {key: bounds for key, bounds in scenario.pass_criteria.items()
                    if key.startswith('compare.')}
    result = evaluate_criteria({'compare': metrics}, compare_only, scenario.component_names)
    assert result['passed'], result


@pytest.mark.xfail(strict=True, reason=(
    'not reached: with emulation on the hand hunts 4-6 mm from the target (final 6.6 mm '
    'at 30 s; thesis 2-5 mm): Coulomb friction 1 N m at joints 1, 2 is ~2.5 N at the hand, '
    '25 mm of W e, and the integral S = W/2 1/s breaks it away only slowly; see fig7_3.yaml'))
def test_fig7_3_final_position_error_with_emulation_on_is_below_half_a_millimetre():
    """7-3 emulated: final hand error < 0.5 mm after integral action (not reached)."""
    _, metrics = _full_run('fig7_3')
    assert metrics['run']['experiment']['hand_final_error_mm'] < 0.5


def test_fig7_3_criteria_of_the_yaml_pass():
    """fig7_3.yaml's own pass criteria (spill margin, yaw drift, final error) hold."""
    scenario = _scenario('fig7_3')
    metrics = dict(_full_run('fig7_3')[1])
    metrics['compare'] = dict(label=scenario.compare_label, **_full_run('fig7_3', True)[1])
    result = evaluate_criteria(metrics, scenario.pass_criteria, scenario.component_names)
    assert result['passed'], result


def test_fig7_5_cubic_arrives_sooner_and_overshoots_more_than_the_fig7_3_ramp():
    """7-5's cubic (T = 2.8 s) arrives sooner than 7-3's ramp (T = 4 s) and overshoots more.

    Emulated, 30 s each: y first comes within 2 mm of its target at 2.35 s with the cubic
    against 3.75 s with the ramp, and its 2 % band holds from 17.1 s against 18.7 s; the
    cubic overshoots more in x, y and z (0.172 / 0.199 / 0.381 of the move against 0.153 /
    0.189 / 0.332): "faster, but with overshoot" (thesis §7.4(2), Figs. 7-3, 7-5).
    """
    ramp_series, ramp = _full_run('fig7_3')
    cubic_series, cubic = _full_run('fig7_5')
    assert _scenario('fig7_5').servo.reference.kind == 'cubic'
    assert (_time_y_first_within_s(cubic_series, 2e-3)
            < _time_y_first_within_s(ramp_series, 2e-3))
    ramp, cubic = ramp['components'], cubic['components']
    assert cubic['y']['settling_time_s'] < ramp['y']['settling_time_s']
    for name in ('x', 'y', 'z'):
        assert cubic[name]['overshoot'] > ramp[name]['overshoot'], name
    assert cubic_series.metadata['reference_kind'] == 'cubic'


@pytest.mark.xfail(strict=True, reason=(
    'not reproduced at the same T = 2.8 s: the 7-4 ramp settles y sooner (15.8 s against '
    '17.1 s) and overshoots y more (0.233 against 0.199). The damping is mostly the '
    "joints' Q1 (absolute velocity, as the thesis's Q1 >> Q2), so the cubic's y_ref_dot "
    'feed-forward (through Q2 <= 0.2) cannot lead; T decides; see fig7_5.yaml'))
def test_fig7_5_cubic_is_faster_but_overshoots_more_than_the_fig7_4_ramp_of_the_same_t():
    """At the same T = 2.8 s the cubic (7-5) settles sooner and overshoots more than the ramp."""
    ramp = _full_run('fig7_4')[1]['components']['y']
    cubic = _full_run('fig7_5')[1]['components']['y']
    assert cubic['settling_time_s'] < ramp['settling_time_s']
    assert cubic['overshoot'] > ramp['overshoot']


@pytest.mark.parametrize('name', ('fig7_4', 'fig7_5'))
def test_fig7_4_and_fig7_5_carry_the_cup_without_spilling(name):
    """7-4 (ramp, T = 2.8 s) and 7-5 (cubic, T = 2.8 s) carry the cup, margin > 31 deg.

    Emulated, 30 s: liquid tilt at most 8.8 deg (measured 8.7 / 8.4), the yaw drifting by
    more than 30 deg (54 / 52 deg); the YAML's criteria pass.
    """
    scenario = _scenario(name)
    metrics = dict(_full_run(name)[1])
    experiment = metrics['run']['experiment']
    assert experiment['cup_tilt_max_deg'] < 8.8
    assert experiment['cup_spill_margin_deg'] > 31.0
    assert experiment['cup_yaw_drift_deg'] > 30.0
    own = {key: bounds for key, bounds in scenario.pass_criteria.items()
           if not key.startswith(('compare.', 'ratio.'))}
    result = evaluate_criteria(metrics, own, scenario.component_names)
    assert result['passed'], result
