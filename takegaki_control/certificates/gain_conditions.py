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

G belongs in the linearisation only when the law's gravity bias is held
constant (g(x_bar) of (3-36), ``gravity_bias`` 'target'; 'reference', g(x_ref(t)),
is that once the reference has ended): the plant's gravity then varies with
dy and the bias does not. A law compensating g(x) at the current state
('current', (3-19)/(4-3)) cancels it exactly, and G = 0.

Free components. A component with no row in W, Q or S and none in G (the
S.I azimuth with W_1 = Q_1 = 0: gravity does not act on it either) carries no
force, so its row of C^-1 dy'' + Q dy' + (G + W) dy + S int dy = 0 reads
(C^-1 dy'')_f = 0; eliminating dy''_f leaves the controlled components c with
(C^-1)/(C^-1)_ff = (C_cc)^-1 as inertia (the Schur complement of an inverse is
the inverse of the block), i.e. the same system with C_cc, Q_cc, G_cc, W_cc,
S_cc, while the free component only follows. Both conditions are evaluated on
that subsystem, consistently with (3-40), which leaves out what neither W nor
gravity acts on. A component without gains that gravity acts on is kept: it
is not free, and the conditions then fail there.
"""

import numpy as np

from takegaki_control.errors import ConfigError
from takegaki_control.law.servo_config import GRAVITY_BIAS
from takegaki_control.task import JointCoordinate, LinearJointMap, TaskSpace
from takegaki_control.validation import choice, float_vector, gain_matrix

JACOBIAN_STEP = 1e-5
CONDITION_LIMIT = 1e8
PSD_TOLERANCE = 1e-10
ZERO_ROW_TOLERANCE = 1e-9  # relative to the largest entry: a row below it is zero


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


def _rows(matrix):
    """Whether each row of ``matrix`` has an entry above rounding."""
    scale = ZERO_ROW_TOLERANCE * max(1.0, float(np.abs(matrix).max(initial=0.0)))
    return np.any(np.abs(matrix) > scale, axis=1)


def g_bar(dynamics, gravity_bias):
    """G_bar of the linearisation for a gravity bias ('current': 0, else d2V/dy2).

    Args:
        dynamics: Output of ``task_dynamics``.
        gravity_bias: 'current', 'target' or 'reference' (``ServoConfig.gravity_bias``).
    """
    choice('gravity_bias', gravity_bias, GRAVITY_BIAS)
    if gravity_bias == 'current':
        return np.zeros_like(dynamics['G'])  # g(x) cancels gravity: (3-19), (4-3)
    return dynamics['G']


def controlled_components(gains, g_matrix, names):
    """The components the conditions are evaluated on, and those left out.

    Args:
        gains: The gain matrices (W, Q, S, ...; None entries ignored), m x m each.
        g_matrix: G_bar, m x m.
        names: Component names.

    Returns:
        dict: ``controlled`` (indices with a row in a gain, or in G_bar), ``left_out``
        (names of the free ones: no gain, no gravity) and ``ungained`` (names of
        components without gains that gravity acts on, kept).
    """
    gained = np.zeros(len(names), dtype=bool)
    for matrix in gains:
        if matrix is not None:
            gained |= _rows(matrix)
    gravity = _rows(g_matrix)
    controlled = np.flatnonzero(gained | gravity)
    return {'controlled': controlled,
            'left_out': [names[i] for i in np.flatnonzero(~gained & ~gravity)],
            'ungained': [names[i] for i in np.flatnonzero(~gained & gravity)]}


def _subsystem(model, task_space, q, gravity_bias, gains):
    """C, C^-1, G_bar and the gains at ``q``, restricted to the controlled components.

    Args:
        model, task_space, q, gravity_bias: As the public conditions take them.
        gains: (name, value) pairs, each validated as an m x m gain matrix.

    Returns:
        tuple: (C, C^-1, G_bar, list of the gains, info), see the module docstring.
    """
    space = _task_space(model, task_space)
    gains = [gain_matrix(name, value, space.dimension) for name, value in gains]
    dynamics = task_dynamics(model, space, q)
    g_matrix = g_bar(dynamics, gravity_bias)
    parts = controlled_components(gains, g_matrix, list(space.names))
    index = parts['controlled']
    if not len(index):
        raise ConfigError('W', gains[0].tolist(), 'every component is free (no W, Q, S and '
                          'no gravity): nothing to check')

    def block(matrix):
        return None if matrix is None else matrix[np.ix_(index, index)]

    c_matrix = block(dynamics['C'])
    inertia = np.linalg.inv(c_matrix)
    info = {'components': [space.names[i] for i in index], 'left_out': parts['left_out'],
            'ungained_components': parts['ungained'], 'gravity_bias': gravity_bias,
            'G_bar_source': 'zero' if gravity_bias == 'current' else 'd2V/dy2'}
    inertia = 0.5 * (inertia + inertia.T)
    return c_matrix, inertia, block(g_matrix), [block(g) for g in gains], info


def integral_gain_condition(model, task_space, W, Q, S, q, gravity_bias='target'):
    """(4-20): q_m (g_m + w_m) > s_M / c_m for the integral gain S of (4-15).

    The closed loop (4-16) has the characteristic equation (4-17),
    |C^-1 l^3 + Q l^2 + (G + W) l + S| = 0. For a root l with vector a, the
    Rayleigh quotients a*Xa/a*a give a real cubic whose Hurwitz condition
    a2 a1 > a3 a0 holds whenever q_m (g_m + w_m) > s_M / c_m (q_m, g_m, w_m the
    smallest eigenvalues of Q, G, W; s_M the largest of S; c_m the smallest of
    C), with Q > 0 and S > 0 keeping every coefficient positive. Also reported:
    the sharper q_m lambda_min(G + W) > s_M / c_m (Weyl: lambda_min(G + W) >=
    g_m + w_m) and the exact eigenvalues of the linearised (4-16). Evaluated on
    the controlled components (free ones left out, see the module docstring).

    Args:
        model: The robot model.
        task_space: ``TaskSpace`` or spec of the servo system (m = dof components).
        W, Q, S: Task-space stiffness, damping and integral gains (m x m or diagonals).
        q: The configuration at the final target, joint positions.
        gravity_bias: The law's gravity term: 'target' or 'reference' (constant bias:
            G_bar = d2V/dy2 at q) or 'current' (g(x) compensated: G_bar = 0).

    Returns:
        dict: the eigenvalues, both sides, ``holds``, ``holds_sharper``, the
        linearised system's ``max_real_part`` / ``linearised_stable``, the
        ``components`` evaluated, those ``left_out`` and ``G_bar_source``.

    Raises:
        ConfigError: Bad gains or configuration; every component free.
    """
    c_matrix, _, g_matrix, (W, Q, S), info = _subsystem(
        model, task_space, q, gravity_bias, [('W', W), ('Q', Q), ('S', S)])
    m = len(W)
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
        'C': c_matrix.tolist(), 'G_bar': g_matrix.tolist(), **info,
    }


def tracking_optimality_conditions(model, task_space, W, Q, q, gravity_bias='target'):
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
    Evaluated on the controlled components (free ones left out, R -> C_cc^-1;
    see the module docstring).

    Args:
        model: The robot model.
        task_space: ``TaskSpace`` or spec of the servo system (m = dof components).
        W, Q: Task-space stiffness K2 and damping K1 (m x m or diagonals).
        q: Joint positions of the configuration checked.
        gravity_bias: The law's gravity term: 'target' or 'reference' (constant bias:
            G = d2V/dy2 at q) or 'current' (g(x) compensated: G = 0).

    Returns:
        dict: smallest eigenvalues of K1, K2 + G, T22, T11 and X; ``thesis_conditions``
        (4-13), ``lq_optimal`` (complete), the weights, the Riccati residual, the
        ``components`` evaluated, those ``left_out`` and ``G_bar_source``.

    Raises:
        ConfigError: Bad gains or configuration; every component free.
    """
    c_matrix, inertia, g_matrix, (k2, k1), info = _subsystem(
        model, task_space, q, gravity_bias, [('W', W), ('Q', Q)])
    m = len(k2)
    k1_min = _extreme(k1)
    result = {
        'equation': '(4-13)',
        'configuration': np.asarray(q, dtype=float).tolist(),
        'K1_min_eigenvalue': k1_min,
        'K2_plus_G_min_eigenvalue': _extreme(k2 + g_matrix),
        **info,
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
    r_inverse = c_matrix  # R^-1 in task coordinates: C = J R^-1 J^T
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
