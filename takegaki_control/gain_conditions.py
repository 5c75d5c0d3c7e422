"""Gain conditions at one configuration: integral gain (4-20) and LQ optimality (4-13).

Both concern the variational system of chapter 4 linearised at a configuration
x (slowly varying reference, terms in y_dot dropped), written in the task
coordinates y = f(x) of the servo system:

    C^-1 dy'' + G dy = J^-T du,   C = J R^-1 J^T  (4-2),  G = d2V/dy2 (at rest),

where R is the inertia matrix (an offline check: inverting R is fine here, it
never happens in a law) and G is the potential's Hessian in task coordinates,
the thesis's G_bar of (4-14) (B of (4-2) at zero momentum): with g_y = J^-T g_x,
d2V/dx2 = J^T G J + sum_k (g_y)_k d2f_k/dx2, so

    G = J^-T (d2V/dx2 - sum_k (g_y)_k d2f_k/dx2) J^-1,

which needs as many task components as joints and J invertible at x (the
thesis's setting). d2f_k/dx2 is zero for joint and linear coordinates and is
taken by central differences of the exact Jacobian otherwise.
"""

import numpy as np

from takegaki_control.errors import ConfigError
from takegaki_control.task import JointCoordinate, LinearJointMap, TaskSpace
from takegaki_control.validation import float_vector, gain_matrix

JACOBIAN_STEP = 1e-5
CONDITION_LIMIT = 1e8
PSD_TOLERANCE = 1e-10


def _task_space(model, task_space):
    if isinstance(task_space, TaskSpace):
        return task_space
    return TaskSpace.from_spec(model, task_space)


def task_dynamics(model, task_space, q):
    """J, C = J R^-1 J^T and G = d2V/dy2 of the linearised task-space system at ``q``.

    Args:
        model: The robot model.
        task_space: A ``TaskSpace`` or its spec (preset name or component list).
        q: Joint positions (rad or m).

    Returns:
        dict: ``jacobian``, ``C``, ``task_inertia`` (C^-1), ``G`` (all ndarrays).

    Raises:
        ConfigError: J is not square, or singular at ``q``; or a component needs a
            sensor reading (the measured crank angle).
    """
    space = _task_space(model, task_space)
    q = float_vector('configuration', q, model.dof)
    if space.needs_measurements:
        raise ConfigError('servo_system', list(space.names),
                          'a measured component (crank) has no model Jacobian to check')
    if space.dimension != model.dof:
        raise ConfigError('servo_system', list(space.names),
                          f'(4-13)/(4-20) need as many task components as joints ({model.dof})')
    kinematics = model.kinematics(q)
    _, jacobian = space.evaluate(kinematics)
    if np.linalg.cond(jacobian) > CONDITION_LIMIT:
        raise ConfigError('configuration', q.tolist(),
                          'the task Jacobian is singular here; G = d2V/dy2 is undefined')
    inertia = kinematics.mass_matrix()
    c_matrix = jacobian @ np.linalg.solve(inertia, jacobian.T)
    c_matrix = 0.5 * (c_matrix + c_matrix.T)
    hessian_x = kinematics.gravity_hessian()
    linear = all(isinstance(c, (JointCoordinate, LinearJointMap)) for c in space.coordinates)
    if not linear:
        gravity_y = np.linalg.solve(jacobian.T, kinematics.gravity())
        second = np.empty((space.dimension, model.dof, model.dof))
        for j in range(model.dof):
            step = np.zeros(model.dof)
            step[j] = JACOBIAN_STEP
            second[:, :, j] = (space.jacobian(q + step) - space.jacobian(q - step)) / (
                2.0 * JACOBIAN_STEP)
        second = 0.5 * (second + np.swapaxes(second, 1, 2))
        hessian_x = hessian_x - np.einsum('k,kij->ij', gravity_y, second)
    inverse = np.linalg.inv(jacobian)
    g_matrix = inverse.T @ hessian_x @ inverse
    g_matrix = 0.5 * (g_matrix + g_matrix.T)
    task_inertia = np.linalg.inv(c_matrix)
    return {'jacobian': jacobian, 'C': c_matrix, 'task_inertia': 0.5 * (
        task_inertia + task_inertia.T), 'G': g_matrix}


def _extreme(matrix, smallest=True):
    values = np.linalg.eigvalsh(0.5 * (matrix + matrix.T))
    return float(values[0] if smallest else values[-1])


def integral_gain_condition(model, task_space, W, Q, S, q):
    """(4-20): q_m (g_m + w_m) > s_M / c_m for the integral gain S of (4-15).

    The closed loop (4-16) has the characteristic equation (4-17),
    |C^-1 l^3 + Q l^2 + (G + W) l + S| = 0. For a root l with vector a, the
    Rayleigh quotients a*Xa/a*a give a real cubic whose Hurwitz condition
    a2 a1 > a3 a0 holds whenever q_m (g_m + w_m) > s_M / c_m (q_m, g_m, w_m the
    smallest eigenvalues of Q, G, W; s_M the largest of S; c_m the smallest of
    C), with Q > 0 and S > 0 keeping every coefficient positive. Also reported:
    the sharper q_m lambda_min(G + W) > s_M / c_m (Weyl: lambda_min(G + W) >=
    g_m + w_m) and the exact eigenvalues of the linearised (4-16).

    Args:
        model: The robot model.
        task_space: ``TaskSpace`` or spec of the servo system (m = dof components).
        W, Q, S: Task-space stiffness, damping and integral gains (m x m or diagonals).
        q: The configuration at the final target, joint positions.

    Returns:
        dict: the eigenvalues, both sides, ``holds``, ``holds_sharper`` and the
        linearised system's ``max_real_part`` / ``linearised_stable``.
    """
    space = _task_space(model, task_space)
    m = space.dimension
    W = gain_matrix('W', W, m)
    Q = gain_matrix('Q', Q, m)
    S = gain_matrix('S', S, m)
    dynamics = task_dynamics(model, space, q)
    c_matrix, g_matrix = dynamics['C'], dynamics['G']
    q_m, w_m, s_m_small = _extreme(Q), _extreme(W), _extreme(S)
    g_m, c_m, s_big = _extreme(g_matrix), _extreme(c_matrix), _extreme(S, smallest=False)
    sharper = _extreme(g_matrix + W)
    lhs, rhs = q_m * (g_m + w_m), s_big / c_m
    # (4-16): d/dt (dy, dy', dy'') with the integral state differentiated away.
    zero, identity = np.zeros((m, m)), np.eye(m)
    system = np.block([[zero, identity, zero], [zero, zero, identity],
                       [-c_matrix @ S, -c_matrix @ (g_matrix + W), -c_matrix @ Q]])
    eigenvalues = np.linalg.eigvals(system)
    # A singular S leaves one exact zero root per null direction (an integral that
    # is never fed back); those are not instabilities of the loop.
    nullity = int(np.sum(np.linalg.eigvalsh(S) <= PSD_TOLERANCE * max(1.0, s_big)))
    order = np.argsort(np.abs(eigenvalues))
    relevant = eigenvalues[order[nullity:]]
    max_real = float(np.max(relevant.real)) if len(relevant) else -np.inf
    positive = q_m > 0.0 and s_m_small > 0.0
    return {
        'equation': '(4-20)',
        'configuration': np.asarray(q, dtype=float).tolist(),
        'q_m': q_m, 'g_bar_m': g_m, 'w_m': w_m, 's_M': s_big, 'c_m': c_m,
        'lhs': lhs, 'rhs': rhs, 'margin': lhs - rhs,
        'holds': bool(positive and lhs > rhs),
        'lambda_min_G_plus_W': sharper,
        'holds_sharper': bool(positive and q_m * sharper > rhs),
        'S_positive_definite': bool(s_m_small > 0.0),
        'max_real_part': max_real,
        'linearised_stable': bool(max_real < 0.0),
        'C': c_matrix.tolist(), 'G_bar': g_matrix.tolist(),
    }


def tracking_optimality_conditions(model, task_space, W, Q, q):
    """(4-13): sufficient conditions for (W, Q) to be LQ-optimal gains at ``q``.

    §4.2 linearises at q, dx'' = -R^-1 G dx + R^-1 du (4-6) (here in task
    coordinates: R -> C^-1, G -> d2V/dy2), and asks when du = -K2 dx - K1 dx'
    (K2 = W, K1 = Q) is the optimal regulator of the cost (4-8) with state
    weight T = diag(T11, T22) (T12 = 0) and input weight S. Choosing X22 = R in
    the Riccati equation (4-9) gives S = K1^-1 and (4-12):

        T11 = G K1^-1 K2 + K2 K1^-1 G + K2 K1^-1 K2,   X11 = K2 + G,
        T22 = K1 - (R K1^-1 K2 + K2 K1^-1 R),   X12 = K2 K1^-1 R,

    hence the thesis's conditions (4-13): K1 > 0, K2 + G > 0, T22 > 0. (The OCR
    of (4-12)_3 reads R^-1 S K2 + K2 S R^-1; re-deriving gives R S K2 + K2 S R,
    consistent with (4-13).) For the weights to be a proper LQ problem T11 must
    also be positive semi-definite and the Riccati solution X positive definite;
    (4-13) implies both when G >= 0 (and the matrices commute) but not in general
    (e.g. scalar G < 0 < K2 < -2 G gives T11 < 0). Both verdicts are reported.

    Args:
        model: The robot model.
        task_space: ``TaskSpace`` or spec of the servo system (m = dof components).
        W, Q: Task-space stiffness K2 and damping K1 (m x m or diagonals).
        q: Joint positions of the configuration checked.

    Returns:
        dict: smallest eigenvalues of K1, K2 + G, T22, T11 and X; ``thesis_conditions``
        (4-13), ``lq_optimal`` (complete), the weights and the Riccati residual.
    """
    space = _task_space(model, task_space)
    m = space.dimension
    k2 = gain_matrix('W', W, m)
    k1 = gain_matrix('Q', Q, m)
    dynamics = task_dynamics(model, space, q)
    inertia, g_matrix = dynamics['task_inertia'], dynamics['G']
    k1_min = _extreme(k1)
    result = {
        'equation': '(4-13)',
        'configuration': np.asarray(q, dtype=float).tolist(),
        'K1_min_eigenvalue': k1_min,
        'K2_plus_G_min_eigenvalue': _extreme(k2 + g_matrix),
    }
    if k1_min <= 0.0:
        result.update({'T22_min_eigenvalue': None, 'T11_min_eigenvalue': None,
                       'X_min_eigenvalue': None, 'thesis_conditions': False,
                       'lq_optimal': False, 'weights': None, 'riccati_residual': None})
        return result
    k1_inverse = np.linalg.inv(k1)
    t22 = k1 - (inertia @ k1_inverse @ k2 + k2 @ k1_inverse @ inertia)
    t11 = g_matrix @ k1_inverse @ k2 + k2 @ k1_inverse @ g_matrix + k2 @ k1_inverse @ k2
    x12 = k2 @ k1_inverse @ inertia
    x_matrix = np.block([[k2 + g_matrix, x12], [x12.T, inertia]])
    t22_min, t11_min, x_min = _extreme(t22), _extreme(t11), _extreme(x_matrix)
    scale = max(1.0, float(np.abs(t11).max()))
    # Riccati residual A^T X + X A - X B S^-1 B^T X + T with S^-1 = K1 (a self-check).
    r_inverse = np.linalg.inv(inertia)
    zero, identity = np.zeros((m, m)), np.eye(m)
    a_matrix = np.block([[zero, identity], [-r_inverse @ g_matrix, zero]])
    b_matrix = np.vstack([zero, r_inverse])
    weight = np.block([[t11, zero], [zero, t22]])
    residual = (a_matrix.T @ x_matrix + x_matrix @ a_matrix
                - x_matrix @ b_matrix @ k1 @ b_matrix.T @ x_matrix + weight)
    thesis = bool(result['K2_plus_G_min_eigenvalue'] > 0.0 and t22_min > 0.0)
    result.update({
        'T22_min_eigenvalue': t22_min,
        'T11_min_eigenvalue': t11_min,
        'X_min_eigenvalue': x_min,
        'thesis_conditions': thesis,
        'lq_optimal': bool(thesis and t11_min >= -PSD_TOLERANCE * scale and x_min > 0.0),
        'weights': {'T11': t11.tolist(), 'T22': t22.tolist(), 'S': k1_inverse.tolist()},
        'riccati_residual': float(np.abs(residual).max()),
    })
    return result
