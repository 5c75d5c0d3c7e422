"""Gain certificates: (3-40) proven on boxes, mu of 3.5, (4-20), (4-13), check-gains."""

import argparse
import json
import math

import os
import subprocess
import sys

from conftest import ARM6_URDF, domain_range, ROOT, SI_URDF
import numpy as np
import pytest
from takegaki_control import ConfigError, RobotModel
from takegaki_control.certificates.gain_certificates import (add_check_gains_subcommand,
                                                             check_gains, format_report,
                                                             integral_gain_condition,
                                                             joint_pd_certificate,
                                                             region_of_attraction,
                                                             tracking_optimality_conditions)
from takegaki_control.certificates.gain_conditions import task_dynamics
from takegaki_control.certificates.trig_potential import TrigPotential
from takegaki_control.cli import main
from takegaki_control.errors import ConfigTypeError, TakegakiError
from takegaki_control.runners.scenario import deep_merge, Scenario
import yaml

ABSOLUTE = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 1, 1, 0], [0, 1, 1, 1]], dtype=float)
G2 = (2.0 * 0.3 + 2.5 * 0.6) * 9.8     # 20.58 N m: S.I d2V/dtheta2^2 = G2 cos(theta2)
G3 = (1.5 * 0.25 + 0.5) * 9.8          # 8.575 N m
G4 = 0.15 * 9.8                        # 1.47 N m
G1_W = [0.0, 10.5, 9.5, 5.7]           # thesis (G.1), Fig. 6-2
G1_Q = [0.0, 9.0, 6.0, 3.5]            # thesis (G.2)
THETA_TARGET = [0.0, 0.52, 0.52, 0.52]
ABSOLUTE_SYSTEM = [{'name': 'theta1', 'weights': {'joint1': 1}},
                   {'name': 'theta2', 'weights': {'joint2': 1}},
                   {'name': 'theta3', 'weights': {'joint2': 1, 'joint3': 1}},
                   {'name': 'theta4', 'weights': {'joint2': 1, 'joint3': 1, 'joint4': 1}}]
PENDULUM_MASS, PENDULUM_ARM, PENDULUM_INERTIA = 2.0, 0.5, 0.02
PENDULUM = f"""<robot name="pendulum"><link name="base"/>
  <joint name="swing" type="continuous"><parent link="base"/><child link="bob"/>
    <axis xyz="0 1 0"/></joint>
  <link name="bob"><inertial><origin xyz="0 0 -{PENDULUM_ARM}"/>
    <mass value="{PENDULUM_MASS}"/>
    <inertia ixx="0.01" iyy="{PENDULUM_INERTIA}" izz="0.01" ixy="0" ixz="0" iyz="0"/>
  </inertial></link></robot>"""
MGL = PENDULUM_MASS * 9.8 * PENDULUM_ARM


@pytest.fixture(scope='module')
def si():
    """The S.I model."""
    return RobotModel.from_urdf(SI_URDF)


@pytest.fixture(scope='module')
def arm():
    """The 6-DOF arm."""
    return RobotModel.from_urdf(ARM6_URDF)


@pytest.fixture(scope='module')
def pendulum():
    """A 1-DOF pendulum: V = -m g l cos x, inertia I_c + m l^2 about the pivot."""
    return RobotModel.from_urdf(PENDULUM)


@pytest.fixture(scope='module')
def g1_certificate(si):
    """(3-40) for the thesis's (G.1) gains on S.I's absolute angles."""
    return joint_pd_certificate(si, G1_W, joint_map=ABSOLUTE)


def _smallest_eigenvalues(model, stiffness, points, joints):
    hessian = np.array([model.gravity_hessian(q) for q in points])
    matrices = stiffness[None] + hessian
    return np.linalg.eigvalsh(matrices[:, joints][:, :, joints])[:, 0]


def _sample_boxes(boxes, count, rng):
    chosen = boxes[rng.integers(0, len(boxes), count)]
    fraction = rng.uniform(0.0, 1.0, chosen[:, 0].shape)
    fraction[: count // 4] = np.round(fraction[: count // 4])  # corners and edges too
    return chosen[:, 0] + fraction * (chosen[:, 1] - chosen[:, 0])


@pytest.mark.parametrize('urdf', [SI_URDF, ARM6_URDF], ids=['si_4dof', 'arm_6dof'])
def test_trig_potential_is_the_model_potential(urdf):
    """V, g and d2V/dx2 of the trigonometric polynomial equal the model's at random q."""
    model = RobotModel.from_urdf(urdf)
    potential = TrigPotential(model)
    points = np.random.default_rng(1).uniform(-3.0, 3.0, size=(30, model.dof))
    np.testing.assert_allclose(potential.potential(points),
                               [model.potential(q) for q in points], atol=1e-12)
    np.testing.assert_allclose(potential.gradient(points),
                               [model.gravity(q) for q in points], atol=1e-12)
    np.testing.assert_allclose(potential.hessian(points),
                               [model.gravity_hessian(q) for q in points], atol=1e-12)


def test_azimuth_does_not_enter_the_potential(si):
    """S.I's joint1 (vertical axis) is found absent from V: only joints 2-4 are active."""
    assert TrigPotential(si).active.tolist() == [1, 2, 3]


@pytest.mark.parametrize('urdf', [SI_URDF, ARM6_URDF], ids=['si_4dof', 'arm_6dof'])
def test_box_bounds_hold_on_samples(urdf):
    """Basis-product variation/remainder bounds, entry bounds and chain bounds hold on samples."""
    model = RobotModel.from_urdf(urdf)
    potential = TrigPotential(model)
    rng = np.random.default_rng(2)
    centres = rng.uniform(-3.0, 3.0, size=(15, model.dof))
    halves = rng.uniform(0.0, 0.8, size=(15, model.dof))
    variation, remainder = potential.box_bounds(centres, halves)
    entries = potential.hessian_entry_bound(centres, halves)
    active = potential.active
    for c, h, var, rem, entry in zip(centres, halves, variation, remainder, entries):
        points = c + h * rng.uniform(-1.0, 1.0, size=(300, model.dof))
        tables, centre_tables = potential.tables(points, 1), potential.tables(c[None], 1)
        phi = potential.products(tables, potential.hessian_index)
        phi_c = potential.products(centre_tables, potential.hessian_index)
        gradient = np.stack([potential.products(centre_tables, potential.hessian_index,
                                                [int(k == p) for k in range(len(active))])[0]
                             for p in range(len(active))])
        linear = phi_c + (points - c)[:, active] @ gradient
        assert np.all(np.abs(phi - phi_c) <= var + 1e-12)
        assert np.all(np.abs(phi - linear) <= rem + 1e-12)
        assert np.all(np.abs(potential.hessian(points)) <= entry + 1e-9)
    points = rng.uniform(-3.0, 3.0, size=(2000, model.dof))
    by_largest_index = np.diag(potential.derivative_bound)
    index = np.arange(model.dof)
    for position, joint in enumerate(active):
        largest = np.maximum(np.maximum.outer(index, index), joint)
        for order in (1, 2):   # third and fourth derivatives of V
            sampled = np.abs(potential.hessian_derivative(points, position, order)).max(axis=0)
            assert np.all(sampled <= by_largest_index[largest] + 1e-9)


def test_g1_gains_are_not_certified(g1_certificate):
    """(G.1), W = diag(0, 10.5, 9.5, 5.7) on theta, is flagged: W2 < g2 = 20.58 N m.

    The smallest eigenvalue of W + d2V/dtheta2 is W2 - g2 at theta2 = pi, joint1
    is free (W1 = 0, no gravity), and the certified box around the target is
    |q2| < arccos(-W2/g2) = 2.1065 rad (q3, q4 anything), to the search resolution.
    """
    certificate = g1_certificate
    assert not certificate.certified_globally
    assert certificate.verdict == 'violated'
    assert certificate.min_eigenvalue == pytest.approx(10.5 - G2, abs=1e-6)
    assert certificate.free_joints == ['joint1']
    bound = math.acos(-10.5 / G2)
    low, high = certificate.region[:, 1]
    assert -bound <= low < -bound + 0.03 and bound - 0.03 < high <= bound
    np.testing.assert_allclose(certificate.region[:, [0, 2, 3]],
                               [[-np.pi] * 3, [np.pi] * 3])
    assert certificate.is_certified([0.0, 2.0, 3.0, -3.0])
    assert not certificate.is_certified([0.0, 2.2, 0.0, 0.0])
    assert 0.5 < certificate.certified_fraction < bound / np.pi


def test_twice_the_gravity_bound_is_certified(si):
    """W_i = 2 g_i on S.I's absolute angles is proven for every configuration (torus)."""
    certificate = joint_pd_certificate(si, [0.0, 2 * G2, 2 * G3, 2 * G4], joint_map=ABSOLUTE)
    assert certificate.certified_globally and certificate.complete
    assert certificate.min_eigenvalue == pytest.approx(G4, abs=1e-6)  # min_i W_i - g_i
    assert certificate.is_certified([0.3, -3.1, 3.1, 1.0])


def test_offered_stiffness_certifies(arm):
    """The reported scale factor and diagonal-dominance stiffness both certify the 6-DOF arm."""
    thesis = [116, 52, 12, 311, 8, 50.5]       # Fig. 7-2 joint gains
    first = joint_pd_certificate(arm, thesis, max_boxes=200)
    assert first.verdict == 'undecided'        # sampled min > 0 but not proven in budget
    assert first.min_eigenvalue > 0.0
    scaled = joint_pd_certificate(arm, np.array(thesis) * first.certifying_scale * 1.001)
    assert scaled.certified_globally
    dominant = joint_pd_certificate(arm, first.sufficient_stiffness * 1.001, max_boxes=1)
    assert dominant.certified_globally


@pytest.mark.parametrize('case', ['g1', 'tight', 'relative', 'arm'])
def test_certified_boxes_are_sound(si, arm, g1_certificate, case):
    """Sampling lambda_min(K + d2V/dx2) inside certified boxes never finds a value <= 0.

    And sampling inside boxes reported violated never finds a positive one.
    """
    rng = np.random.default_rng(7)
    if case == 'g1':
        model, stiffness, certificate = si, ABSOLUTE.T @ np.diag(G1_W) @ ABSOLUTE, g1_certificate
    elif case == 'tight':      # W3 - g3 = 0.025: a hair's margin
        W = [0.0, 20.0, G3 + 0.025, 2.0]
        model, stiffness = si, ABSOLUTE.T @ np.diag(W) @ ABSOLUTE
        certificate = joint_pd_certificate(si, W, joint_map=ABSOLUTE, max_boxes=6000)
    elif case == 'relative':   # W on the relative angles, joint1 stiff: nothing free
        W = [1.0, 10.5, 9.5, 5.7]
        model, stiffness = si, np.diag(W)
        certificate = joint_pd_certificate(si, W, max_boxes=6000)
    else:
        W = [116, 52, 4, 311, 8, 50.5]
        model, stiffness = arm, np.diag(W)
        certificate = joint_pd_certificate(arm, W, max_boxes=1500)
    joints = certificate._active
    assert len(certificate.certified_boxes)
    points = _sample_boxes(certificate.certified_boxes, 3000, rng)
    assert _smallest_eigenvalues(model, stiffness, points, joints).min() > 0.0
    if len(certificate.violated_boxes):
        points = _sample_boxes(certificate.violated_boxes, 1000, rng)
        assert _smallest_eigenvalues(model, stiffness, points, joints).max() < 0.0
    if certificate.region is not None:
        points = certificate.region[0] + rng.uniform(0.0, 1.0, (2000, model.dof)) * (
            certificate.region[1] - certificate.region[0])
        assert _smallest_eigenvalues(model, stiffness, points, joints).min() > 0.0


def _v0(model, W, matrix, target, q):
    """(3-34) by hand in y = M q."""
    inverse = np.linalg.inv(matrix)
    x_ref = inverse @ target
    y = matrix @ q
    return (model.potential(q) - model.potential(x_ref) - model.gravity(x_ref) @ (q - x_ref)
            + 0.5 * (y - target) @ np.diag(W) @ (y - target))


def test_mu_is_a_lower_bound_on_the_boundary(si):
    """The mu of (G.1) is below V0 at every sampled boundary point and within tolerance of it."""
    region = region_of_attraction(si, G1_W, THETA_TARGET, joint_map=ABSOLUTE)
    rng = np.random.default_rng(11)
    target = np.array(THETA_TARGET)
    values = []
    for _ in range(3000):
        y = target + rng.uniform(-np.pi, np.pi, 4)
        face = rng.integers(1, 4)                      # theta1 is free: not a face
        y[face] = target[face] + rng.choice([-np.pi, np.pi])
        values.append(_v0(si, G1_W, ABSOLUTE, target, np.linalg.solve(ABSOLUTE, y)))
    assert region.mu <= min(values)
    assert region.mu <= region.mu_sampled <= region.mu + 1e-3 * region.mu
    assert region.mu_sampled == pytest.approx(region.potential(region.mu_at), abs=1e-9)
    assert region.controlled.tolist() == [1, 2, 3]
    assert region.convex == 'violated'                # W2 < g2: V0 not convex
    assert region.contains(np.linalg.solve(ABSOLUTE, target))
    assert not region.contains(np.linalg.solve(ABSOLUTE, target + [0, 2.5, 0, 0]))


@pytest.mark.parametrize('target, W', [(0.5, 15.0), (-2.0, 12.0), (1.0, 3.0)])
def test_pendulum_mu_is_analytic(pendulum, target, W):
    """1-DOF: mu = min of V0 at x_ref +- pi = 2 mgl cos x_ref - pi mgl |sin x_ref| + W pi^2 / 2."""
    region = region_of_attraction(pendulum, [W], [target])
    expected = (2 * MGL * math.cos(target) - math.pi * MGL * abs(math.sin(target))
                + 0.5 * W * math.pi ** 2)
    assert region.mu == pytest.approx(expected, abs=1e-9)
    assert region.mu_sampled == pytest.approx(expected, abs=1e-9)
    assert region.convex == ('certified' if W > MGL else 'violated')


def test_starts_with_v0_below_mu_stay_and_converge(pendulum):
    """Simulated (3-36) on the pendulum from rest where V0 < mu: stays in A, reaches the target."""
    W, Q, target = 15.0, 3.0, 0.5
    region = region_of_attraction(pendulum, [W], [target])
    start = target - 2.4                          # V0 < mu here, but far from the target
    assert region.contains([start]) and not region.contains([target - 3.0])
    inertia = PENDULUM_INERTIA + PENDULUM_MASS * PENDULUM_ARM ** 2
    bias = MGL * math.sin(target)

    def acceleration(x, v):
        return (bias - W * (x - target) - Q * v - MGL * math.sin(x)) / inertia

    x, v, step, worst = start, 0.0, 1e-3, 0.0
    for _ in range(20000):                       # 20 s of RK4
        k1 = (v, acceleration(x, v))
        k2 = (v + 0.5 * step * k1[1], acceleration(x + 0.5 * step * k1[0], v + 0.5 * step * k1[1]))
        k3 = (v + 0.5 * step * k2[1], acceleration(x + 0.5 * step * k2[0], v + 0.5 * step * k2[1]))
        k4 = (v + step * k3[1], acceleration(x + step * k3[0], v + step * k3[1]))
        x += step / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        v += step / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        worst = max(worst, abs(x - target))
    assert worst < math.pi
    assert abs(x - target) < 1e-6


def test_integral_condition_by_hand(pendulum):
    """(4-20) on the pendulum: q_m (g_m + w_m) = Q (mgl cos x + W), s_M / c_m = S (I + m l^2)."""
    W, Q, S, x = 10.0, 3.0, 20.0, 0.4
    result = integral_gain_condition(pendulum, 'joint', [W], [Q], [S], [x])
    inertia = PENDULUM_INERTIA + PENDULUM_MASS * PENDULUM_ARM ** 2
    assert result['g_bar_m'] == pytest.approx(MGL * math.cos(x))
    assert result['c_m'] == pytest.approx(1.0 / inertia)
    assert result['lhs'] == pytest.approx(Q * (MGL * math.cos(x) + W))
    assert result['rhs'] == pytest.approx(S * inertia)
    assert result['holds']
    roots = np.roots([inertia, Q, MGL * math.cos(x) + W, S])      # (4-17)
    assert result['max_real_part'] == pytest.approx(roots.real.max())
    big = integral_gain_condition(pendulum, 'joint', [W], [Q], [300.0], [x])
    assert not big['holds'] and not big['linearised_stable']   # S too large: unstable


def test_integral_condition_on_absolute_angles(si):
    """On S.I's theta: G_bar = diag(0, g2 cos th2, g3 cos th3, g4 cos th4), C = M R^-1 M^T."""
    theta = np.array([0.3, 0.52, 0.9, -0.4])
    q = np.linalg.solve(ABSOLUTE, theta)
    result = integral_gain_condition(si, ABSOLUTE_SYSTEM, [1, 13, 12.5, 8], [1, 13.5, 8.5, 3],
                                     [1, 2, 2, 1], q)
    expected = np.diag([0.0, G2 * math.cos(theta[1]), G3 * math.cos(theta[2]),
                        G4 * math.cos(theta[3])])
    np.testing.assert_allclose(result['G_bar'], expected, atol=1e-12)
    c_matrix = ABSOLUTE @ np.linalg.solve(si.mass_matrix(q), ABSOLUTE.T)
    np.testing.assert_allclose(result['C'], c_matrix, rtol=1e-12, atol=1e-14)
    assert result['c_m'] == pytest.approx(np.linalg.eigvalsh(c_matrix)[0])
    assert result['lhs'] == pytest.approx(1.0 * (np.diag(expected).min() + 1.0))
    assert result['rhs'] == pytest.approx(2.0 / result['c_m'])


def test_task_hessian_is_d2v_dy2(si):
    """G of a Cartesian task equals the second derivative of V along y (through exact IK)."""
    system = ['x', 'y', 'z', ABSOLUTE_SYSTEM[3]]
    q = np.array([0.1, -0.3, 1.5, 0.37])
    dynamics = task_dynamics(si, system, q)
    from takegaki_control import TaskSpace
    space = TaskSpace.from_spec(si, system)
    y0 = space.value(q)

    def potential_at(y):
        x = q.copy()
        for _ in range(50):
            value, jacobian = space.evaluate(x)
            x = x + np.linalg.solve(jacobian, y - value)
        return si.potential(x)

    step = 1e-4
    numeric = np.empty((4, 4))
    for i in range(4):
        for j in range(4):
            ei, ej = step * np.eye(4)[i], step * np.eye(4)[j]
            numeric[i, j] = (potential_at(y0 + ei + ej) - potential_at(y0 + ei - ej)
                             - potential_at(y0 - ei + ej) + potential_at(y0 - ei - ej)) / (
                4 * step * step)
    np.testing.assert_allclose(dynamics['G'], numeric, atol=2e-4)


def test_tracking_optimality_conditions(pendulum):
    """(4-13) on the pendulum: weights that make (W, Q) LQ-optimal, and the thesis's gap.

    At the hanging pose the conditions hold, X solves the Riccati equation (4-9)
    and S^-1 B^T X returns (K2, K1) = (W, Q). Inverted (G = -mgl), a K2 with
    -G < K2 < -2G satisfies (4-13) but needs T11 < 0: not a proper LQ problem.
    """
    W, Q = 14.0, 30.0
    hanging = tracking_optimality_conditions(pendulum, 'joint', [W], [Q], [0.0])
    assert hanging['thesis_conditions'] and hanging['lq_optimal']
    assert hanging['riccati_residual'] < 1e-9
    inertia = PENDULUM_INERTIA + PENDULUM_MASS * PENDULUM_ARM ** 2
    assert hanging['T22_min_eigenvalue'] == pytest.approx(Q - 2 * inertia * W / Q)
    t11, x12 = np.array(hanging['weights']['T11']), W / Q * inertia
    assert t11[0, 0] == pytest.approx((2 * MGL * W + W * W) / Q)
    gain = np.array(hanging['weights']['S']) ** -1 / inertia * np.array([x12, inertia])
    np.testing.assert_allclose(gain.ravel(), [W, Q])
    inverted = tracking_optimality_conditions(pendulum, 'joint', [W], [Q], [math.pi])
    assert -(-MGL) < W < -2 * (-MGL)
    assert inverted['thesis_conditions'] and not inverted['lq_optimal']
    assert inverted['T11_min_eigenvalue'] < 0.0
    weak = tracking_optimality_conditions(pendulum, 'joint', [W], [1.0], [0.0])
    assert not weak['thesis_conditions']            # T22 = 1 - 2 R W < 0


# Fig. 6-2's law is (3-36): the gravity bias g(x_bar) is held at the target.
FLAT_G1 = {'urdf': 'si_4dof.urdf', 'servo_system': ABSOLUTE_SYSTEM,
           'gains': {'W': G1_W, 'Q2': G1_Q}, 'target': THETA_TARGET, 'gravity_bias': 'target'}
# A scenario as `takegaki run` reads it: name and duration_s are needed there too.
SCENARIO = {'name': 'check', 'duration_s': 1.0}
SCENARIO_G1 = {**SCENARIO, 'arm': {'urdf': 'si_4dof.urdf', 'initial_positions': [0, 0, 0, 0]},
               'servo': {'system': ABSOLUTE_SYSTEM, 'gains': {'W': G1_W, 'Q2': G1_Q},
                         'reference': {'kind': 'step', 'target': THETA_TARGET},
                         'gravity_bias': 'target'}}


@pytest.mark.parametrize('config', [FLAT_G1, SCENARIO_G1], ids=['flat', 'scenario'])
def test_check_gains_flags_g1(config):
    """check-gains flags (G.1) as not certified, with a certified region and mu, as JSON."""
    result = check_gains(config)
    json.dumps(result)
    pd = result['checks']['(3-40)']
    assert pd['verdict'] == 'violated' and not pd['certified_globally']
    assert pd['min_eigenvalue'] == pytest.approx(10.5 - G2, abs=1e-6)
    assert 2.07 < pd['region']['joint2'][1] <= math.acos(-10.5 / G2)
    assert result['checks']['(3-34)']['mu'] > 0.0
    assert result['checks']['(4-20)'] == {'skipped': 'no integral gain S'}
    assert not result['passed'] and result['verdict'] == 'fail'
    text = format_report(result)
    assert 'NOT certified: violated' in text and 'joint2 in [-2.' in text


@pytest.mark.parametrize('config', [FLAT_G1, os.path.join(ROOT, 'config', 'scenarios',
                                                          'fig6_2.yaml')],
                         ids=['flat', 'fig6_2.yaml'])
def test_g1_acceptance(config):
    """(G.1) is not globally certified: min eigenvalue W2 - g2 = -10.08, region |q2| < 2.098."""
    result = check_gains(config)
    pd = result['checks']['(3-40)']
    assert not pd['certified_globally']
    assert round(pd['min_eigenvalue'], 2) == -10.08
    assert round(pd['region']['joint2'][1], 3) == 2.098
    assert round(pd['region']['joint2'][0], 3) == -2.098


def test_check_gains_certifies_large_gains_and_cartesian():
    """Twice the gravity bound passes (3-40); a Cartesian servo skips (3-40) and runs (4-13)."""
    config = dict(FLAT_G1, gains={'W': [0.0, 2 * G2, 2 * G3, 2 * G4], 'Q': [0, 20, 10, 5]})
    assert check_gains(config)['checks']['(3-40)']['certified_globally']
    cartesian = {**SCENARIO,
                 'arm': {'urdf': 'si_4dof.urdf', 'initial_positions': [0.0, -0.3, 1.2, 1.57],
                         'initial_positions_frame': 'absolute'},
                 'servo': {'system': ['x', 'y', 'z', ABSOLUTE_SYSTEM[3]],
                           'gains': {'W': [30, 30, 30, 5], 'Q2': [15, 20, 15, 5],
                                     'S': [1, 1, 1, 0.1]},
                           'reference': {'delta': [0.4, 0.3, 0.2, 0.0]}}}
    result = check_gains(cartesian)
    assert 'skipped' in result['checks']['(3-40)']
    space_target = np.array(result['target'])
    assert space_target[3] == pytest.approx(1.57)
    assert result['checks']['(4-13)']['thesis_conditions']
    assert 'holds' in result['checks']['(4-20)']


def test_check_gains_cli(tmp_path):
    """The check-gains subcommand reads a YAML file, prints JSON and exits 1 for (G.1)."""
    path = tmp_path / 'g1.yaml'
    path.write_text(yaml.safe_dump(dict(FLAT_G1, max_boxes=3000)))
    parser = argparse.ArgumentParser()
    add_check_gains_subcommand(parser.add_subparsers(dest='command'))
    arguments = parser.parse_args(['check-gains', str(path), '--json'])
    assert arguments.handler(arguments) == 1


def test_configuration_errors(si):
    """Bad inputs are ConfigErrors naming the field."""
    with pytest.raises(ConfigError) as error:
        joint_pd_certificate(si, [1.0, 2.0])
    assert error.value.field == 'W'
    with pytest.raises(ConfigError) as error:
        joint_pd_certificate(si, [1.0] * 4, lower=[0.0] * 4, upper=[-1.0] * 4)
    assert error.value.field == 'lower'
    with pytest.raises(ConfigError) as error:
        region_of_attraction(si, [1.0], [0.0], joint_map=[[0, 1, 0, 0]])
    assert error.value.field == 'joint_map'
    with pytest.raises(ConfigError) as error:
        check_gains({'servo_system': 'joint', 'gains': {'W': 1.0}})
    assert error.value.field == 'urdf'
    with pytest.raises(ConfigError) as error:
        check_gains(dict(FLAT_G1, gains={'Q2': G1_Q}))
    assert error.value.field == 'gains.W'


PARAMS = os.path.join(ROOT, 'config', 'params')
PRISMATIC = """<robot name="slider"><link name="base"/>
  <joint name="lift" type="prismatic"><parent link="base"/><child link="carriage"/>
    <axis xyz="0 0 1"/><limit lower="-0.5" upper="0.5" effort="100" velocity="1"/></joint>
  <link name="carriage"><inertial><origin xyz="0 0 0"/><mass value="3.0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>
  </inertial></link></robot>"""
LIMITED_PENDULUM = PENDULUM.replace('type="continuous"', 'type="revolute"').replace(
    '<axis xyz="0 1 0"/>', '<axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="50" '
    'velocity="3"/>')


def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_ros_parameter_files_are_read():
    """The servo's ROS parameter files give their delta, cylinder_centre and gravity_bias."""
    path = os.path.join(PARAMS, 'cacs_si.yaml')
    with open(path, encoding='utf-8') as stream:
        q0 = yaml.safe_load(stream)['bridge']['ros__parameters']['initial_positions']
    cacs = check_gains(path)
    assert cacs['gravity_bias'] == 'current'
    assert cacs['target_from_delta'] and cacs['initial_positions_given']
    hand = np.array(cacs['target'][:3]) - np.array([0.4, 0.3, 0.2])
    start = RobotModel.from_urdf(SI_URDF).kinematics(np.array(q0)).hand_position
    np.testing.assert_allclose(hand, start, atol=1e-12)      # y(q0 of the bridge) + delta
    assert '(4-13)' in cacs['checks'] and 'skipped' not in cacs['checks']['(4-13)']
    assert 'q0 = 0 assumed' not in format_report(cacs)
    path = os.path.join(PARAMS, 'cycs_si.yaml')
    with open(path, encoding='utf-8') as stream:
        centre = yaml.safe_load(stream)['servo']['ros__parameters']['cylinder_centre']
    cycs = check_gains(path)
    assert np.any(centre) and cycs['cylinder_centre'] == pytest.approx(centre)
    assert cycs['checks']['(4-13)']['thesis_conditions']
    jcs = check_gains(os.path.join(PARAMS, 'jcs_si.yaml'))
    assert jcs['gravity_bias'] == 'target'
    assert jcs['checks']['(3-40)']['verdict'] == 'violated'
    assert jcs['checks']['(3-34)']['mu'] > 0.0


def test_ros_parameters_with_bridge_and_full_matrix():
    """The bridge's initial_positions are the start; m*m entries of W read as a full matrix."""
    W = np.diag([0.0, 30.0, 20.0, 5.0])
    W[1, 2] = W[2, 1] = 2.0
    start = [0.0, -0.3, 1.5, -0.4]
    config = {'servo': {'ros__parameters': {
        'urdf_path': 'si_4dof.urdf', 'use_sim_time': True, 'gravity_bias': 'target',
        'servo_system': yaml.safe_dump(ABSOLUTE_SYSTEM, default_flow_style=True),
        'W': W.ravel().tolist(), 'Q2': [0.0, 9.0, 6.0, 3.5],
        'delta': [0.0, 0.1, 0.0, 0.0], 'apply_delta': True}},
        'bridge': {'ros__parameters': {'initial_positions': start}},
        'recorder': {'ros__parameters': {'output_dir': '/tmp/x'}}}
    result = check_gains(config, max_boxes=200)
    assert result['initial_positions_given']
    np.testing.assert_allclose(result['target'], ABSOLUTE @ start + [0.0, 0.1, 0.0, 0.0])
    np.testing.assert_allclose(result['gains']['W'], W)
    config['servo']['ros__parameters']['W'] = [1.0, -2.0, 3.0, 4.0]
    with pytest.raises(ConfigError) as error:
        check_gains(config)
    assert error.value.field == 'servo.ros__parameters.W'


def test_nothing_checked_is_not_a_pass(tmp_path):
    """With every check skipped the verdict is 'nothing checked' and the CLI exits 1."""
    config = {'urdf': 'si_4dof.urdf', 'servo_system': ['x', 'y', 'z', ABSOLUTE_SYSTEM[3]],
              'gains': {'W': [30, 30, 30, 5], 'Q2': [15, 20, 15, 5]}}
    result = check_gains(config)
    assert all('skipped' in check for check in result['checks'].values())
    assert result['verdict'] == 'nothing checked' and not result['passed']
    text = format_report(result)
    assert 'nothing was checked' in text and 'all checks that ran pass' not in text
    assert main(['check-gains', _write(tmp_path, 'c.yaml', yaml.safe_dump(config))]) == 1


def test_gravity_bias_decides_the_law():
    """'current' skips (3-40)/3.5 (law (3-19)) and uses G_bar = 0; 'target' keeps G_bar."""
    current = check_gains(dict(FLAT_G1, gravity_bias='current'))
    for key in ('(3-40)', '(3-34)'):
        assert 'gravity_bias: target' in current['checks'][key]['skipped']
        assert '(3-19)' in current['checks'][key]['skipped']
    optimality = current['checks']['(4-13)']
    assert optimality['G_bar_source'] == 'zero'
    assert optimality['K2_plus_G_min_eigenvalue'] == pytest.approx(min(G1_W[1:]))
    assert "G_bar = 0 (gravity_bias 'current'" in format_report(current)
    target = check_gains(FLAT_G1)['checks']['(4-13)']
    assert target['G_bar_source'] == 'd2V/dy2'
    assert target['K2_plus_G_min_eigenvalue'] != pytest.approx(min(G1_W[1:]))
    scenario = dict(SCENARIO_G1, servo=dict(SCENARIO_G1['servo'], gravity_bias='reference'))
    reference = check_gains(scenario, max_boxes=300)
    assert reference['checks']['(3-40)']['gravity_bias'] == 'reference'
    assert 'once the reference has ended' in format_report(reference)
    default = check_gains({key: v for key, v in FLAT_G1.items() if key != 'gravity_bias'})
    assert default['gravity_bias'] == 'current'
    cartesian = {'urdf': 'si_4dof.urdf', 'servo_system': 'cartesian', 'gains': {'W': 1.0},
                 'gravity_bias': 'target'}
    with pytest.raises(ConfigError) as error:
        check_gains(cartesian)
    assert error.value.field == 'gravity_bias'
    with pytest.raises(ConfigError) as error:
        check_gains({**SCENARIO, 'arm': {'urdf': 'si_4dof.urdf'},
                     'servo': {'gains': {'W': 1.0}, 'gravity_bias': 'constant'}})
    assert error.value.field == 'servo.gravity_bias'


def test_region_is_not_a_torus_for_prismatic_joints(tmp_path):
    """3.5 is skipped for a prismatic joint gravity acts on, unless half_width is given."""
    config = {'urdf': _write(tmp_path, 'slider.urdf', PRISMATIC), 'gains': {'W': [50.0],
              'Q2': [5.0]}, 'target': [0.1], 'gravity_bias': 'target'}
    result = check_gains(config)
    assert 'prismatic joint lift' in result['checks']['(3-34)']['skipped']
    assert result['checks']['(3-40)']['certified_globally']
    own = check_gains(dict(config, half_width=[0.2]))
    assert own['checks']['(3-34)']['mu'] == pytest.approx(0.5 * 50.0 * 0.2 ** 2)
    assert '|y - y_ref| = [0.200]' in format_report(own)


def test_region_says_when_it_leaves_the_joint_limits(tmp_path):
    """A torus box past a revolute joint's limits is kept, and the report says so."""
    config = {'urdf': _write(tmp_path, 'limited.urdf', LIMITED_PENDULUM),
              'gains': {'W': [15.0], 'Q2': [3.0]}, 'target': [0.5], 'gravity_bias': 'target'}
    region = check_gains(config)['checks']['(3-34)']
    assert region['outside_joint_limits'] == ['swing']
    assert region['joint_range']['swing'] == pytest.approx([0.5 - np.pi, 0.5 + np.pi])
    assert 'outside the joint limits of swing' in format_report(check_gains(config))
    inside = check_gains(dict(config, half_width=[1.0]))['checks']['(3-34)']
    assert inside['outside_joint_limits'] == []


def test_convergence_needs_damping(tmp_path, pendulum):
    """Convex V0 alone gives 'stay in A'; only with Q > 0 are the starts said to converge."""
    config = {'urdf': _write(tmp_path, 'pendulum.urdf', PENDULUM),
              'gains': {'W': [15.0], 'Q2': [0.0]}, 'target': [0.5], 'gravity_bias': 'target'}
    undamped = check_gains(config)
    region = undamped['checks']['(3-34)']
    assert region['convex'] == 'certified' and not region['converges']
    text = format_report(undamped)
    assert 'converge to the target' not in text and 'convergence not proven' in text
    damped = check_gains(dict(config, gains={'W': [15.0], 'Q2': [3.0]}))
    assert damped['checks']['(3-34)']['converges']
    assert 'those starts converge to the target' in format_report(damped)
    assert not region_of_attraction(pendulum, [15.0], [0.5]).converges
    assert region_of_attraction(pendulum, [15.0], [0.5], Q=[3.0]).converges


def test_box_errors_name_the_field():
    """A box must be a mapping {lower, upper}; its errors name box, box.lower, box.upper."""
    with pytest.raises(ConfigTypeError) as error:
        check_gains(dict(FLAT_G1, box=[0, 1]))
    assert error.value.field == 'box'
    cases = [({'lower': [0.0] * 3}, 'box.lower'), ({'upper': [0.0, 1.0]}, 'box.upper'),
             ({'lower': [1.0] * 4, 'upper': [0.0] * 4}, 'box.lower'),
             ({'lowr': [0.0] * 4}, 'box.lowr')]
    for box, field in cases:
        with pytest.raises(ConfigError) as error:
            check_gains(dict(FLAT_G1, box=box))
        assert error.value.field == field


def test_zero_gravity(si):
    """gravity_mps2 0: V is identically 0, d2V/dx2 = 0, and W alone decides (3-40)."""
    weightless = RobotModel.from_urdf(SI_URDF, gravity_world=(0.0, 0.0, 0.0))
    potential = TrigPotential(weightless)
    points = np.random.default_rng(5).uniform(-3.0, 3.0, size=(5, 4))
    assert len(potential.active) == 0
    np.testing.assert_array_equal(potential.potential(points), 0.0)
    np.testing.assert_array_equal(potential.hessian(points), 0.0)
    result = check_gains(dict(FLAT_G1, gravity_mps2=0))
    assert result['checks']['(3-40)']['certified_globally']
    assert result['checks']['(3-40)']['min_eigenvalue'] == pytest.approx(min(G1_W[1:]))
    assert result['checks']['(4-13)']['K2_plus_G_min_eigenvalue'] == pytest.approx(
        min(G1_W[1:]))


@pytest.mark.parametrize('key, value', [('max_boxes', 'lots'), ('max_boxes', 0),
                                        ('half_width', -1), ('resolution_rad', 0.0),
                                        ('half_widht', 1.0)])
def test_config_errors_raise(tmp_path, key, value):
    """Bad search settings and unknown keys raise (exit 2), never become 'error' lines."""
    config = dict(FLAT_G1, **{key: value})
    with pytest.raises((ConfigError, ConfigTypeError)) as error:
        check_gains(config)
    assert error.value.field == key
    if key == 'half_widht':
        assert 'half_width' in error.value.reason            # the valid keys are listed
    assert main(['check-gains', _write(tmp_path, 'c.yaml', yaml.safe_dump(config))]) == 2


FIG6_2 = os.path.join(ROOT, 'config', 'scenarios', 'fig6_2.yaml')
# Edits of fig6_2.yaml that `takegaki run` rejects, and the field it names (deep-merged;
# None deletes a key). Issue 8 item 9 found check-gains passing the first three.
BAD_SCENARIOS = {
    'period_s 0': ({'period_s': 0}, 'period_s'),
    'kind stpe': ({'servo': {'reference': {'kind': 'stpe'}}}, 'servo.reference.kind'),
    'duration_s four': ({'duration_s': 'four'}, 'duration_s'),
    'no duration_s': ({'duration_s': None}, 'duration_s'),
    'no name': ({'name': None}, 'name'),
    'unknown section': ({'extra': 1}, 'scenario.extra'),
    'physics step above the period': ({'physics_step_s': 0.01}, 'physics_step_s'),
    'negative delay': ({'computation_delay_cycles': -1}, 'computation_delay_cycles'),
    'event without type': ({'events': [{'time_s': 1.0, 'link': 'link4', 'mass_kg': 1.0}]},
                           'events[0].type'),
    'criterion of no component': ({'pass_criteria': {'theta9.final_error': {'max': 1.0}}},
                                  'pass_criteria.theta9.final_error'),
    'unknown device': ({'devices': {'amplifer': {}}}, 'devices.amplifer'),
    'compare with a bad gain': ({'compare': {'servo': {'gains': {'W': [0, -1, 1, 1]}}}},
                                'compare.servo.gains.W'),
    'no such urdf': ({'arm': {'urdf': 'no_such_arm.urdf'}}, 'arm.urdf'),
    'short initial_positions': ({'arm': {'initial_positions': [0.0, 0.0]}},
                                'arm.initial_positions'),
    'unknown servo key': ({'servo': {'gravity_bais': 'target'}}, 'servo.gravity_bais'),
}


def _fig6_2(edit):
    with open(FIG6_2, encoding='utf-8') as stream:
        return deep_merge(yaml.safe_load(stream), edit)


@pytest.mark.parametrize('edit, field', list(BAD_SCENARIOS.values()), ids=list(BAD_SCENARIOS))
def test_check_gains_rejects_what_run_rejects(tmp_path, capsys, edit, field):
    """A scenario `takegaki run` rejects gets the same error from check-gains: field, reason, 2.

    Both transports of `takegaki run` and check-gains print the same message and exit 2;
    the scenario loader's own error is the reference.
    """
    path = _write(tmp_path, 'bad.yaml', yaml.safe_dump(_fig6_2(edit)))
    with pytest.raises(TakegakiError) as expected:
        Scenario.from_file(path)
    assert expected.value.field == field
    with pytest.raises(TakegakiError) as error:
        check_gains(path)
    assert type(error.value) is type(expected.value)
    assert (error.value.field, error.value.reason) == (field, expected.value.reason)
    capsys.readouterr()
    messages = {}
    for command in (['run', path, '--transport', 'inprocess', '--out', str(tmp_path / 'a')],
                    ['run', path, '--out', str(tmp_path / 'b')], ['check-gains', path]):
        assert main(command) == 2, command
        messages[' '.join(command)] = capsys.readouterr().err.split(': ', 1)[1]
    assert set(messages.values()) == {f'{expected.value}\n'}, messages


def test_valid_scenario_sections_are_read_and_used():
    """A scenario's events, criteria, devices and compare are read; the result is unchanged."""
    scenario = dict(SCENARIO_G1, events=[{'type': 'payload', 'time_s': 1.0, 'link': 'link4',
                                          'mass_kg': 1.0}],
                    pass_criteria={'theta2.final_error': {'max': 1e-3}}, devices={},
                    compare={'servo': {'gains': {'W': [0.0, 30.0, 20.0, 6.0]}}}, analysis={})
    plain = check_gains(SCENARIO_G1, max_boxes=200)
    full = check_gains(scenario, max_boxes=200)
    assert full['checks']['(3-40)'] == plain['checks']['(3-40)']
    assert full['checks']['(3-40)']['verdict'] == 'violated'


# Edits of cacs_si.yaml's servo parameters that the servo node rejects, and the parameter.
BAD_PARAMETERS = {
    'reference_kind stpe': ({'reference_kind': 'stpe'}, 'reference_kind'),
    'negative W': ({'W': [30.0, -30.0, 30.0, 5.0]}, 'W'),
    'W of 2 entries': ({'W': [30.0, 30.0]}, 'W'),
    'gravity_bias constant': ({'gravity_bias': 'constant'}, 'gravity_bias'),
    'target and delta': ({'target': [0.5, 0.3, 0.4, 1.0]}, 'target'),
    'no such urdf': ({'urdf_path': 'no_such_arm.urdf'}, 'urdf_path'),
    'servo_system typo': ({'servo_system': 'cartesain'}, 'servo_system'),
    'duration in reference_params': ({'reference_params': 'duration_s: 2'},
                                     'reference_params'),
    'unknown parameter': ({'gravity_bais': 'current'}, 'gravity_bais'),
    'velocity_cutoff_hz a string': ({'velocity_cutoff_hz': 'high'}, 'velocity_cutoff_hz'),
}


def _cacs(tmp_path, edit):
    with open(os.path.join(PARAMS, 'cacs_si.yaml'), encoding='utf-8') as stream:
        values = yaml.safe_load(stream)
    values['servo']['ros__parameters'].update(edit)
    return _write(tmp_path, 'params.yaml', yaml.safe_dump(values))


@pytest.mark.parametrize('edit, field', list(BAD_PARAMETERS.values()), ids=list(BAD_PARAMETERS))
def test_check_gains_rejects_what_the_servo_node_rejects(tmp_path, capsys, edit, field):
    """A parameter file the servo node rejects is an error naming the parameter (exit 2)."""
    path = _cacs(tmp_path, edit)
    with pytest.raises(TakegakiError) as error:
        check_gains(path)
    assert error.value.field == f'servo.ros__parameters.{field}'
    capsys.readouterr()
    assert main(['check-gains', path]) == 2
    assert f'servo.ros__parameters.{field}: ' in capsys.readouterr().err


@pytest.mark.ros
@pytest.mark.parametrize('name', ['reference_kind stpe', 'negative W', 'no such urdf'])
def test_the_servo_node_gives_check_gains_reason(tmp_path, name):
    """The servo node started on the same bad file exits 2 with the reason check-gains gives."""
    edit, field = BAD_PARAMETERS[name]
    path = _cacs(tmp_path, edit)
    with pytest.raises(TakegakiError) as error:
        check_gains(path)
    environment = dict(os.environ, ROS_DOMAIN_ID=str(domain_range(__file__)[0]),
                       ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONPATH=ROOT)
    node = subprocess.run([sys.executable, '-m', 'takegaki_control.ros.servo_node', '--ros-args',
                           '--params-file', path], env=environment, capture_output=True,
                          text=True, timeout=120, cwd=str(tmp_path))
    output = node.stdout + node.stderr
    assert node.returncode == 2, output
    assert f'{field}: {error.value.reason}' in output


def test_parameters_are_coerced_as_the_servo_node_declares_them(tmp_path):
    """integral_start: 1.6 (a number for a string parameter), which the node takes, is read."""
    path = _cacs(tmp_path, {'S': [1.0, 1.0, 1.0, 0.1], 'integral_start': 1.6})
    result = check_gains(path)
    assert result['gains']['S'][0][0] == 1.0
    assert 'holds' in result['checks']['(4-20)']


def test_shipped_names_are_found(tmp_path, monkeypatch):
    """check-gains takes a shipped scenario or parameter file by name, from any directory."""
    monkeypatch.chdir(tmp_path)
    assert check_gains('fig6_2.yaml', max_boxes=100)['servo_system'][1] == 'theta2'
    assert check_gains('cacs_si.yaml')['gravity_bias'] == 'current'
    with pytest.raises(ConfigError) as error:
        check_gains('fig6_99.yaml')
    assert error.value.field == 'config'
    assert 'config/scenarios or config/params' in error.value.reason


def test_free_components_are_left_out_of_4_13_and_4_20(si):
    """theta1 (no W, Q, S, no gravity) is left out; the subsystem keeps the other roots.

    The reduced (4-16) has exactly the nonzero roots of the full one (whose theta1
    roots are 0), and (4-13) then holds for (G.1), (G.2), where it failed on
    'min eig K1 = 0'. A gain-less component that gravity acts on is kept.
    """
    S = [0.0, 1.0, 1.0, 0.5]
    q = np.linalg.solve(ABSOLUTE, THETA_TARGET)
    result = integral_gain_condition(si, ABSOLUTE_SYSTEM, G1_W, G1_Q, S, q)
    assert result['components'] == ['theta2', 'theta3', 'theta4']
    assert result['left_out'] == ['theta1']
    dynamics = task_dynamics(si, ABSOLUTE_SYSTEM, q)
    c_matrix, g_matrix = dynamics['C'], dynamics['G']
    zero, identity = np.zeros((4, 4)), np.eye(4)
    full = np.block([[zero, identity, zero], [zero, zero, identity],
                     [-c_matrix @ np.diag(S), -c_matrix @ (g_matrix + np.diag(G1_W)),
                      -c_matrix @ np.diag(G1_Q)]])
    roots = np.linalg.eigvals(full)
    nonzero = roots[np.abs(roots) > 1e-8]
    assert len(nonzero) == 9
    assert result['max_real_part'] == pytest.approx(nonzero.real.max(), rel=1e-8)
    assert result['c_m'] == pytest.approx(np.linalg.eigvalsh(c_matrix[1:, 1:])[0])
    check = check_gains(dict(FLAT_G1, gains={'W': G1_W, 'Q2': G1_Q, 'S': S}), max_boxes=200)
    optimality = check['checks']['(4-13)']
    assert optimality['thesis_conditions'] and optimality['left_out'] == ['theta1']
    assert 'left out (theta1)' in format_report(check)
    weak = tracking_optimality_conditions(si, ABSOLUTE_SYSTEM, [0, 0, 9.5, 5.7],
                                          [0, 0, 6.0, 3.5], q)
    assert weak['ungained_components'] == ['theta2'] and not weak['thesis_conditions']


def test_hints_are_in_the_coordinates_of_w(si, g1_certificate):
    """On theta the hints are W > diag(0, g2, g3, g4) and the factor g2 / W2, and they certify.

    W - diag(s) > 0 is sufficient: a full W above diag(s) is proven too, and a
    map whose V(M^-1 y) is not a polynomial of y gets a bound that still certifies.
    """
    np.testing.assert_allclose(g1_certificate.sufficient_stiffness, [0.0, G2, G3, G4],
                               rtol=1e-8)
    assert g1_certificate.certifying_scale == pytest.approx(G2 / 10.5, rel=1e-8)
    assert joint_pd_certificate(si, np.array(G1_W) * G2 / 10.5 * 1.001,
                                joint_map=ABSOLUTE, max_boxes=1).certified_globally
    full = np.diag([0.0, G2, G3, G4]) * 1.001
    full[1:, 1:] += 2.0                                 # + a PSD coupling of theta2..4
    assert joint_pd_certificate(si, full, joint_map=ABSOLUTE, max_boxes=1).certified_globally
    text = format_report(check_gains(FLAT_G1, max_boxes=500))
    assert 's = [0.00, 20.58, 8.58, 1.47] on (theta1, theta2, theta3, theta4)' in text
    odd = np.diag([1.0, 2.0, 1.0, 1.0])
    hint = joint_pd_certificate(si, [0.0, 10.0, 5.0, 2.0], joint_map=odd, max_boxes=50)
    assert joint_pd_certificate(si, hint.sufficient_stiffness * 1.001, joint_map=odd,
                                max_boxes=1).certified_globally
