"""Compiled arithmetic of one (3-19)/(4-3)/(4-15) servo cycle, from y and J to the torque.

    u = g(x) - J^T [ W e + Q2 (y_dot - y_ref_dot) + S int e ] - Q1 x_dot

Done with numpy this is a dozen small-array calls per cycle, each with a
fixed cost of about a microsecond; here it is one compiled call reading the
buffer of :func:`~takegaki_control.model.chain_kernel.servo_pass` (y and J)
and writing every quantity the cycle records into one caller-allocated array.
The servo uses it for the plain law (no adaptation, no computed torque, no
periodic component); the other laws keep their numpy code.
"""

from typing import Any

import numpy as np

from takegaki_control.model.compiled import njit

#: Entries of the law constants before the gain matrices: m, n, y offset, J offset, feedforward.
_HEADER = 5


def pack_law(W: np.ndarray, Q2: np.ndarray, Q1: np.ndarray, S: np.ndarray,
             effort_limits: np.ndarray, value_offset: int, jacobian_offset: int,
             velocity_feedforward: bool) -> np.ndarray:
    """Pack the gains, effort limits and buffer offsets into the array ``law_pass`` reads.

    Args:
        W: (m x m) task stiffness.
        Q2: (m x m) task damping.
        Q1: (n x n) joint damping.
        S: (m x m) integral gain.
        effort_limits: (n,) torque limits, N m (inf where none).
        value_offset: Where y (m,) starts in the ``servo_pass`` buffer.
        jacobian_offset: Where J (m x n, row-major) starts in that buffer.
        velocity_feedforward: Damp y_dot - y_ref_dot (4-3) rather than y_dot.
    """
    m, n = W.shape[0], Q1.shape[0]
    header = [m, n, value_offset, jacobian_offset, 1.0 if velocity_feedforward else 0.0]
    return np.concatenate([header, np.ravel(W), np.ravel(Q2), np.ravel(Q1), np.ravel(S),
                           effort_limits]).astype(np.float64)


def law_layout(m: int, n: int) -> dict:
    """Where each output of ``law_pass`` sits in its array: name -> slice (or index)."""
    layout: dict[str, Any] = {}
    start = 0
    for name, size in (('y_dot', m), ('error', m), ('error_rate', m), ('task_force', m),
                       ('torque_unclamped', n), ('torque', n), ('saturated', n)):
        layout[name] = slice(start, start + size)
        start += size
    layout['potential_energy'] = start
    layout['finite'] = start + 1
    layout['size'] = start + 2
    return layout


@njit(cache=True, nogil=True)
def half_quadratic_form(vector: np.ndarray, vector_offset: int, matrix: np.ndarray,
                        matrix_offset: int, m: int) -> float:
    """1/2 v^T M v in one fixed order of sums: (v^T M) column by column, then times v.

    Args:
        vector: Holds v (m,) from ``vector_offset``.
        vector_offset: Where v starts.
        matrix: Holds M (m x m, row-major) from ``matrix_offset``.
        matrix_offset: Where M starts.
        m: Size of v.
    """
    energy = 0.0
    for c in range(m):
        row = 0.0
        for r in range(m):
            row += vector[vector_offset + r] * matrix[matrix_offset + r * m + c]
        energy += row * vector[vector_offset + c]
    return 0.5 * energy


def spring_energy(error: np.ndarray, stiffness: np.ndarray) -> float:
    """The spring term 1/2 e^T W e of the Lyapunov function H (SPEC 2.2), J.

    Summed as :func:`law_pass` sums it, so the plain law's kernel, the numpy
    laws and bag replay give the same bits on every CPU (numpy's ``e @ W @ e``
    rounds differently where its BLAS fuses multiply-adds).

    Args:
        error: (m,) task error e.
        stiffness: (m x m) stiffness W (or K2 with adaptation, Kp of computed torque).
    """
    vector = np.ascontiguousarray(error, dtype=np.float64)
    matrix = np.ascontiguousarray(stiffness, dtype=np.float64).ravel()
    return float(half_quadratic_form(vector, 0, matrix, 0, vector.shape[0]))


@njit(cache=True, nogil=True)
def law_pass(buffer: np.ndarray, joint_velocity: np.ndarray, reference_position: np.ndarray,
             reference_velocity: np.ndarray, gravity: np.ndarray, integral: np.ndarray,
             integral_started: bool, constants: np.ndarray,
             out: np.ndarray) -> None:  # pragma: no cover - compiled
    """One cycle of the plain law into ``out`` (laid out as ``law_layout(m, n)``).

    Args:
        buffer: The cycle's ``servo_pass`` buffer (y and J at the offsets in ``constants``).
        joint_velocity: (n,) x_dot used by the law.
        reference_position: (m,) y_ref.
        reference_velocity: (m,) y_ref_dot.
        gravity: (n,) the gravity term of the law (g(x) or the bias), N m.
        integral: (m,) running integral of the error; used if ``integral_started``.
        integral_started: Whether S int e acts (4-15).
        constants: From ``pack_law``.
        out: (``law_layout(m, n)['size']``,) y_dot, e, the damped rate, the task
            force, the unclamped and clamped torque, 1.0 where clamped, 1/2 e^T W e,
            and 1.0 if every unclamped torque is finite (else the clamp is not done).
    """
    m = int(constants[0])
    n = int(constants[1])
    y0 = int(constants[2])
    j0 = int(constants[3])
    feedforward = constants[4] != 0.0
    w0 = _HEADER
    q20 = w0 + m * m
    q10 = q20 + m * m
    s0 = q10 + n * n
    l0 = s0 + m * m
    y_dot, error, rate, force = 0, m, 2 * m, 3 * m
    unclamped, torque, saturated = 4 * m, 4 * m + n, 4 * m + 2 * n
    potential = 4 * m + 3 * n
    for r in range(m):
        value = 0.0
        for k in range(n):
            value += buffer[j0 + r * n + k] * joint_velocity[k]
        out[y_dot + r] = value
        out[error + r] = buffer[y0 + r] - reference_position[r]
        out[rate + r] = value - reference_velocity[r] if feedforward else value
    for r in range(m):
        stiff = 0.0
        damp = 0.0
        for c in range(m):
            stiff += constants[w0 + r * m + c] * out[error + c]
            damp += constants[q20 + r * m + c] * out[rate + c]
        value = stiff + damp  # W e + Q2 (y_dot - y_ref_dot)
        if integral_started:
            integral_force = 0.0
            for c in range(m):
                integral_force += constants[s0 + r * m + c] * integral[c]
            value += integral_force  # (4-15)
        out[force + r] = value
    out[potential] = half_quadratic_form(out, error, constants, w0, m)  # 1/2 e^T W e
    finite = True
    for k in range(n):
        transposed = 0.0
        for r in range(m):
            transposed += buffer[j0 + r * n + k] * out[force + r]
        damping = 0.0
        for c in range(n):
            damping += constants[q10 + k * n + c] * joint_velocity[c]
        value = gravity[k] - transposed - damping  # (3-19)
        out[unclamped + k] = value
        finite = finite and np.isfinite(value)
    out[potential + 1] = 1.0 if finite else 0.0
    if finite:
        for k in range(n):
            limit = constants[l0 + k]
            value = out[unclamped + k]
            clamped = min(max(value, -limit), limit)
            out[torque + k] = clamped
            out[saturated + k] = 1.0 if clamped != value else 0.0
