"""Adaptive acceleration and disturbance compensation: (5-4), (5-11), (5-15)."""

from typing import Optional, TYPE_CHECKING

import numpy as np

from takegaki_control.model.compiled import njit

if TYPE_CHECKING:  # pragma: no cover - annotations only
    from takegaki_control.law.servo_config import AdaptiveConfig


class AdaptiveCompensator:
    """State and update of the adaptive gains K1, K2, K3 and k.

    The law (5-4) is u = g(x) + J^T {-K1 de - K2 e + K3 a_ref + k} with
    e = y - y_ref, de = y_dot - y_ref_dot, a_ref = y_ref_ddot. Adaptation
    (5-11), integrated once per servo cycle, after the cycle's torque used the
    gains: the rate at the cycle's sample times the time since the previous
    one (the rectangle rule of a sampled controller):
        dK1/dt = gamma1 f de^T,  dK2/dt = gamma2 f e^T,
        dK3/dt = -gamma3 f a_ref^T,  dk/dt = -gamma4 f,
    with f of (5-15) for diagonal Lambda:
        f_i = beta (lambda1_i / lambda2_i) e_i + (alpha + beta / lambda2_i) de_i,
    so gamma_L f = gamma_L beta (lambda1/lambda2) e + (gamma_L alpha + gamma_L beta/lambda2) de.

    Args:
        config: ``AdaptiveConfig``.
    """

    def __init__(self, config: 'AdaptiveConfig') -> None:
        """Start from the configured initial gains."""
        self.config = config
        self._coefficients: Optional[tuple] = None
        self.reset()

    def reset(self) -> None:
        """Back to the configured initial gains."""
        config = self.config
        self.K1 = config.K1.copy()
        self.K2 = config.K2.copy()
        self.K3 = config.K3.copy()
        self.k = config.k.copy()

    def task_force(self, error: np.ndarray, error_rate: np.ndarray,
                   reference_acceleration: np.ndarray,
                   acceleration_on: bool = True) -> np.ndarray:
        """Task-space term of (5-4) that J^T maps to torque, with the sign of W e.

        Returns:
            np.ndarray: K1 de + K2 e - K3 a_ref - k (so that u = g - J^T (this)).
        """
        force = self.K1 @ error_rate + self.K2 @ error - self.k
        if acceleration_on:
            force -= self.K3 @ reference_acceleration
        return force  # (5-4)

    def adapt(self, error: np.ndarray, error_rate: np.ndarray,
              reference_acceleration: np.ndarray, period_s: float,
              acceleration_on: bool = True) -> None:
        """Advance K1, K2, K3, k by one servo period (5-11)."""
        config = self.config
        if self._coefficients is None or self._coefficients[0] is not config:
            ratio = config.lambda1 / config.lambda2
            on_error = config.gamma_beta[:, None] * ratio[None, :]
            on_rate = config.gamma_alpha[:, None] + config.gamma_beta[:, None] / config.lambda2
            active = (config.gamma_alpha != 0.0) | (config.gamma_beta != 0.0)
            self._coefficients = (config, np.ascontiguousarray(on_error),
                                  np.ascontiguousarray(on_rate), active)
        _, on_error, on_rate, active = self._coefficients
        _adapt_in_place(self.K1, self.K2, self.K3, self.k, on_error, on_rate, active,
                        error, error_rate, reference_acceleration, period_s,
                        acceleration_on)


@njit(cache=True, nogil=True)
def _adapt_in_place(K1, K2, K3, k, on_error, on_rate, active, error, error_rate,
                    reference_acceleration, period_s, acceleration_on):
    """One sampled step of (5-11) on K1, K2, K3, k (in place).

    Row L of ``on_error``/``on_rate`` holds law L's gamma_L beta lambda1/lambda2
    and gamma_L alpha + gamma_L beta/lambda2, so that gamma_L f_i dt =
    (on_error[L, i] e_i + on_rate[L, i] de_i) dt, f of (5-15).
    """
    size = error.shape[0]
    for i in range(size):
        rate_1 = (on_error[0, i] * error[i] + on_rate[0, i] * error_rate[i]) * period_s
        rate_2 = (on_error[1, i] * error[i] + on_rate[1, i] * error_rate[i]) * period_s
        rate_3 = (on_error[2, i] * error[i] + on_rate[2, i] * error_rate[i]) * period_s
        for j in range(size):
            if active[0]:
                K1[i, j] += rate_1 * error_rate[j]  # (5-11)(i)
            if active[1]:
                K2[i, j] += rate_2 * error[j]  # (5-11)(ii)
            if active[2] and acceleration_on:
                K3[i, j] -= rate_3 * reference_acceleration[j]  # (5-11)(iii)
        if active[3]:
            k[i] -= (on_error[3, i] * error[i] + on_rate[3, i] * error_rate[i]) * period_s  # (iv)
