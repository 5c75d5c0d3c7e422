"""The 6-DOF experiments of thesis §7.4 (issue 10): fig7_*.yaml, in-process, lock-step.

Each test runs a shipped scenario (shortened where the property allows) with
the 1981 hardware emulated and its "ideal hardware" comparison run, and
checks the claim its YAML states, with the numbers measured there. Claims
of the thesis that these runs do not reproduce are strict xfails whose
reason gives the measured numbers (see the YAML comments for why).
"""

import math

from conftest import (inprocess_metrics as _experiment, matrix_exponential,
                      shipped_scenario as _scenario)
import numpy as np
import pytest
from sim_bridge import HARDWARE_SECTIONS

from takegaki_control.analysis.experiment_metrics import POTENTIOMETER_STEP_RAD
from takegaki_control.analysis.metrics import evaluate_criteria
from takegaki_control.errors import InputError

FIG7 = ('fig7_2', 'fig7_6', 'fig7_7', 'fig7_8')
NO_ADAPTATION = {'servo': {'adaptive': {'gamma_alpha': 0, 'gamma_beta': 0}}}
#: Reflected rotor inertia J_m N^2 of the arm's drives, kg m^2 (our choice; see fig7_6.yaml).
ROTOR_INERTIA_KG_M2 = [1.0, 0.5, 0.05, 2.0, 0.05, 0.3]
THESIS_7_2 = {'servo': {'gains': {'W': [116, 52, 12, 311, 8, 50.5],
                                  'Q2': [1.15, 1.66, 0.24, 75.0, 0.29, 0.21],
                                  'S': [45.2, 65.0, 7.35, 134, 5, 12.8]}}}


def _with_compare(scenario):
    """Metrics of the scenario's run and of its comparison run, as metrics.json holds them."""
    _, metrics = _experiment(scenario)
    _, compare = _experiment(scenario.compared())
    metrics['compare'] = dict(label=scenario.compare_label, **compare)
    return metrics


@pytest.mark.parametrize('name', FIG7)
def test_fig7_scenarios_emulate_the_1981_hardware_and_compare_with_ideal_hardware(name):
    """Each fig7 scenario emulates the 1981 hardware; its compare run is ideal.

    Each fig7 scenario is on the 6-DOF arm with every device emulated and velocity by
    differences; its comparison run is the same law with no hardware device, the true
    velocity and no computation delay, on the same arm (the same rotor inertia, if any).
    """
    scenario = _scenario(name)
    assert scenario.model.dof == 6
    for section in ('amplifier', 'friction', 'backlash', 'potentiometer'):
        assert scenario.devices.enabled(section), section
    assert scenario.servo.velocity_source == 'difference'
    ideal = scenario.compared()
    assert scenario.compare_label == 'ideal'
    assert not any(ideal.devices.enabled(section) for section in HARDWARE_SECTIONS)
    assert ideal.devices.rotor_inertia == scenario.devices.rotor_inertia
    assert ideal.servo.velocity_source == 'measured'
    assert ideal.computation_delay_cycles == 0
    for key in ('system', 'gains', 'reference', 'adaptive', 'integral', 'gravity_bias'):
        assert ideal.raw['servo'].get(key) == scenario.raw['servo'].get(key), key


def test_fig7_2_integral_action_brings_every_joint_within_two_potentiometer_steps():
    """7-2: the integral brings every joint within 2 steps within 3 s after T.

    7-2 (J.C.S., g(x_bar(t)), integral after T): with emulation on, every joint's true error
    stays below 2 steps (pi/1024 rad) from 4.45 s on, within 3 s after T = 1.6 s (4.6 s); on
    ideal hardware from 4.20 s. The YAML's criteria pass.
    """
    scenario = _scenario('fig7_2')
    assert scenario.period_s == pytest.approx(0.0098)
    assert scenario.computation_delay_cycles == 1
    assert scenario.servo.gravity_bias == 'reference'
    metrics = _with_compare(scenario)
    emulated = metrics['run']['experiment']
    ideal = metrics['compare']['run']['experiment']
    assert emulated['reference_end_s'] == pytest.approx(1.6, abs=scenario.period_s)
    assert emulated['joint_time_within_2_steps_s'] <= 1.6 + 3.0
    assert ideal['joint_time_within_2_steps_s'] <= 1.6 + 3.0
    assert emulated['joint_final_error_steps'] < 2.0
    # the 1981 hardware costs tracking: RMS error 0.079 rad against 0.014 rad ideal
    assert emulated['rms_error_norm'] > 3.0 * ideal['rms_error_norm']
    result = evaluate_criteria(metrics, scenario.pass_criteria, scenario.component_names)
    assert result['passed'], result


def test_fig7_2_without_integral_action_a_steady_error_remains():
    """7-2 without the integral term: a steady error of several steps remains.

    The same run without the integral term ends with errors of several potentiometer steps:
    it is the integral that removes the steady error (the thesis's claim for Fig. 7-2).
    """
    series, metrics = _experiment(_scenario('fig7_2', {'servo': {'integral': {'start': 'never'}}}))
    experiment = metrics['run']['experiment']
    assert experiment['joint_time_within_2_steps_s'] is None
    assert experiment['joint_final_error_steps'] > 4.0
    final = np.abs(series['q'][-1] - series['y_ref'][-1]) / POTENTIOMETER_STEP_RAD
    assert final.max() == pytest.approx(experiment['joint_final_error_steps'])


def test_fig7_2_thesis_gains_are_unstable_on_this_arm_even_with_ideal_hardware():
    """7-2 with the thesis's gains diverges on arm_6dof.urdf, even on ideal hardware.

    The thesis's W, Q, S of Fig. 7-2 on arm_6dof.urdf at 9.8 ms diverge on ideal hardware
    (joint 4: Q P / R_44 = 3.1): why fig7_2.yaml uses gains of its own rule.
    """
    ideal = _scenario('fig7_2', THESIS_7_2).compared()
    try:
        series, _ = _experiment(ideal)
    except InputError as error:  # the servo refuses an implausible joint velocity
        assert error.field == 'velocity'
    else:
        assert np.max(np.abs(series['q'] - series['y_ref'])) > 0.5


def test_fig7_2_thesis_gains_with_the_rotor_inertia_stop_diverging_but_do_not_settle():
    """7-2, thesis gains, arm with the rotor inertia: bounded on ideal hardware, not settled.

    With J_r = (1.0, 0.5, 0.05, 2.0, 0.05, 0.3) kg m^2 the thesis's 7-2 gains no longer
    diverge on ideal hardware (largest joint error 0.028 rad; 3.1 rad/s-scale divergence of
    joint 4 without J_r), but they miss the 2-step band by T + 3 s (joint 6 hunts: its
    Q = 0.21 is below the W P-sized damping the sampling and delay take away, whatever
    its inertia), and on the emulated arm joint 6 diverges (0.47 rad): why fig7_2.yaml
    keeps gains of its own rule and no rotor inertia.
    """
    rotor = {'devices': {'rotor_inertia': {'inertia_kg_m2': ROTOR_INERTIA_KG_M2}}}
    emulated = _scenario('fig7_2', dict(THESIS_7_2, **rotor))
    ideal = emulated.compared().variant(rotor)
    assert ideal.devices.enabled('rotor_inertia')
    series, metrics = _experiment(ideal)
    assert np.max(np.abs(series['q'] - series['y_ref'])) < 0.05
    assert metrics['run']['experiment']['joint_time_within_2_steps_s'] is None
    series, _ = _experiment(emulated)
    error = np.max(np.abs(series['q'] - series['y_ref']), axis=0)
    assert error[5] > 0.3
    assert np.all(error[:5] < 0.1)


def test_fig7_6_crank_turns_once_fast_with_a_bounded_handle_force():
    """7-6 with the thesis's gains: one crank turn well under 26 s, bounded handle force.

    7-6 (crank, r = 1 m in (B-7), carrot, 50 ms, the thesis's W, Q1, Q2, S, the arm with
    its rotor inertia): one turn in 5.29 s emulated and 4.23 s ideal (thesis: about 26 s);
    |handle force| at most 10.8 N / 10.9 N (bound 50 N); crank-rate CV std/mean 0.74 /
    0.67 (the differenced reading); the hand stays on the 0.175 m circle the controller never knew.
    """
    scenario = _scenario('fig7_6', {'duration_s': 7.0})
    assert scenario.raw['servo']['gains']['W'] == [15.2, 120, 1.5, 1.5, 0.0]
    assert scenario.raw['servo']['gains']['Q1'] == [3.0, 4.3, 0.16, 8.9, 0.34, 0.57]
    assert scenario.raw['servo']['gains']['S'] == [25.4, 60, 0.0, 0.0, 0.0]
    assert scenario.raw['devices']['rotor_inertia']['inertia_kg_m2'] == ROTOR_INERTIA_KG_M2
    assert scenario.crank['radius_m'] == pytest.approx(0.175)
    assert scenario.raw['servo']['system'][0] == {'name': 'crank', 'type': 'measured_crank',
                                                  'radius_m': 1.0}
    assert scenario.servo.reference.kind == 'crank_carrot'
    metrics = {}
    for label, run in (('emulated', scenario), ('ideal', scenario.compared())):
        series, run_metrics = _experiment(run)
        metrics[label] = run_metrics['run']['experiment']
        assert metrics[label]['crank_turn_time_s'] < 26.0
        assert metrics[label]['handle_force_max_n'] < 50.0
        assert metrics[label]['handle_force_rms_n'] < metrics[label]['handle_force_max_n']
        assert metrics[label]['torque_saturation_fraction'] == 0.0
        # the runner records the crank's true rate and the grip force at t_k
        assert series['handle_force_n'].shape == (len(series), 3)
        assert np.max(np.abs(series['handle_force_n'])) > 1.0
        rate = np.gradient(series['crank_angle'], series.t_s)
        assert np.corrcoef(rate, series['crank_rate_rad_s'])[0, 1] > 0.9
        hand = series['hand_position'][:, :2]
        centre = hand[0] - [0.175, 0.0]
        np.testing.assert_allclose(np.hypot(*(hand - centre).T), 0.175, atol=2e-3)
    assert metrics['emulated']['crank_rate_cv'] < 1.0
    assert metrics['ideal']['crank_rate_cv'] < 1.0
    assert metrics['ideal']['crank_turn_time_s'] < metrics['emulated']['crank_turn_time_s']


def test_fig7_6_thesis_gains_diverge_without_the_rotor_inertia():
    """7-6's thesis gains need the rotor inertia: without it the emulated arm diverges.

    The same scenario with the rotor inertia removed (the bare Table 7-1 link inertias)
    diverges on the emulated hardware (joint 4: Q1 P / R_e4 = 8.9 x 0.05 / 0.054 = 8.3):
    the servo refuses an implausible joint velocity, or the hand leaves the task.
    """
    scenario = _scenario('fig7_6', {'duration_s': 4.0, 'devices': {'rotor_inertia': None}})
    assert not scenario.devices.enabled('rotor_inertia')
    try:
        series, _ = _experiment(scenario)
    except InputError as error:
        assert error.field == 'velocity'
    else:
        assert np.max(np.abs(series['y'] - series['y_ref'])) > 2.0


def test_fig7_6_criteria_of_the_yaml_pass():
    """fig7_6.yaml's own pass criteria (turn < 26 s, force < 50 N, CV, z) hold on a 7 s run."""
    scenario = _scenario('fig7_6', {'duration_s': 7.0})
    metrics = _with_compare(scenario)
    result = evaluate_criteria(metrics, scenario.pass_criteria, scenario.component_names)
    assert result['passed'], result


def _adaptive_runs(ideal):
    runs = {'fig7_8': _scenario('fig7_8'), 'fig7_7': _scenario('fig7_7'),
            'none': _scenario('fig7_7', NO_ADAPTATION)}
    result = {}
    for name, scenario in runs.items():
        _, metrics = _experiment(scenario.compared() if ideal else scenario)
        result[name] = metrics['run']['experiment']
    return result


def test_fig7_7_8_on_ideal_hardware_adaptation_beats_none():
    """7-7/7-8 on ideal hardware: adaptation beats none.

    Ideal hardware, RMS error norm over 2.4 s: K3 adaptation (7-7) 0.0094 rad beats none
    0.0175 rad (1.9x); 7-8 (K3 + k, K3 cut at T/2) 0.0130 beats none and has ~ no error at T
    (0.0092 rad, none 0.022 rad).
    """
    runs = _adaptive_runs(ideal=True)
    assert runs['none']['rms_error_norm'] / runs['fig7_7']['rms_error_norm'] > 1.5
    assert runs['fig7_8']['rms_error_norm'] < runs['none']['rms_error_norm']
    assert runs['fig7_8']['error_at_reference_end'] < 0.5 * runs['none']['error_at_reference_end']
    assert runs['fig7_8']['error_at_reference_end'] < 0.012


@pytest.mark.xfail(strict=True, reason=(
    'not reproduced: RMS error norm emulated 7-8 0.248, 7-7 0.132, none 0.132 rad; ideal 7-8 '
    '0.0130 > 7-7 0.0094 rad. The velocity differenced from the readings at 19.8 ms makes '
    'the sampled loop of these gains unstable (spectral radius 1.106 at x(0), 1.189 with k), '
    'friction bounds it to a limit cycle of the wrist that the noise excites; see fig7_7.yaml '
    'and the two tests below'))
def test_fig7_8_beats_fig7_7_beats_no_adaptation_with_emulation_on():
    """The thesis's ordering 7-8 < 7-7 < none in RMS error (not reproduced).

    The thesis's claim: in RMS tracking error 7-8 < 7-7 < no adaptation, emulated hardware,
    and 7-8 < 7-7 on ideal hardware too.
    """
    emulated = _adaptive_runs(ideal=False)
    assert (emulated['fig7_8']['rms_error_norm'] < emulated['fig7_7']['rms_error_norm']
            < emulated['none']['rms_error_norm'])
    ideal = _adaptive_runs(ideal=True)
    assert ideal['fig7_8']['rms_error_norm'] < ideal['fig7_7']['rms_error_norm']


#: The drives' losses emulated (amplifier, friction, backlash), the joint angles and
#: velocities read exactly: what the 1981 arm had but for its potentiometers.
LOSSES_ONLY = {'devices': {'potentiometer': None}, 'servo': {'velocity': {'source': 'measured'}}}


def test_fig7_7_8_ordering_holds_with_the_drive_losses_and_exact_readings():
    """With the drive losses emulated but exact readings, 7-8 < 7-7 < none holds.

    Amplifier, friction and backlash on, no potentiometer, true joint velocity: RMS error
    norm 7-8 0.0152 < 7-7 0.0381 < none 0.0403 rad (k compensates the losses, as the thesis
    says of Fig. 7-8). So the losses are not what breaks the ordering; the readings are.
    """
    rms = {name: _experiment(run.variant(LOSSES_ONLY))[1]['run']['experiment']['rms_error_norm']
           for name, run in (('fig7_8', _scenario('fig7_8')), ('fig7_7', _scenario('fig7_7')),
                             ('none', _scenario('fig7_7', NO_ADAPTATION)))}
    assert rms['fig7_8'] < 0.5 * rms['fig7_7'] < 0.5 * rms['none'], rms


def _sampled_loop_radius(scenario, q, differenced, k_rates, rotor_inertia=None):
    """Spectral radius of the linearised, sampled, coupled closed loop of (5-4) at ``q``.

    Plant R(q) e_ddot + (dg/dq) e = u (the gravity term along the reference cancels the
    rest), torque held over the period P (zero-order hold, no friction); u = -K2 e - K1 v
    + k with v the true error rate or (e_k - e_k-1) / P, and k_k+1 = k_k - P (a e + b v),
    (a, b) the k rows of (5-11)(iv)/(5-15) (zeros: no adaptation, k's unit modes dropped).
    K3 is left out (it multiplies the reference acceleration, not the state).
    ``rotor_inertia`` (n,) kg m^2 is added to R's diagonal (the drives' J_m N^2).
    """
    model, adaptive, period_s = scenario.model, scenario.servo.adaptive, scenario.period_s
    n = model.dof
    inertia = model.mass_matrix(q)
    if rotor_inertia is not None:
        inertia = inertia + np.diag(rotor_inertia)
    stiffness = np.column_stack([(model.gravity(q + step) - model.gravity(q - step)) / 2e-6
                                 for step in np.eye(n) * 1e-6])
    inverse = np.linalg.inv(inertia)
    augmented = np.zeros((3 * n, 3 * n))
    augmented[:n, n:2 * n] = np.eye(n)
    augmented[n:2 * n, :n] = -inverse @ stiffness
    augmented[n:2 * n, 2 * n:] = inverse
    transition = matrix_exponential(augmented * period_s)
    phi, gamma = transition[:2 * n, :2 * n], transition[:2 * n, 2 * n:]
    eye, zero = np.eye(n), np.zeros((n, n))
    # state (e_k, v_k, e_k-1, k_k)
    e, v, previous, k = (np.hstack([eye if i == j else zero for j in range(4)]) for i in range(4))
    rate = (e - previous) / period_s if differenced else v
    torque = -adaptive.K2 @ e - adaptive.K1 @ rate + k
    a, b = k_rates
    loop = np.vstack([phi @ np.vstack([e, v]) + gamma @ torque, e,
                      k - period_s * (a * e + b * rate)])
    eigenvalues = np.linalg.eigvals(loop)
    if a == 0.0 and b == 0.0:
        eigenvalues = eigenvalues[np.abs(eigenvalues - 1.0) > 1e-9]
    return float(np.max(np.abs(eigenvalues)))


def _k_rates(adaptive, scale=1.0):
    """(a, b) of k's update k_dot = -(a e + b e_dot), (5-11)(iv) with f of (5-15)."""
    ratio = adaptive.lambda1[0] / adaptive.lambda2[0]
    return (scale * adaptive.gamma_beta[3] * ratio,
            scale * (adaptive.gamma_alpha[3] + adaptive.gamma_beta[3] / adaptive.lambda2[0]))


def test_fig7_8_differenced_readings_make_its_sampled_loop_unstable():
    """Why the ordering fails: differencing at 19.8 ms makes the loop unstable, k more so.

    fig7_8's K1, K2 (fig7_2.yaml's rule, made for 9.8 ms) at x(0), 19.8 ms, linearised and
    coupled, no friction: spectral radius 0.976 with the true velocity, 1.106 with the
    differenced one (the backward difference lags half a period), 1.189 with k adapting at
    fig7_8's rates. Friction bounds the unstable mode to a limit cycle of the wrist (joint 6:
    0.017 rad RMS without noise, 0.12 with it), and k, an integral of that error, feeds on it.
    """
    scenario = _scenario('fig7_8')
    k_rates = _k_rates(scenario.servo.adaptive)
    q = np.zeros(scenario.model.dof)
    true_velocity = _sampled_loop_radius(scenario, q, False, (0.0, 0.0))
    differenced = _sampled_loop_radius(scenario, q, True, (0.0, 0.0))
    with_k = _sampled_loop_radius(scenario, q, True, k_rates)
    assert true_velocity < 0.99 and differenced > 1.05 and with_k > differenced + 0.05


#: fig7_2.yaml's gain rule applied to R + J_r (J_r of fig7_6.yaml) at 19.8 ms on 7-8's path.
RULE_WITH_ROTOR_INERTIA = {'servo': {'adaptive': {
    'K2': [1226, 497, 32.3, 852, 24.0, 122], 'K1': [46.4, 18.8, 1.23, 32.3, 0.91, 4.62],
    'gamma_beta': [0, 0, 549, 2745]}}}  # the thesis's own rates


def test_fig7_8_with_the_rotor_inertia_the_differenced_loop_is_stable_but_not_k_at_thesis_rates():
    """With the drives' rotor inertia the differenced 19.8 ms loop is stable; k's rates decide.

    J_r of fig7_6.yaml and fig7_2.yaml's rule applied to R + J_r: linearised radius 0.930 at
    x(0) with the differenced velocity (without J_r: 1.106), so the light wrist, not the
    law, is what the readings destabilise. k at the thesis's own rates: 1.08 (unstable;
    fig7_8 so diverges at joint 5), at x 0.1: 0.9993. (Not adopted, fig7_7.yaml says why.)
    """
    scenario = _scenario('fig7_8', RULE_WITH_ROTOR_INERTIA)
    q = np.zeros(scenario.model.dof)
    thesis_rates = _k_rates(scenario.servo.adaptive)
    tenth = _k_rates(scenario.servo.adaptive, 0.1)
    radius = {name: _sampled_loop_radius(scenario, q, True, rates, ROTOR_INERTIA_KG_M2)
              for name, rates in (('none', (0.0, 0.0)), ('thesis', thesis_rates),
                                  ('tenth', tenth))}
    assert radius['none'] < 0.95 and radius['thesis'] > 1.05 and radius['tenth'] < 1.0, radius


def test_fig7_8_has_less_error_at_t_than_fig7_7_with_emulation_on():
    """7-8 has less error at T than 7-7 with emulation on.

    Emulated hardware: at T = 1.6 s 7-8's largest joint error (0.043 rad) is well below
    7-7's (0.158 rad, the lag and overshoot the thesis reports for 7-7).
    """
    emulated = {name: _experiment(_scenario(name))[1]['run']['experiment']
                for name in ('fig7_7', 'fig7_8')}
    assert (emulated['fig7_8']['error_at_reference_end']
            < 0.5 * emulated['fig7_7']['error_at_reference_end'])
    assert math.isfinite(emulated['fig7_8']['rms_error_norm'])


#: (4-3) with fig7_2.yaml's W, Q2 in place of fig7_8's adaptive law (K2 = W, K1 = Q2).
TRACKING_4_3 = {'servo': {'adaptive': None,
                          'gains': {'W': [326, 197, 8.6, 23.7, 3.0, 2.97],
                                    'Q2': [22.8, 13.8, 0.602, 1.07, 0.21, 0.0588]}}}


def test_fig7_8_computed_torque_criteria_of_the_yaml_pass():
    """fig7_8_computed_torque.yaml: with the unknown 2 kg payload, (5-4)/(5-11) beats it.

    The shipped scenario's own criteria: computed torque's RMS error norm at least 3x the
    adaptive law's (measured 0.683 vs 0.073 rad, 9.3x), neither saturating.
    """
    scenario = _scenario('fig7_8_computed_torque')
    assert scenario.compared().servo.computed_torque is not None
    metrics = _with_compare(scenario)
    result = evaluate_criteria(metrics, scenario.pass_criteria, scenario.component_names)
    assert result['passed'], result


@pytest.mark.parametrize('hardware', ('emulated', 'ideal'))
def test_fig7_8_computed_torque_with_the_exact_model_beats_4_3(hardware):
    """Without the payload (the model exact), computed torque tracks better than (4-3).

    RMS error norm over 2.4 s, same designed bandwidth (omega_n = 20 rad/s, zeta = 0.7):
    emulated 0.0218 vs 0.132 rad, ideal 0.0014 vs 0.0175 rad; asked: at least 3x.
    """
    scenario = _scenario('fig7_8_computed_torque', {'events': []})
    computed, tracking = scenario.compared(), scenario.variant(TRACKING_4_3)
    if hardware == 'ideal':
        computed, tracking = (run.variant({'devices': None,
                                           'servo': {'velocity': {'source': 'measured'}}})
                              for run in (computed, tracking))
    rms = {name: _experiment(run)[1]['run']['experiment']['rms_error_norm']
           for name, run in (('computed', computed), ('tracking', tracking))}
    assert rms['tracking'] > 3.0 * rms['computed'], rms
