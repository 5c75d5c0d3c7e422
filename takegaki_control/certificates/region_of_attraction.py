"""Region of attraction of the joint PD law (3-36) on the torus of joint angles (§3.5).

The law u = g(x_ref) - W (x - x_ref) - Q x_dot realises the potential (3-34)

    V0(x) = V(x) - V(x_ref) - g(x_ref)^T (x - x_ref) + 1/2 (x - x_ref)^T W (x - x_ref),

(g = (dV/dx)^T), and H = 1/2 x_dot^T R x_dot + V0 never increases. On the box
A = {|x_i - x_ref_i| <= pi} (one copy of the torus around the target) let
mu = min of V0 on the boundary of A. A start at rest with V0(x(0)) < mu can
never reach the boundary, so it stays in A; if moreover V0 is convex on A
((3-40) on A) its only critical point there is x_ref, and if the damping Q is
positive definite on the controlled components (dH/dt = -x_dot^T Q x_dot, LaSalle)
the motion converges to it: M = {x in A : V0(x) <= mu} is the thesis's convex
set of safe starts.

The "stays in A" argument holds for any box; pi is the torus only for revolute
joints, so a prismatic joint that gravity or W acts on needs its own half-width
(``torus_box_reason`` says when). A box reaching past a joint's limits is kept:
the bound is conservative (the arm reaches less of the boundary), and the result
names those joints (``outside_limits``).

With task coordinates y = M x (S.I's absolute link angles) everything is in
y, the coordinates the law acts in: V0(y) uses V(M^-1 y), g_y = M^-T g_x and
A = {|y_i - y_ref_i| <= pi}. Components that neither W nor gravity acts on
(the S.I azimuth with W_1 = 0) are free: V0 does not depend on them, so they
are left out of the box.

mu is computed with a guaranteed lower bound: branch-and-bound over the faces
of A. On a face sub-box with centre c and half-widths h, with a lower bound
lambda on the smallest eigenvalue of the Hessian W + M^-T (d2V/dx2) M^-1 over
the sub-box (from the centre's eigenvalue minus an entrywise bound of the
Hessian's variation, ``TrigPotential``), V0(c + d) >= V0(c) + grad . d +
lambda |d|^2 / 2, minimised exactly over the box coordinate by coordinate (and,
when lambda > 0, also by the unconstrained minimum). Sub-boxes whose bound is
above the best value found (minus the tolerance) are dropped, the others
bisected.
"""

from dataclasses import dataclass

import numpy as np

from takegaki_control.certificates.box_bisection import branch_and_bound
from takegaki_control.certificates.pd_certificate import joint_pd_certificate, joint_stiffness
from takegaki_control.certificates.trig_potential import TrigPotential
from takegaki_control.errors import ConfigError
from takegaki_control.validation import finite_float, float_vector, gain_matrix, integer

DEFAULT_TOLERANCE = 1e-4
DEFAULT_MAX_BOXES = 20000
DEFAULT_CONVEXITY_BOXES = 4000
BATCH = 512


@dataclass
class RegionOfAttraction:
    """Result of ``region_of_attraction``.

    Attributes:
        mu: Guaranteed lower bound of min V0 on the boundary of A, J.
        mu_sampled: Smallest V0 found on the boundary (an upper bound of the true min), J.
        mu_at: Joint position of that boundary point.
        target: Target in the law's coordinates y.
        target_joint: The same in joint positions.
        half_width: Half-width of A per component (pi: one copy of the torus), rad.
        controlled: Indices of the components A spans (free ones left out).
        convexity: ``PdCertificate`` of (3-40) on (the joint-space hull of) A.
        boxes_evaluated: Face boxes examined.
        complete: False if the budget ran out before the gap closed.
        damping_min_eigenvalue: Smallest eigenvalue of the damping Q on the controlled
            components, or None if no Q was given.
        joint_range: (2, dof) joint-space extent of A (the free joints: the torus).
        outside_limits: Names of the joints whose limits A reaches past.
    """

    mu: float
    mu_sampled: float
    mu_at: np.ndarray
    target: np.ndarray
    target_joint: np.ndarray
    half_width: np.ndarray
    controlled: np.ndarray
    convexity: object
    boxes_evaluated: int
    complete: bool
    damping_min_eigenvalue: float = None
    joint_range: np.ndarray = None
    outside_limits: list = None
    _v0: object = None
    _map: np.ndarray = None

    @property
    def convex(self):
        """'certified', 'violated' or 'undecided': whether V0 is proven convex on A."""
        return self.convexity.verdict

    @property
    def damped(self):
        """Whether the damping is positive definite on the controlled components."""
        return self.damping_min_eigenvalue is not None and self.damping_min_eigenvalue > 0.0

    @property
    def converges(self):
        """Whether starts in A with V0 < mu provably converge: V0 convex on A and damped."""
        return self.convex == 'certified' and self.damped

    def potential(self, q):
        """V0 of (3-34) at joint positions ``q`` (dof,) or (N, dof), J."""
        q = np.asarray(q, dtype=float)
        values = self._v0(np.atleast_2d(q))
        return float(values[0]) if q.ndim == 1 else values

    def in_box(self, q):
        """Whether joint position ``q`` maps into the interior of A (no angle wrapping)."""
        y = self._map @ np.asarray(q, dtype=float)
        offset = np.abs(y - self.target)[self.controlled]
        return bool(np.all(offset < self.half_width[self.controlled]))

    def contains(self, q):
        """Whether a start at rest at joint position ``q`` provably stays in A.

        True when q is inside A and V0(q) < mu (the guaranteed bound). With
        ``converges`` such a start also converges to the target.
        Angles are not wrapped: pass the representative of q nearest the target.
        """
        return self.in_box(q) and self.potential(q) < self.mu

    def as_dict(self):
        """JSON-able summary."""
        return {
            'equation': '(3-34), section 3.5',
            'mu': self.mu,
            'mu_sampled': self.mu_sampled,
            'mu_at': self.mu_at.tolist(),
            'target': self.target.tolist(),
            'target_joint': self.target_joint.tolist(),
            'half_width': self.half_width.tolist(),
            'controlled_components': self.controlled.tolist(),
            'convex': self.convex,
            'convexity_min_eigenvalue': self.convexity.min_eigenvalue,
            'damping_min_eigenvalue': self.damping_min_eigenvalue,
            'damped': self.damped,
            'converges': self.converges,
            'joint_range': None if self.joint_range is None else {
                name: [float(low), float(high)] for name, low, high in zip(
                    self.convexity.joint_names, *self.joint_range)},
            'outside_joint_limits': list(self.outside_limits or []),
            'boxes_evaluated': self.boxes_evaluated,
            'complete': self.complete,
        }


class _FacePotential:
    """V0 and its bounds as a function of y, evaluated through x = M^-1 y."""

    def __init__(self, potential, stiffness_y, inverse, target_y):
        self.potential = potential
        self.stiffness = stiffness_y
        self.inverse = inverse
        self.target = target_y
        self.target_joint = inverse @ target_y
        point = self.target_joint[None]
        self.v_target = float(potential.potential(point)[0])
        self.g_target = potential.gradient(point)[0]
        self.abs_inverse = np.abs(inverse)
        self.inverse_norm2 = float(np.linalg.norm(inverse, 2) ** 2)

    def joint(self, y):
        return y @ self.inverse.T

    def value(self, y):
        x = self.joint(y)
        offset = y - self.target
        return (self.potential.potential(x) - self.v_target - (x - self.target_joint)
                @ self.g_target + 0.5 * np.einsum('ni,ij,nj->n', offset, self.stiffness,
                                                  offset))

    def gradient(self, y):
        x = self.joint(y)
        return ((self.potential.gradient(x) - self.g_target) @ self.inverse
                + (y - self.target) @ self.stiffness)

    def hessian(self, y):
        x = self.joint(y)
        return self.stiffness[None] + self.inverse.T[None] @ self.potential.hessian(x) @ (
            self.inverse[None])

    def hessian_variation(self, y, half_y):
        """Entrywise bound E (N, n, n) on |d2V0/dy2 (y') - d2V0/dy2 (y)| for |y' - y| <= half_y.

        Returns:
            tuple: (E, a bound on its spectral norm).
        """
        x = self.joint(y)
        half_x = half_y @ self.abs_inverse.T
        potential = self.potential
        variation, _ = potential.box_bounds(x, half_x)
        entry = np.einsum('nb,bij->nij', variation, np.abs(potential.hessian_basis))
        chain = potential.derivative_bound
        if chain is not None:
            # |H(x') - H(x)|_ij <= sum_k h_k * (bound of the third derivative ijk).
            n = potential.dof
            index = np.arange(n)
            top = np.maximum(index[:, None], index[None, :])
            diagonal = np.diag(chain)
            third = diagonal[np.maximum(top[:, :, None], index[None, None, :])]
            entry = np.minimum(entry, np.einsum('nk,ijk->nij', half_x, third))
        entry = entry + 4.0 * potential.residual_j
        majorant = self.abs_inverse.T[None] @ entry @ self.abs_inverse[None]
        return majorant, np.linalg.norm(majorant, ord=2, axis=(1, 2))

    def hessian_sup(self, y, half_y):
        """Entrywise bound (N, n, n) on |M^-T d2V/dx2 M^-1| over the boxes."""
        x = self.joint(y)
        half_x = half_y @ self.abs_inverse.T
        entry = self.potential.hessian_entry_bound(x, half_x) + 4.0 * self.potential.residual_j
        return self.abs_inverse.T[None] @ entry @ self.abs_inverse[None]


def _restricted(matrices, varying):
    """The matrices with non-varying rows/columns decoupled onto a diagonal above the spectrum.

    Eigenvalues below that diagonal, and solves, then concern the varying block only.
    """
    big = np.abs(matrices).sum(axis=(1, 2)) + 1.0
    fixed = ~varying
    result = np.where(fixed[:, :, None] | fixed[:, None, :], 0.0, matrices)
    diagonal = np.einsum('nii->ni', result)
    diagonal[:] = np.where(fixed, big[:, None], diagonal)
    return result


def _lower_bounds(face, centres, half):
    """Guaranteed lower bounds of V0 over boxes (centre, half-widths) in y, and V0(centre).

    V0(c + d) >= V0(c) + grad . d + d^T A d / 2 with A the Hessian somewhere on the
    segment. Two bounds of d^T A d are used: lambda |d|^2 (lambda a lower bound of
    the smallest eigenvalue over the box), and sum_k kappa_k d_k^2 with kappa_k =
    min A_kk - sum_{j != k} max |A_kj| (entrywise bounds; sharp for a stiff W).
    Each makes the bound separable in d, minimised exactly per coordinate.
    """
    values = face.value(centres)
    gradient = face.gradient(centres)
    varying = half > 0.0
    gradient = np.where(varying, gradient, 0.0)
    entry, spectral = face.hessian_variation(centres, half)
    hessian_centre = face.hessian(centres)
    hessian = _restricted(hessian_centre, varying)
    sup = face.hessian_sup(centres, half)
    stiffness = _restricted(np.broadcast_to(face.stiffness, hessian.shape), varying)
    centred = np.linalg.eigvalsh(hessian)[:, 0] - spectral
    curvature = np.maximum(centred, np.linalg.eigvalsh(stiffness)[:, 0]
                           - np.linalg.norm(np.where(varying[:, :, None] & varying[:, None, :],
                                                     sup, 0.0), ord=2, axis=(1, 2)))
    # Entrywise: A_kk >= max(A_kk(c) - E_kk, W_kk - S_kk), |A_kj| <= min(|A_kj(c)| + E_kj,
    # |W_kj| + S_kj), with E the variation from the centre and S the sup over the box.
    mask = varying[:, :, None] & varying[:, None, :]
    off = np.where(mask, np.minimum(np.abs(hessian_centre) + entry,
                                    np.abs(face.stiffness)[None] + sup), 0.0)
    diagonal = np.maximum(np.einsum('nii->ni', hessian_centre) - np.einsum('nii->ni', entry),
                          np.diag(face.stiffness)[None] - np.einsum('nii->ni', sup))
    kappa = diagonal - (off.sum(axis=2) - np.einsum('nii->ni', off))

    def separable(curv):
        with np.errstate(divide='ignore', invalid='ignore'):
            interior = np.where(curv > 0.0, np.clip(-gradient / curv, -half, half), 0.0)
        candidates = np.stack([-half, half, interior], axis=0)
        terms = gradient[None] * candidates + 0.5 * curv[None] * candidates ** 2
        return values + np.where(varying, terms.min(axis=0), 0.0).sum(axis=1)

    bound = np.maximum(separable(np.broadcast_to(curvature[:, None], half.shape)),
                       separable(kappa))
    # Convex case (H(c) - ||E|| I > 0): the unconstrained minimum of the lower quadratic
    # V0(c) + g . d + d^T (H(c) - ||E|| I) d / 2 bounds V0 too.
    convex = np.flatnonzero(centred > 0.0)
    if len(convex):
        shifted = hessian[convex] - spectral[convex, None, None] * np.eye(hessian.shape[-1])
        step = np.linalg.solve(shifted, gradient[convex][:, :, None])[:, :, 0]
        unconstrained = values[convex] - 0.5 * np.einsum('ni,ni->n', gradient[convex], step)
        bound[convex] = np.maximum(bound[convex], unconstrained)
    return bound, values


def _face_boxes(target, half_width, controlled):
    """All (2 x len(controlled)) faces of A as (low, high) boxes in y."""
    lows, highs = [], []
    for i in controlled:
        for sign in (-1.0, 1.0):
            low = target.copy()
            high = target.copy()
            low[controlled] -= half_width[controlled]
            high[controlled] += half_width[controlled]
            low[i] = high[i] = target[i] + sign * half_width[i]
            lows.append(low)
            highs.append(high)
    return np.array(lows), np.array(highs)


def torus_box_reason(model, W, joint_map=None, potential=None):
    """Why the torus box |y - y_ref| <= pi of §3.5 does not apply, or None if it does.

    It does not when a prismatic joint (metres) is acted on by gravity or by the
    stiffness K = M^T W M: pi is one copy of the torus of angles only.
    """
    stiffness_x, _, _ = joint_stiffness(model, W, joint_map)
    if potential is None:
        potential = TrigPotential(model)
    acted = np.any(stiffness_x != 0.0, axis=0)
    acted[potential.active] = True
    prismatic = [name for name, revolute, on in zip(model.joint_names, model.is_revolute, acted)
                 if on and not revolute]
    if not prismatic:
        return None
    return (f"prismatic joint{'s' if len(prismatic) > 1 else ''} {', '.join(prismatic)} "
            '(m): the box |y - y_ref| <= pi of section 3.5 is one copy of the torus of '
            'joint angles; give half_width (per component) for a box of your own')


def region_of_attraction(model, W, target, joint_map=None, half_width=np.pi,
                         tolerance=DEFAULT_TOLERANCE, max_boxes=DEFAULT_MAX_BOXES,
                         convexity_boxes=DEFAULT_CONVEXITY_BOXES, potential=None, Q=None):
    """Compute mu of §3.5 and the set of safe starts {x in A : V0(x) < mu} for (3-36).

    Args:
        model: The robot model.
        W: Stiffness of (3-36) in y = M x ((m x m) or diagonal).
        target: The target y_ref (task coordinates y; joint positions if no map).
        joint_map: Square invertible (dof x dof) map M; default y = x.
        half_width: Half-width of A (scalar or per component), rad (m for a component of
            prismatic joints); pi is the thesis's box, the torus of revolute joints.
        tolerance: Relative gap (of max(mu, 1 J)) at which the search stops.
        max_boxes: Budget of face boxes.
        convexity_boxes: Budget of the (3-40) check on A.
        potential: A ``TrigPotential`` of ``model`` to reuse.
        Q: Damping of (3-36) on y_dot ((m x m) or diagonal), for the convergence claim
            (``converges``); None claims none.

    Returns:
        RegionOfAttraction: mu (guaranteed), the sampled minimum and ``contains``.

    Raises:
        ConfigError: Bad W, Q, target, map, box or budget.
    """
    n = model.dof
    stiffness_x, stiffness, matrix = joint_stiffness(model, W, joint_map)
    if matrix.shape != (n, n) or abs(np.linalg.det(matrix)) < 1e-12:
        raise ConfigError('joint_map', matrix.tolist(),
                          'the region of attraction needs a square invertible map')
    target = float_vector('target', target, n)
    half = float_vector('half_width', half_width, n)
    if np.any(half <= 0.0):
        raise ConfigError('half_width', half_width, 'entries must be > 0')
    tolerance = finite_float('tolerance', tolerance, minimum=0.0)
    max_boxes = integer('max_boxes', max_boxes, minimum=1)
    convexity_boxes = integer('convexity_boxes', convexity_boxes, minimum=1)
    damping = None if Q is None else gain_matrix('Q', Q, n)
    if potential is None:
        potential = TrigPotential(model)
    inverse = np.linalg.inv(matrix)
    face = _FacePotential(potential, stiffness, inverse, target)
    controlled = []
    for i in range(n):
        direction = inverse[:, i]
        gravity_free = np.all(np.abs(direction[potential.active]) < 1e-12)
        if gravity_free and not np.any(stiffness[i] != 0.0):
            continue
        controlled.append(i)
    controlled = np.array(controlled, dtype=int)

    def v0_joint(q):
        return face.value(q @ matrix.T)

    low_x = face.target_joint - np.abs(inverse) @ np.where(
        np.isin(np.arange(n), controlled), half, 0.0)
    high_x = 2.0 * face.target_joint - low_x
    free_joint = np.ones(n, dtype=bool)
    free_joint[potential.active] = False
    low_x = np.where(free_joint, face.target_joint - np.pi, low_x)
    high_x = np.where(free_joint, face.target_joint + np.pi, high_x)
    spanned = np.any(np.abs(inverse[:, controlled]) > 0.0, axis=1)
    lower, upper = np.asarray(model.lower_limits), np.asarray(model.upper_limits)
    outside = spanned & ((low_x < lower - 1e-12) | (high_x > upper + 1e-12))
    convexity = joint_pd_certificate(model, W, joint_map, low_x, high_x,
                                     centre=face.target_joint, max_boxes=convexity_boxes,
                                     potential=potential, stop_on_violation=True)
    damping_min = None
    if damping is not None:
        damping_min = (float(np.linalg.eigvalsh(damping[np.ix_(controlled, controlled)])[0])
                       if len(controlled) else np.inf)
    base = {'target': target, 'target_joint': face.target_joint, 'half_width': half,
            'controlled': controlled, 'convexity': convexity, '_v0': v0_joint, '_map': matrix,
            'damping_min_eigenvalue': damping_min, 'joint_range': np.stack([low_x, high_x]),
            'outside_limits': [name for name, out in zip(model.joint_names, outside) if out]}
    if not len(controlled):
        return RegionOfAttraction(mu=np.inf, mu_sampled=np.inf, mu_at=face.target_joint,
                                  boxes_evaluated=0, complete=True, **base)
    low, high = _face_boxes(target, half, controlled)
    best_value, best_at = np.inf, None
    mu_lower = np.inf

    def examine(batch_low, batch_high):
        nonlocal best_value, best_at, mu_lower
        centres, halves = 0.5 * (batch_low + batch_high), 0.5 * (batch_high - batch_low)
        bounds, values = _lower_bounds(face, centres, halves)
        best = int(np.argmin(values))
        if values[best] < best_value:
            best_value, best_at = _polish(face, float(values[best]), centres[best].copy(),
                                          batch_low[best], batch_high[best])
        gap = tolerance * max(abs(best_value), 1.0)
        prune = bounds >= best_value - gap
        if np.any(prune):
            mu_lower = min(mu_lower, float(bounds[prune].min()))
        index = np.flatnonzero(~prune)
        if not len(index):
            return index, None, None
        widths = (batch_high - batch_low)[index]
        gradient = np.abs(face.gradient(centres[index]))
        curvature = np.abs(np.einsum('nii->ni', face.hessian(centres[index])))
        score = widths * gradient + 0.5 * widths ** 2 * curvature + 1e-12 * widths
        # The halves wait behind the lowest parent bound first.
        return index, np.argmax(score, axis=1), np.concatenate([bounds[index], bounds[index]])

    low, high, evaluated = branch_and_bound(low, high, examine, BATCH, max_boxes,
                                            keys=np.zeros(len(low)), sort_every_batch=True)
    complete = not len(low)
    if not complete:
        bounds, _ = _lower_bounds(face, 0.5 * (low + high), 0.5 * (high - low))
        mu_lower = min(mu_lower, float(bounds.min()))
    mu = min(mu_lower, best_value)
    return RegionOfAttraction(mu=mu, mu_sampled=best_value, mu_at=inverse @ best_at,
                              boxes_evaluated=evaluated, complete=complete, **base)


def _polish(face, value, point, low, high, iterations=60):
    """Pattern search for a smaller V0 within one face box (improves the pruning bar)."""
    step = 0.25 * (high - low)
    varying = np.flatnonzero(step > 0.0)
    for _ in range(iterations):
        if not len(varying):
            break
        trial = np.repeat(point[None], 2 * len(varying), axis=0)
        for row, axis in enumerate(varying):
            trial[2 * row, axis] += step[axis]
            trial[2 * row + 1, axis] -= step[axis]
        trial = np.clip(trial, low, high)
        values = face.value(trial)
        best = int(np.argmin(values))
        if values[best] < value:
            value, point = float(values[best]), trial[best]
        else:
            step = 0.5 * step
            if np.max(step) < 1e-9:
                break
    return value, point
