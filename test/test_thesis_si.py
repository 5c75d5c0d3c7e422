"""Closed-loop reproduction of the thesis's S.I simulations (SPEC §2.6, Figs. 6-2 … 6-13).

Every run is in-process and deterministic: the Servo at 1 ms (zero-order
hold) on the PyBullet plant with 1 ms physics steps, as the shipped
scenarios say. Each test checks the scenario's own pass criteria and the
thesis's claim as metric assertions; where our numbers differ from the
thesis the scenario YAML's comments say so.
"""

import math
import os
import warnings

import numpy as np
import pytest

from takegaki_control.analysis import compute_metrics, evaluate_criteria
from takegaki_control.runners.inprocess_runner import run_inprocess
from takegaki_control.runners.scenario import absolute_to_joint, Scenario
from takegaki_control.task import TaskSpace

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIOS = os.path.join(ROOT, 'config', 'scenarios')
# H of (3-19) (and of (3-36) with its gravity term) must not rise beyond the
# integration tolerance; measured: 0.0 J for (3-19), <= 2e-14 J for (3-36).
LYAPUNOV_TOLERANCE_J = 1e-9
THETA4 = {'name': 'theta4', 'weights': {'joint2': 1, 'joint3': 1, 'joint4': 1}}
SI_SYSTEM = ['x', 'y', 'z', THETA4]


class Runs:
    """Runs each scenario (and its comparison) once per test module."""

    def __init__(self):
        self._cache = {}

    def get(self, name):
        """Return (scenario, metrics with 'compare' if any, series, compare series)."""
        if name not in self._cache:
            scenario = Scenario.from_file(os.path.join(SCENARIOS, f'{name}.yaml'))
            self._cache[name] = self.run(scenario)
        return self._cache[name]

    @staticmethod
    def run(scenario):
        """Run a scenario and its comparison; return (scenario, metrics, series, compare)."""
        tolerance = scenario.analysis['tolerance']
        series = run_inprocess(scenario).series
        metrics = compute_metrics(series, tolerance)
        compare = None
        compared = scenario.compared()
        if compared is not None:
            compare = run_inprocess(compared).series
            metrics['compare'] = compute_metrics(compare, tolerance)
        return scenario, metrics, series, compare


@pytest.fixture(scope='module')
def runs():
    """Shared runs of the module."""
    return Runs()


def _passes(scenario, metrics):
    result = evaluate_criteria(metrics, scenario.pass_criteria, scenario.component_names)
    failed = {key: value for key, value in result['criteria'].items() if not value['passed']}
    assert result['passed'], f'{scenario.name} fails its pass criteria: {failed}'


def _component(metrics, name):
    return metrics['components'][name]


def test_fig6_2_overshoot_and_overdamping(runs):
    """Fig. 6-2, (3-36): theta2, theta3 overshoot, theta4 is overdamped; all settle.

    Thesis: "overshoot badly", settled at about 6 s. Ours: 7 % and 4 %
    overshoot, settled by 1.9 s (a faster, better-damped response).
    """
    scenario, metrics, _, _ = runs.get('fig6_2')
    _passes(scenario, metrics)
    assert _component(metrics, 'theta2')['overshoot'] > 0.05
    assert _component(metrics, 'theta3')['overshoot'] > 0.03
    assert _component(metrics, 'theta4')['overshoot'] < 1e-3
    assert all(_component(metrics, n)['settling_time_s'] < 6.0 for n in scenario.component_names)


def test_fig6_3_better_damping_than_fig6_2(runs):
    """Fig. 6-3: Q (G.3) reduces the theta2/theta3 overshoot and the settling time of 6-2."""
    scenario, metrics, _, _ = runs.get('fig6_3')
    _, reference, _, _ = runs.get('fig6_2')
    _passes(scenario, metrics)
    for name in ('theta2', 'theta3'):
        assert _component(metrics, name)['overshoot'] < 0.5 * _component(
            reference, name)['overshoot']
    assert (_component(metrics, 'theta2')['settling_time_s']
            < _component(reference, 'theta2')['settling_time_s'])


def test_fig6_4_settles_beats_fig6_2_and_continuous_gravity_is_sluggish(runs):
    """Fig. 6-4: settles, beats 6-2's overshoot; continuous g(x) settles theta2 > 2x later."""
    scenario, metrics, _, _ = runs.get('fig6_4')
    _, reference, _, _ = runs.get('fig6_2')
    _passes(scenario, metrics)
    for name in ('theta2', 'theta3', 'theta4'):
        component = _component(metrics, name)
        assert component['final_error'] < 1e-4
        assert component['settling_time_s'] < 2.0
    assert _component(metrics, 'theta2')['overshoot'] < 0.1 * _component(
        reference, 'theta2')['overshoot']
    sluggish = metrics['compare']['components']['theta2']['settling_time_s']
    assert sluggish > 2.0 * _component(metrics, 'theta2')['settling_time_s']


def test_fig6_5_smooth_arrival_in_about_2_s(runs):
    """Fig. 6-5, (3-19): x, y, z settle (2 % band) within 2.5 s, final error < 1 mm, smooth.

    Smooth: the overshoot of every moving component stays under 3 % of its move.
    """
    scenario, metrics, _, _ = runs.get('fig6_5')
    _passes(scenario, metrics)
    for name in ('x', 'y', 'z'):
        component = _component(metrics, name)
        assert component['settling_time_s'] < 2.5
        assert component['final_error'] < 1e-3
        assert component['overshoot'] < 0.03


@pytest.mark.parametrize('name', ['fig6_2', 'fig6_3', 'fig6_4', 'fig6_5'])
def test_regulation_lyapunov_function_never_rises(runs, name):
    """H of (3-19)/(3-36) (no payload, no constraint) rises by less than 1e-9 J."""
    _, metrics, series, _ = runs.get(name)
    assert metrics['run']['lyapunov_max_increase'] <= LYAPUNOV_TOLERANCE_J
    assert series['lyapunov'][-1] < 1e-3 * series['lyapunov'][0]


def test_fig6_6_tracks_the_line_then_overshoots(runs):
    """Fig. 6-6, (4-3): tracks the line within 4 cm, then x overshoots after 1.75 s."""
    scenario, metrics, series, _ = runs.get('fig6_6')
    _passes(scenario, metrics)
    during = compute_metrics(series, window_s=(0.0, 1.75))
    after = compute_metrics(series, window_s=(1.75, scenario.duration_s))
    for name in ('x', 'y', 'z'):
        assert during['components'][name]['max_error'] < 0.04
        assert during['components'][name]['overshoot'] == 0.0
    assert after['components']['x']['overshoot'] > 0.05
    assert all(after['components'][n]['final_error'] < 2e-3 for n in scenario.component_names)


def _centripetal_prediction(scenario):
    model = scenario.model
    task = TaskSpace.from_spec(model, ['r', 'phi', 'z', SI_SYSTEM[3]],
                               scenario.servo.cylinder_centre)
    q = scenario.initial_positions
    y, jacobian = task.evaluate(q)
    task_inertia = np.linalg.inv(jacobian @ np.linalg.solve(model.mass_matrix(q), jacobian.T))
    radius = y[0]
    speed = 2.0 * math.pi * radius / scenario.servo.reference.parameters['period_s']
    return task_inertia[0, 0] * speed ** 2 / radius / scenario.servo.gains.W[0, 0]


@pytest.mark.parametrize('name', ['fig6_7', 'fig6_7_r015', 'fig6_7_r035'])
def test_fig6_7_circle_holds_r_and_z(runs, name):
    """Figs. 6-7/6-8: over the turn r stays within 1 % of r, z within 2 mm (2.5 mm at 0.35 m).

    The remaining r error is the centripetal force of the task inertia over
    W_r (no acceleration feed-forward in (4-3)): within 20 % of
    (C^-1)_rr v^2 / (r W_r); the thesis calls r "held exactly".
    """
    scenario, metrics, series, _ = runs.get(name)
    _passes(scenario, metrics)
    radius = series['y'][0, 0]
    r_error = _component(metrics, 'r')['max_error']
    assert r_error < 0.01 * radius
    assert _component(metrics, 'z')['max_error'] < (0.002 if radius <= 0.2 else 0.0025)
    assert 0.8 < r_error / _centripetal_prediction(scenario) < 1.2
    turned = np.unwrap(series['y'][:, 1])
    assert turned[-1] - turned[0] == pytest.approx(2.0 * math.pi, abs=0.01)
    hand = series['hand_position']
    centre = np.asarray(scenario.servo.cylinder_centre)
    distance = np.hypot(hand[:, 0] - centre[0], hand[:, 1] - centre[1])
    assert np.max(np.abs(distance - radius)) < 0.01 * radius


@pytest.mark.parametrize('name', ['fig6_7_r015', 'fig6_7', 'fig6_7_r035'])
def test_fig6_7_integral_action_and_smooth_start_hold_r_within_1mm(runs, name):
    """Beyond the thesis: (4-15) on r and a smooth start keep r within 1 mm, z within 2 mm.

    The shipped comparison run (S_r = 6000, ramp_s = 1 s) cancels the nearly
    constant centripetal force along r that (4-3) alone leaves: measured r
    within 0.21 / 0.32 / 0.77 mm and z within 0.90 / 1.16 / 1.95 mm for
    r = 0.15 / 0.20 / 0.35 m, at least 2x better in r than the thesis's law,
    while the reference still turns 2π and φ stays within 0.05 rad of it.
    """
    scenario, metrics, _, compare = runs.get(name)
    improved = metrics['compare']
    assert _component(improved, 'r')['max_error'] < 0.001
    assert _component(improved, 'z')['max_error'] < 0.002
    assert _component(improved, 'r')['max_error'] < 0.5 * _component(metrics, 'r')['max_error']
    turned = np.unwrap(compare['y_ref'][:, 1])
    assert turned[-1] - turned[0] == pytest.approx(2.0 * math.pi, abs=1e-9)
    assert np.max(np.abs(compare['y_ref_dot'][[0, -1], 1])) < 1e-9
    assert _component(improved, 'phi')['max_error'] < 0.05


def test_fig6_10_adaptive_tracks_far_better_than_fixed(runs):
    """Fig. 6-10: fixed/adaptive rms error >= 2 (whole run) and >= 3.5 after T; K1, K2 ~ fixed.

    Measured ratios (fixed / adaptive rms error): x 2.4, y 2.4, z 2.4,
    theta4 9.0 over the run; x 14, y 4.4, z 3.7, theta4 12 over t >= T.
    K1 changes 1.5 % and K2 0.15 % (thesis: < 0.1 %); K3 changes O(1).
    """
    scenario, metrics, series, compare = runs.get('fig6_10')
    _passes(scenario, metrics)
    after = (2.0, scenario.duration_s)
    adaptive, fixed = compute_metrics(series, window_s=after), compute_metrics(compare,
                                                                               window_s=after)
    for name in ('x', 'y', 'z', 'theta4'):
        whole = metric_ratio(metrics, name)
        assert whole >= 2.0, (name, whole)
        late = (fixed['components'][name]['rms_error']
                / adaptive['components'][name]['rms_error'])
        assert late >= 3.5, (name, late)
    change = metrics['run']['adaptive_change']
    assert change['K1']['relative'] < 0.02
    assert change['K2']['relative'] < 0.002
    assert change['K3']['relative'] > 0.3
    assert metrics['compare']['components']['x']['overshoot'] > 0.05


def test_fig6_10_k1_change_is_the_velocity_error_the_law_integrates(runs):
    """Fig. 6-10: K1's change is γ1 ∫ f δẏᵀ dt (5-11)(i) of the run's own errors.

    The thesis's "K1 changes < 1/1000" needs ∫|δẏ|² dt < 5e-5 m²/s on S.I
    (ΔK1_ii ≈ γ1 (α + β/λ2) ∫δẏ_i² dt = 302 ∫δẏ_i² dt against K1 = 15).
    Even with the exact acceleration feed-forward K3(0) = C⁻¹ at x(0) the
    velocity-dependent forces that (5-4) does not model leave K1 changing
    more than 0.2 %, so that bar is below what the law can do on this arm
    (fig6_10.yaml shows it also contradicts K3 doing the work).
    """
    scenario, metrics, series, _ = runs.get('fig6_10')
    adaptive = scenario.servo.adaptive
    error, error_rate = series['error'], series['y_dot'] - series['y_ref_dot']
    gamma_alpha, gamma_beta = adaptive.gamma_alpha[0], adaptive.gamma_beta[0]
    gamma_f = (gamma_beta * adaptive.lambda1 / adaptive.lambda2 * error
               + (gamma_alpha + gamma_beta / adaptive.lambda2) * error_rate)  # γ1 f, (5-15)
    integrated = scenario.period_s * np.einsum('ti,tj->ij', gamma_f[1:], error_rate[1:])
    change = series['K1'][-1] - series['K1'][0]
    np.testing.assert_allclose(change, integrated, atol=1e-6 * np.abs(change).max())
    assert metrics['run']['adaptive_change']['K1']['relative'] > 1e-3
    _, task_inertia_gain = _task_inertia_gains(scenario)[1:]
    oracle = scenario.variant({'servo': {'adaptive': {'K3': task_inertia_gain.tolist()}},
                               'compare': None})
    oracle_metrics = Runs.run(oracle)[1]
    assert oracle_metrics['run']['adaptive_change']['K1']['relative'] > 2e-3


def metric_ratio(metrics, name, metric='rms_error'):
    """Comparison run's metric over this run's, for one component."""
    return (metrics['compare']['components'][name][metric]
            / metrics['components'][name][metric])


def test_fig6_11_k3_adaptation_clearly_better(runs):
    """Fig. 6-11: adapting K3 only gives >= 2x lower rms error than fixed K3 = -I.

    Measured ratios: x 2.5, y 3.6, z 3.7, theta4 6.7.
    """
    scenario, metrics, _, _ = runs.get('fig6_11')
    _passes(scenario, metrics)
    for name in ('x', 'y', 'z', 'theta4'):
        assert metric_ratio(metrics, name) >= 2.0
    change = metrics['run']['adaptive_change']
    assert change['K1']['absolute'] == 0.0 and change['K2']['absolute'] == 0.0


def _task_inertia_gains(scenario):
    """K1 = C^-1 Lambda1, K2 = C^-1 Lambda2 - d2V/dy2, K3 = C^-1 at x(0) (fig6_12.yaml)."""
    model = scenario.model
    task = TaskSpace.from_spec(model, scenario.servo.system)
    q0 = scenario.initial_positions
    _, jacobian = task.evaluate(q0)
    task_inertia = np.linalg.inv(jacobian @ np.linalg.solve(model.mass_matrix(q0), jacobian.T))

    def task_gravity(q):
        return np.linalg.solve(task.jacobian(q).T, model.gravity(q))

    step = 1e-6
    derivative = np.column_stack([(task_gravity(q0 + step * e) - task_gravity(q0 - step * e))
                                  / (2.0 * step) for e in np.eye(model.dof)])
    hessian = derivative @ np.linalg.inv(jacobian)
    hessian = 0.5 * (hessian + hessian.T)
    adaptive = scenario.servo.adaptive
    return (task_inertia * adaptive.lambda1, task_inertia * adaptive.lambda2 - hessian,
            task_inertia)


@pytest.mark.parametrize('name', ['fig6_12', 'fig6_13'])
def test_fig6_12_gains_are_the_task_inertia_at_x0(runs, name):
    """The YAML's K1, K2, K3 equal C^-1 Lambda1, C^-1 Lambda2 - d2V/dy2, C^-1 at x(0)."""
    scenario = Scenario.from_file(os.path.join(SCENARIOS, f'{name}.yaml'))
    expected = _task_inertia_gains(scenario)
    adaptive = scenario.servo.adaptive
    for given, wanted in zip((adaptive.K1, adaptive.K2, adaptive.K3), expected):
        np.testing.assert_allclose(given, wanted, rtol=2e-5, atol=1e-4)


def test_fig6_12_adaptive_is_close_to_exact(runs):
    """Fig. 6-12: without adaptation a small overshoot; with it within 2 % of the move.

    Measured: fixed overshoot x 2.2 %, y 3.8 %, theta4 error up to 54 mrad;
    adaptive max error <= 4.9 mm (of 0.3 m), theta4 <= 5 mrad (10x better).
    The same holds with gamma4 = 100 (the rate fig6_13.yaml needs).
    """
    scenario, metrics, _, _ = runs.get('fig6_12')
    _passes(scenario, metrics)
    assert metrics['compare']['components']['y']['overshoot'] > 0.03
    assert metric_ratio(metrics, 'theta4') > 5.0
    fast = scenario.variant({'servo': {'adaptive': {'gamma': [0, 0, 20, 100]}}})
    _, fast_metrics, _, _ = runs.run(fast.variant({'compare': None}))
    for name in ('x', 'y', 'z'):
        assert _component(metrics, name)['max_error'] < 0.006
        assert _component(fast_metrics, name)['max_error'] < 0.006


def test_fig6_13_payload_fixed_never_reaches_adaptive_does(runs):
    """Fig. 6-13: 2 kg on link 4 not in g(x): fixed gains end > 5 cm off, adaptive < 1 mm.

    Measured: fixed final z error 170 mm (theta4 0.36 rad); adaptive final
    errors < 0.25 mm, max z error 50 mm in the first 0.5 s while k takes up
    the load (k_z -> 19.6 N). With the thesis's printed gamma4 = 1 k adapts
    far too slowly: the adaptive run is still > 5 cm low at 3 s.
    """
    scenario, metrics, series, _ = runs.get('fig6_13')
    _passes(scenario, metrics)
    assert metrics['compare']['components']['z']['final_error'] > 0.05
    for name in scenario.component_names:
        assert _component(metrics, name)['final_error'] < 1e-3
    load_n = 2.0 * 9.8
    assert series['k'][-1, 2] == pytest.approx(load_n, rel=0.05)
    printed = scenario.variant({'servo': {'adaptive': {'gamma': [0, 0, 20, 1]}},
                                'compare': None})
    _, printed_metrics, _, _ = runs.run(printed)
    assert _component(printed_metrics, 'z')['final_error'] > 0.05


def _finite_warning_free_run(scenario):
    """Run ``scenario`` in process with numpy errors and warnings raised; (series, metrics).

    Asserts that every sample of the run is finite.
    """
    with np.errstate(all='raise'), warnings.catch_warnings():
        warnings.simplefilter('error')
        series = run_inprocess(scenario).series
    metrics = compute_metrics(series)
    assert metrics['run']['finite']
    return series, metrics


def _singular_scenario(name, initial, frame, delta):
    return Scenario.from_dict({
        'name': name,
        'arm': {'urdf': 'si_4dof.urdf', 'initial_positions': initial,
                'initial_positions_frame': frame},
        'servo': {'system': SI_SYSTEM, 'gains': {'W': [30, 30, 30, 5], 'Q2': [15, 20, 15, 5]},
                  'reference': {'kind': 'step', 'delta': delta}},
        'duration_s': 4.0,
    })


@pytest.mark.parametrize('case', ['start', 'through'])
def test_singular_configurations_give_finite_torques(case):
    """(3-19) at and through singular configurations: finite torques, no numpy warning.

    start: hanging straight down (hand on joint 1's axis, links aligned) to a
    reachable target. through: from the stretched arm theta = (0, .2, .2, .2)
    through the hanging configuration to its mirror image. Both converge
    (x, y, z within 0.5 mm) with H never rising.
    """
    if case == 'start':
        scenario = _singular_scenario('singular_start', [0, 0, 0, 0], 'joint',
                                      [0.3, 0.2, 0.3, 0.5])
    else:
        scenario = _singular_scenario('singular_through', [0, 0.2, 0.2, 0.2], 'absolute',
                                      [-2.8 * math.sin(0.2), 0.0, 0.0, -0.4])
    model = scenario.model
    assert np.linalg.matrix_rank(model.jacobian(scenario.initial_positions)[:3]) < 3
    series, metrics = _finite_warning_free_run(scenario)
    assert metrics['run']['max_abs_torque_nm'] < 25.0
    assert metrics['run']['lyapunov_max_increase'] <= LYAPUNOV_TOLERANCE_J
    for name in ('x', 'y', 'z'):
        assert _component(metrics, name)['final_error'] < 5e-4
    if case == 'through':
        assert series['y'][:, 0].min() < -0.27 and series['y'][:, 0].max() > 0.27


def test_cylindrical_start_on_the_axis_is_finite():
    """Cylindrical (r, phi, z, theta4) starting with the hand on the axis (r = 0): finite.

    On the axis r = |d_xy| has no gradient: its Jacobian row is zero (r is
    floored at 1e-9 m), so (3-19) has an equilibrium there and the hand stays
    on the axis instead of moving out to r = 5 cm. Finite and warning-free.
    """
    model_scenario = _singular_scenario('axis', [0.0, -0.3, 1.2, 1.57], 'absolute',
                                        [0.0, 0.0, 0.0, 0.0])
    q0 = absolute_to_joint(model_scenario.model, [0.0, -0.3, 1.2, 1.57])
    hand = model_scenario.model.kinematics(q0).hand_position
    scenario = model_scenario.variant({
        'duration_s': 1.0,
        'servo': {'system': ['r', 'phi', 'z', SI_SYSTEM[3]],
                  'cylinder_centre': [float(hand[0]), float(hand[1]), 0.0],
                  'gains': {'W': [200, 5, 15, 3], 'Q2': [200, 5, 15, 3]},
                  'reference': {'kind': 'step', 'delta': [0.05, 0.0, 0.0, 0.0]}}})
    series, metrics = _finite_warning_free_run(scenario)
    assert metrics['run']['max_abs_torque_nm'] < 50.0
    assert series['y'][:, 0].max() < 1e-6
