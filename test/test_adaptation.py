"""Adaptation laws (5-11) with f of (5-15) make the Lyapunov function (5-6) decrease."""

import numpy as np
import pytest
from takegaki_control.law.adaptation import AdaptiveCompensator
from takegaki_control.law.servo_config import AdaptiveConfig

LAMBDA1, LAMBDA2, ALPHA, BETA = 20.0, 125.0, 10.0, 10.0
GAMMA = np.array([30.0, 30.0, 20.0, 1.0])
C = np.array([[2.0, 0.5], [0.5, 1.0]])  # C = J R^-1 J^T of a linear test plant
DISTURBANCE = np.array([0.3, -0.2])


def _lyapunov_matrices(m):
    # X of (5-7) whose (5-9) f equals (5-15): X12 = beta l1/l2, X22 = alpha + beta/l2.
    x12 = BETA * LAMBDA1 / LAMBDA2
    x22 = ALPHA + BETA / LAMBDA2
    x11 = LAMBDA1 * x12 + LAMBDA2 * x22
    eye = np.eye(m)
    X = np.block([[x11 * eye, x12 * eye], [x12 * eye, x22 * eye]])
    Lam = np.block([[0 * eye, eye], [-LAMBDA2 * eye, -LAMBDA1 * eye]])
    D = -(Lam.T @ X + X @ Lam)
    return X, D


def _v(z, K1, K2, K3, k):
    """(5-6) with A = B = 0, Gamma1 = C K1, Gamma2 = C K2, Y_i = C^-1 / gamma_i (5-10)."""
    m = len(k)
    X, _ = _lyapunov_matrices(m)
    inverse = np.linalg.inv(C)
    terms = [(C @ K1 - LAMBDA1 * np.eye(m)), (C @ K2 - LAMBDA2 * np.eye(m)), (C @ K3 - np.eye(m))]
    value = z @ X @ z
    for gamma, term in zip(GAMMA[:3], terms):
        value += np.trace(term.T @ (inverse / gamma) @ term)
    offset = k + DISTURBANCE
    return value + offset @ C @ (inverse / GAMMA[3]) @ C @ offset


def test_lyapunov_derivative_is_minus_zDz():
    """Along the closed loop, dv/dt of (5-6) equals -z^T D z (D >= 0): the laws are right.

    The derivative is taken by a central difference of v along the state
    derivative: the plant's (5-5) for z = (e, de) and the compensator's own
    adaptation rates for K1, K2, K3, k.
    """
    config = AdaptiveConfig.from_dict({'gamma': GAMMA.tolist(), 'alpha': ALPHA, 'beta': BETA,
                                       'lambda1': LAMBDA1, 'lambda2': LAMBDA2}, 2)
    compensator = AdaptiveCompensator(config)
    rng = np.random.default_rng(0)
    _, D = _lyapunov_matrices(2)
    assert np.linalg.eigvalsh(D).min() >= 0.0
    for _ in range(20):
        error, error_rate, acceleration = rng.normal(size=(3, 2))
        K1, K2, K3 = rng.normal(size=(3, 2, 2)) * 5
        k = rng.normal(size=2)
        compensator.K1, compensator.K2, compensator.K3, compensator.k = (
            K1.copy(), K2.copy(), K3.copy(), k.copy())
        compensator.adapt(error, error_rate, acceleration, period_s=1.0)  # rates x 1 s
        rates = (compensator.K1 - K1, compensator.K2 - K2, compensator.K3 - K3,
                 compensator.k - k)
        force = -K1 @ error_rate - K2 @ error + K3 @ acceleration + k  # (5-4) bracket
        error_acceleration = C @ (force + DISTURBANCE) - acceleration  # (5-5)
        z = np.concatenate([error, error_rate])
        z_rate = np.concatenate([error_rate, error_acceleration])
        h = 1e-6
        states = [(z + s * h * z_rate, K1 + s * h * rates[0], K2 + s * h * rates[1],
                   K3 + s * h * rates[2], k + s * h * rates[3]) for s in (1, -1)]
        derivative = (_v(*states[0]) - _v(*states[1])) / (2 * h)
        assert derivative == pytest.approx(-z @ D @ z, rel=1e-5, abs=1e-5)


def test_task_force_sign_convention():
    """task_force is K1 de + K2 e - K3 a - k, the negative of the (5-4) bracket."""
    config = AdaptiveConfig.from_dict({'K1': 2.0, 'K2': 3.0, 'K3': 4.0, 'k': [1.0]}, 1)
    compensator = AdaptiveCompensator(config)
    force = compensator.task_force(np.array([1.0]), np.array([10.0]), np.array([100.0]))
    assert force[0] == 2.0 * 10 + 3.0 * 1 - 4.0 * 100 - 1.0
    assert compensator.task_force(np.array([1.0]), np.array([10.0]), np.array([100.0]),
                                  acceleration_on=False)[0] == 22.0


def test_product_form_equals_plain_form():
    """Rates given as (gamma3 alpha, gamma3 beta) products equal (gamma, alpha, beta)."""
    plain = AdaptiveConfig.from_dict({'gamma': [0, 0, 20, 1], 'alpha': 1.0, 'beta': 40.0}, 2)
    products = AdaptiveConfig.from_dict({'gamma_alpha': [0, 0, 20, 1],
                                         'gamma_beta': [0, 0, 800, 40]}, 2)
    np.testing.assert_array_equal(plain.gamma_alpha, products.gamma_alpha)
    np.testing.assert_array_equal(plain.gamma_beta, products.gamma_beta)
