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

from conftest import (inprocess_metrics as _metrics, matrix_exponential,
                      shipped_scenario as _scenario)
import numpy as np
import pytest
from sim_bridge import HARDWARE_SECTIONS

from takegaki_control.analysis.cup_tilt import spill_threshold_rad
from takegaki_control.analysis.metrics import evaluate_criteria
from takegaki_control.certificates.gain_conditions import task_dynamics
from takegaki_control.task import joint_positions, TaskSpace

CUPS = ('fig7_3', 'fig7_4', 'fig7_5')
#: The move of Fig. 7-3, m: (-18, 17, 4) cm, orientation held.
DELTA_M = [-0.18, 0.17, 0.04, 0.0, 0.0, 0.0]
SPILL_DEG = math.degrees(spill_threshold_rad(0.035, 0.10, 0.07))  # 40.6 deg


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


#: Fig. 7-3 with only the drives' Coulomb + viscous friction emulated: no amplifier, backlash
#: or potentiometers, the true velocity, no delay (the ideal compare run plus friction).
FRICTION_ONLY = {'devices': {'amplifier': None, 'backlash': None, 'potentiometer': None},
                 'computation_delay_cycles': 0, 'servo': {'velocity': {'source': 'measured'}}}


def _static_load_nm(scenario, q):
    """Joint torque that holds the arm and the cup still at ``q``, N m (g(q) + the cup's)."""
    model = scenario.model
    (payload,) = scenario.events.events
    _, rotation = model.hand_pose(q)
    jacobian = model.jacobian(q)
    arm = rotation @ np.asarray(payload.offset_m, dtype=float)
    cup_jacobian = jacobian[:3] - np.cross(arm, jacobian[3:].T).T   # v + w x r
    return model.gravity(q) - payload.mass_kg * cup_jacobian.T @ model.gravity_world


def _sampled_loop_radius(scenario, q, delay_cycles, differenced, position_s=None):
    """Spectral radius of Ca.C.S. (3-19) + (4-15) linearised at ``q``, sampled, no friction.

    Plant (R(q) + J_r + m_cup J_p^T J_p) e_ddot = u (g(x) cancels, the cup a point mass at
    the hand), torque held over the period P; u = -J^T (W J e + S z + Q2 J v) - Q1 v with v
    the true rate or (e_k - e_k-1) / P, z_k+1 = z_k + P J e_k, applied ``delay_cycles``
    (0 or 1) cycles late. ``position_s`` replaces S on (x, y, z). The unit mode of the free
    (e3x) integral is dropped. Returns (radius, frequency of its mode in Hz).
    """
    model, gains, period_s = scenario.model, scenario.servo.gains, scenario.period_s
    n = model.dof
    space = TaskSpace.from_spec(model, list(scenario.component_names))
    jacobian = task_dynamics(model, space, q)['jacobian']
    integral = np.array(gains.S, dtype=float)
    if position_s is not None:
        integral[:3, :3] = np.diag(position_s)
    (payload,) = scenario.events.events
    inertia = (model.mass_matrix(q) + np.diag(scenario.devices.rotor_inertia['inertia_kg_m2'])
               + payload.mass_kg * jacobian[:3].T @ jacobian[:3])
    augmented = np.zeros((3 * n, 3 * n))
    augmented[:n, n:2 * n] = np.eye(n)
    augmented[n:2 * n, 2 * n:] = np.linalg.inv(inertia)
    transition = matrix_exponential(augmented * period_s)
    phi, gamma = transition[:2 * n, :2 * n], transition[:2 * n, 2 * n:]
    m = space.dimension
    size = 4 * n + m   # state (e_k, v_k, e_k-1, z_k, u pending)
    e, v, previous, pending = (np.eye(n, size, offset) for offset in (0, n, 2 * n, 3 * n + m))
    z = np.eye(m, size, 3 * n)
    rate = (e - previous) / period_s if differenced else v
    torque = (-jacobian.T @ (gains.W @ jacobian @ e + integral @ z + gains.Q2 @ jacobian @ rate)
              - gains.Q1 @ rate)
    applied = pending if delay_cycles else torque
    loop = np.vstack([phi @ np.vstack([e, v]) + gamma @ applied, e, z + period_s * jacobian @ e,
                      torque if delay_cycles else np.zeros((n, size))])
    eigenvalues = np.linalg.eigvals(loop)
    eigenvalues = eigenvalues[np.abs(eigenvalues - 1.0) > 1e-7]
    largest = eigenvalues[np.argmax(np.abs(eigenvalues))]
    return float(abs(largest)), float(abs(np.angle(largest)) / (2 * math.pi * period_s))


def test_fig7_3_emulated_sampled_loop_is_unstable_and_bounded_by_friction_only():
    """Why friction cannot be lowered: fig7_3's emulated sampled loop is unstable at its target.

    Linearised at the target pose (no friction), 50 ms: spectral radius 0.990 with the true
    velocity and no delay, 1.045 at 1.43 Hz (elbow and wrist, joints 3, 5, 6) with the
    one-cycle delay and the differenced velocity; with no integral on (x, y, z), or the
    thesis's S = (8.75, 10, 10), still > 1.04: the delay, not S, destabilises it. Friction
    is what bounds the emulated run (without friction it diverges: 41 mm at 30 s).
    """
    scenario = _scenario('fig7_3')
    space = TaskSpace.from_spec(scenario.model, list(scenario.component_names))
    start = np.array(scenario.raw['arm']['initial_positions'])
    q = joint_positions(space, space.value(start) + np.array(DELTA_M), start)
    ideal, _ = _sampled_loop_radius(scenario, q, 0, False)
    emulated, frequency_hz = _sampled_loop_radius(scenario, q, 1, True)
    assert ideal < 0.995 < 1.03 < emulated
    assert 1.0 < frequency_hz < 2.0
    for position_s in ((0.0, 0.0, 0.0), (8.75, 10.0, 10.0)):
        assert _sampled_loop_radius(scenario, q, 1, True, position_s)[0] > 1.03, position_s


def test_fig7_3_friction_alone_holds_the_hand_millimetres_off_until_the_integral_turns():
    """The bound of the emulated final error: Coulomb friction against the integral.

    Fig. 7-3 with only the friction emulated (else ideal), 30 s: the hand overshoots at
    ~20 s and sticks > 0.5 mm off (measured 4.0 mm; ideal 0.23, all devices 6.6). Over the
    last 6 s joints 1-5 do not move, and the servo torque minus the static load (arm + cup)
    lies inside each joint's Coulomb band |.| <= F_c: friction holds the hand. The integral
    turns the torque of joints 1, 2 at 0.023 / 0.040 N m/s, so they cannot break away for
    another > 30 s (measured 78 / 37 s): the hand stays millimetres off in stick-slip, the
    time to cross a band, 2 F_c / |J^T S e|, growing as 1 / e (8 times longer at 0.5 mm).
    """
    scenario = _scenario('fig7_3', dict(FRICTION_ONLY, duration_s=30.0))
    series, metrics = _metrics(scenario)
    assert metrics['run']['experiment']['hand_final_error_mm'] > 2.0
    coulomb_nm = np.asarray(scenario.raw['devices']['friction']['coulomb_nm'])
    stuck = series.t_s >= series.t_s[-1] - 6.0
    q, torque = series['q'][stuck], series['torque'][stuck]
    assert np.all(np.ptp(q[:, :5], axis=0) < 1e-6)
    held = np.array([tau - _static_load_nm(scenario, angles) for tau, angles in zip(torque, q)])
    assert np.all(np.abs(held[:, :5]) <= coulomb_nm[:5] + 1e-6)
    rate = np.polyfit(series.t_s[stuck], torque, 1)[0]
    remaining_s = (coulomb_nm - np.sign(rate) * held[-1]) / np.abs(rate)
    assert np.all(remaining_s[:2] > 30.0), remaining_s


@pytest.mark.xfail(strict=True, reason=(
    'not reachable with these devices: final 6.6 mm emulated at 30 s (thesis 2-5 mm). '
    'Friction alone (else ideal) leaves 4.0 mm: the hand sticks after an overshoot at 20 s '
    'with joints 1, 2 inside their 1 N m Coulomb bands, and the integral needs > 30 s more '
    'to turn them (test_fig7_3_friction_alone_holds_the_hand_millimetres_off_until_the_'
    'integral_turns); without friction the emulated loop is unstable (radius 1.045, '
    'test_fig7_3_emulated_sampled_loop_is_unstable_and_bounded_by_friction_only); see '
    'fig7_3.yaml'))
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
    against 3.75 s with the ramp; the cubic overshoots more in x, y and z (0.172 / 0.199 /
    0.381 of the move against 0.153 / 0.189 / 0.332): "faster, but with overshoot" (thesis
    §7.4(2), Figs. 7-3, 7-5). Settling times are not compared: after the move the hand
    hunts in stick-slip under Coulomb friction (see the friction tests above), so when it
    last enters its band turns on the last bits of the run (the cubic's 17.2 s against the
    ramp's 18.7 s became 25.4 s after a change of 1e-12 in the law's rounding).
    """
    ramp_series, ramp = _full_run('fig7_3')
    cubic_series, cubic = _full_run('fig7_5')
    assert _scenario('fig7_5').servo.reference.kind == 'cubic'
    assert (_time_y_first_within_s(cubic_series, 2e-3)
            < _time_y_first_within_s(ramp_series, 2e-3))
    ramp, cubic = ramp['components'], cubic['components']
    for name in ('x', 'y', 'z'):
        assert cubic[name]['overshoot'] > ramp[name]['overshoot'], name
    assert cubic_series.metadata['reference_kind'] == 'cubic'


@pytest.mark.xfail(strict=True, reason=(
    'not reproduced at the same T = 2.8 s: the 7-4 ramp overshoots y more (0.233 against '
    '0.199). The damping is mostly the '
    "joints' Q1 (absolute velocity, as the thesis's Q1 >> Q2), so the cubic's y_ref_dot "
    'feed-forward (through Q2 <= 0.2) cannot lead; T decides; see fig7_5.yaml'))
def test_fig7_5_cubic_is_faster_but_overshoots_more_than_the_fig7_4_ramp_of_the_same_t():
    """At the same T = 2.8 s the cubic (7-5) overshoots y more than the ramp (7-4).

    Settling is not compared: it ends in friction's stick-slip (see the test above).
    """
    ramp = _full_run('fig7_4')[1]['components']['y']
    cubic = _full_run('fig7_5')[1]['components']['y']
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
