"""Certificate of (3-40) for the joint PD law (3-36): W + d2V/dx2 > 0 on a whole box.

The law u = g(x_ref) - W (x - x_ref) - Q x_dot realises the potential V0 of
(3-34), whose Hessian is W + d2V/dx2 (3-39); if that is positive definite for
every x the law is globally asymptotically stable (3-40). With task
coordinates y = M x (the S.I model's absolute link angles) the law acts in y:
joint torques tau = M^T u_y, so in joint coordinates the stiffness is
K = M^T W M and the condition reads

    K + d2V/dx2 > 0   <=>   W + M^-T (d2V/dx2) M^-1 > 0   (M square, invertible),

the two matrices being congruent (d2V/dy2 = M^-T d2V/dx2 M^-1 because
x = M^-1 y is linear). We check the left form, which needs no inverse.

Method (guaranteed, not sampled). d2V/dx2 = sum_beta phi_beta(x) B_beta is a
trigonometric polynomial (``TrigPotential``), and each of its entries and
derivatives is also bounded by the chain's lever arms, |g| sum m_b r_b
(``TrigPotential.derivative_bound``; tight for the shipped arms).

1. Whole box at once: with P = K~^-1/2 and |d2V/dx2| <= G entrywise on the box,
   ||(|P| G |P|^T)|| < 1 proves the box (this number is also a factor by
   which scaling W would prove it, ``certifying_scale``).
2. Otherwise branch-and-bound. On a sub-box with centre c and half-widths h,
   whiten at the centre (P A(c) P^T = I) and prove P A(x) P^T > 0 by either
   a. its variation: ||P (A(x) - A(c)) P^T|| < 1, bounded by the basis
      (sum_beta sup|phi_beta(x) - phi_beta(c)| ||P B_beta P^T||) or by the
      chain bound of the third derivatives; or
   b. its Taylor expansion I + sum_k (x_k - c_k) P dA/dx_k(c) P^T + P R P^T:
      the affine part's smallest eigenvalue is concave in x, so it is checked
      (by Cholesky) at all 2^d vertices with the remainder bound subtracted,
      the remainder bounded by the basis (exact per-product remainder bounds,
      ``TrigPotential.box_bounds``) or by the chain bound of the fourth
      derivatives.
   A box whose centre's lowest eigenvector v gives v^T A(x) v < 0 on the whole
   box is proven violated; the others are bisected along the joint that
   contributes most to the bounds, nearest the summary centre first, down to
   the resolution or until the box budget is spent.

The hints for the user (``certifying_scale``, ``sufficient_stiffness``) are
stated in the coordinates of W, y = M x: with |d2V/dy2| <= G_y entrywise on
(the y-hull of) the box, s_i = sum_k (G_y)_ik, and W - diag(s) > 0 on the
components that W or gravity acts on makes W + d2V/dy2 = (W - diag(s)) +
(diag(s) + d2V/dy2) positive definite there, the second term being diagonally
dominant with a non-negative diagonal (Gershgorin): a sufficient condition.
G_y comes from V(M^-1 y) fitted as a polynomial of y (exact entry bounds for
S.I's absolute angles, e.g. s = (0, g2, g3, g4)), else from |M^-T| G |M^-1|.

Joints that do not enter V (e.g. the S.I azimuth) are eliminated exactly:
those with no stiffness either are "free" (V0 is flat along them: the law
neither drives nor destabilises them; the certificate is about the others),
the rest by a Schur complement with their constant stiffness block. Rounding
is covered by a floor on every bound (the fit's dropped coefficients plus a
floating-point allowance).
"""

from dataclasses import dataclass, field
import itertools

import numpy as np

from takegaki_control.certificates.box_bisection import branch_and_bound
from takegaki_control.certificates.trig_potential import TrigPotential
from takegaki_control.errors import ConfigError, ModelError
from takegaki_control.validation import finite_float, float_vector, gain_matrix, integer

DEFAULT_RESOLUTION_RAD = 0.02
DEFAULT_MAX_BOXES = 20000
LARGE_MAX_BOXES = 8000
BATCH = 64
VERTEX_LIMIT = 8  # above this many active joints, bound the affine part by norms
_SAFETY = 1e-10


@dataclass
class PdCertificate:
    """Result of ``joint_pd_certificate``.

    Attributes:
        verdict: ``'certified'`` (proven on the whole box), ``'violated'`` (a joint
            position where W + d2V/dx2 is not positive definite was found) or
            ``'undecided'`` (neither, within the box budget and resolution).
        joint_names: Joint names, the order of every joint-space array here.
        free_joints: Joints (or, if not aligned with one joint, joint-space directions)
            that neither gravity nor W acts on: V0 is flat along them, so the law
            neither drives nor destabilises them; the certificate is about the others.
        lower, upper: The box checked, per joint (rad or m).
        min_eigenvalue: Smallest eigenvalue of W + d2V/dy2 (y = M x, free components
            removed; with a non-square M, of the reduced joint-space matrix) found at
            the evaluated and refined points (a sample, not a bound).
        min_eigenvalue_at: Joint position where it was found.
        certified_boxes, violated_boxes, undecided_boxes: (k, 2, dof) arrays of
            [lower, upper] boxes proven positive definite, proven not positive definite
            anywhere, and neither (at the resolution, or left when the budget ran out).
        certified_fraction: Volume fraction of the box proven positive definite.
        region: (2, dof) [lower; upper] of a box around ``region_centre`` inside the
            certified set (coordinate-wise maximal), or None if the centre is not certified.
        region_centre: Joint position the summary box is grown around.
        certifying_scale: Factor s such that s W is certified on the whole box at once
            (entrywise bound of d2V/dy2 or d2V/dx2, whichever is smaller), or None when
            no scaling can (W singular on components gravity acts on).
        sufficient_stiffness: s (m,) in the coordinates of W (W's units): every W with
            W - diag(s) positive definite on the components W or gravity acts on
            satisfies (3-40) on the box (diagonal dominance of d2V/dy2; a sufficient
            condition, see the module docstring); None for a non-square map.
        boxes_evaluated: Number of boxes examined.
        complete: False if the box budget ran out before every box was decided.
    """

    verdict: str
    joint_names: tuple
    free_joints: list
    lower: np.ndarray
    upper: np.ndarray
    min_eigenvalue: float
    min_eigenvalue_at: np.ndarray
    certified_boxes: np.ndarray
    violated_boxes: np.ndarray
    undecided_boxes: np.ndarray
    certified_fraction: float
    region: np.ndarray
    region_centre: np.ndarray
    certifying_scale: float
    sufficient_stiffness: np.ndarray
    boxes_evaluated: int
    complete: bool
    _active: np.ndarray = field(default=None, repr=False)

    @property
    def certified_globally(self):
        """Whether W + d2V/dx2 > 0 is proven for every joint position of the box."""
        return self.verdict == 'certified'

    def is_certified(self, q):
        """Whether joint position ``q`` lies in a box proven positive definite."""
        q = np.asarray(q, dtype=float)
        if not (np.all(q >= self.lower) and np.all(q <= self.upper)):
            return False
        if self.certified_globally:
            return True
        active = self._active
        boxes = self.certified_boxes[:, :, active]
        inside = np.all((q[active] >= boxes[:, 0]) & (q[active] <= boxes[:, 1]), axis=1)
        return bool(np.any(inside))

    def as_dict(self, max_boxes=20):
        """JSON-able summary (each box list cut to ``max_boxes``)."""
        def boxes(array):
            return [{'lower': b[0].tolist(), 'upper': b[1].tolist()} for b in array[:max_boxes]]

        return {
            'equation': '(3-40)',
            'verdict': self.verdict,
            'certified_globally': self.certified_globally,
            'joint_names': list(self.joint_names),
            'free_joints': self.free_joints,
            'box': {'lower': self.lower.tolist(), 'upper': self.upper.tolist()},
            'min_eigenvalue': self.min_eigenvalue,
            'min_eigenvalue_at': self.min_eigenvalue_at.tolist(),
            'certified_fraction': self.certified_fraction,
            'region_centre': self.region_centre.tolist(),
            'region': None if self.region is None else {
                name: [float(low), float(high)]
                for name, low, high in zip(self.joint_names, *self.region)},
            'certifying_scale': self.certifying_scale,
            'sufficient_stiffness': (None if self.sufficient_stiffness is None
                                     else self.sufficient_stiffness.tolist()),
            'boxes_evaluated': self.boxes_evaluated,
            'complete': self.complete,
            'box_counts': {'certified': len(self.certified_boxes),
                           'violated': len(self.violated_boxes),
                           'undecided': len(self.undecided_boxes)},
            'certified_boxes': boxes(self.certified_boxes),
            'violated_boxes': boxes(self.violated_boxes),
            'undecided_boxes': boxes(self.undecided_boxes),
        }


def joint_stiffness(model, W, joint_map=None):
    """K = M^T W M: the joint-space stiffness of (3-36) applied in y = M x.

    Args:
        model: The robot model.
        W: (m x m) symmetric positive semi-definite stiffness, or its diagonal.
        joint_map: (m x dof) map M; default the identity (y = x).

    Returns:
        tuple: (K, W, M) as arrays.
    """
    n = model.dof
    if joint_map is None:
        matrix = np.eye(n)
    else:
        matrix = np.array(joint_map, dtype=float, ndmin=2)
        if matrix.ndim != 2 or matrix.shape[1] != n or not np.all(np.isfinite(matrix)):
            raise ConfigError('joint_map', np.asarray(joint_map).tolist(),
                              f'expected a finite (m x {n}) matrix')
    stiffness = gain_matrix('W', W, matrix.shape[0])
    return matrix.T @ stiffness @ matrix, stiffness, matrix


def joint_box(model, lower=None, upper=None, field_prefix=''):
    """The box of joint positions to certify: given bounds, else the joint limits.

    Continuous joints (infinite limits) default to [-pi, pi], which covers every
    configuration since V is 2 pi-periodic in them.

    Raises:
        ConfigError: A bound is not finite, lower > upper, or a prismatic joint
            has no limit and none is given.
    """
    n = model.dof
    revolute = np.asarray(model.is_revolute, dtype=bool)
    limits = []
    for name, given, default, sign in (('lower', lower, model.lower_limits, -1.0),
                                       ('upper', upper, model.upper_limits, 1.0)):
        if given is None:
            bound = np.array(default, dtype=float)
            open_prismatic = ~np.isfinite(bound) & ~revolute
            if np.any(open_prismatic):
                joint = model.joint_names[int(np.flatnonzero(open_prismatic)[0])]
                raise ConfigError(field_prefix + name, None,
                                  f'prismatic joint {joint} has no limit: give the bounds')
            bound = np.where(np.isfinite(bound), bound, sign * np.pi)
        else:
            bound = float_vector(field_prefix + name, given, n)
        limits.append(bound)
    if np.any(limits[0] > limits[1]):
        raise ConfigError(field_prefix + 'lower', limits[0].tolist(), 'must be <= upper')
    return limits[0], limits[1]


class _Reduction:
    """The problem restricted to the joints that enter V, with the others eliminated."""

    def __init__(self, potential, stiffness):
        n = potential.dof
        active = potential.active
        inactive = np.setdiff1d(np.arange(n), active)
        self.active = active
        self.inactive = inactive
        self.free_directions = np.zeros((n, 0))
        self.reduced = stiffness[np.ix_(active, active)]
        if len(inactive):
            # Directions v supported on the inactive joints with K v = 0: A(x) v = 0 always.
            columns = stiffness[:, inactive]
            _, singular, vectors_h = np.linalg.svd(columns)
            rank = int(np.sum(singular > 1e-12 * max(1.0, np.abs(stiffness).max())))
            basis = vectors_h.T
            free = basis[:, rank:]
            kept = basis[:, :rank]
            embed = np.zeros((n, len(inactive)))
            embed[inactive, np.arange(len(inactive))] = 1.0
            self.free_directions = embed @ free
            if rank:
                kept = embed @ kept
                block = kept.T @ stiffness @ kept
                coupling = stiffness[np.ix_(active, np.arange(n))] @ kept
                # Schur complement of the (positive definite) inactive block.
                self.reduced = self.reduced - coupling @ np.linalg.solve(block, coupling.T)
        self.reduced = 0.5 * (self.reduced + self.reduced.T)


def _free_names(model, directions):
    names = []
    for vector in directions.T:
        index = np.flatnonzero(np.abs(vector) > 1e-9)
        if len(index) == 1:
            names.append(model.joint_names[index[0]])
        else:
            names.append({model.joint_names[i]: float(vector[i]) for i in index})
    return names


def _cholesky_positive(matrices):
    """Whether each symmetric matrix of a batch (..., d, d) is positive definite."""
    d = matrices.shape[-1]
    lower = np.zeros_like(matrices)
    ok = np.ones(matrices.shape[:-2], dtype=bool)
    for k in range(d):
        pivot = matrices[..., k, k] - np.einsum('...j,...j->...', lower[..., k, :k],
                                                lower[..., k, :k])
        ok &= pivot > 0.0
        root = np.sqrt(np.where(pivot > 0.0, pivot, 1.0))
        lower[..., k, k] = root
        if k + 1 < d:
            column = matrices[..., k + 1:, k] - np.einsum(
                '...ij,...j->...i', lower[..., k + 1:, :k], lower[..., k, :k])
            lower[..., k + 1:, k] = column / root[..., None]
    return ok


class _Search:
    """Branch-and-bound over the active joints' box; see the module docstring."""

    def __init__(self, potential, reduction, lower, upper, centre, resolution, max_boxes,
                 report, stop_on_violation=False):
        self.potential = potential
        self.reduction = reduction
        self.active = reduction.active
        self.lower_full = lower
        self.upper_full = upper
        self.centre = centre[self.active]
        self.resolution = resolution
        self.max_boxes = max_boxes
        self.stop_on_violation = stop_on_violation
        self.report = report  # (N, dof) points -> smallest eigenvalue in W's coordinates
        active = self.active
        self.basis_active = potential.hessian_basis[:, active][:, :, active]
        self.basis_flat = self.basis_active.reshape(len(self.basis_active), -1)
        self.residual = potential.residual_j
        bound = potential.derivative_bound
        # Physical bound on |d^k H_ij / dx...| with the largest joint index taken over (i, j, k..).
        self.chain_bound = None if bound is None else bound[np.ix_(active, active)]
        diagonal = None if bound is None else np.diag(bound)[active]
        self.chain_diagonal = diagonal
        self.best_value = np.inf
        self.best_at = None
        self.violation_found = False

    def _points(self, centres):
        points = np.zeros((len(centres), self.potential.dof))
        points[:, self.active] = centres
        return points

    def _matrices(self, tables, orders=None):
        values = self.potential.products(tables, self.potential.hessian_index, orders)
        d = len(self.active)
        return (values @ self.basis_flat).reshape(-1, d, d)

    def _chain_entry_bounds(self, half):
        """Entrywise physical bounds of the variation and Taylor remainder of H over boxes."""
        chain, diagonal = self.chain_bound, self.chain_diagonal
        d = len(self.active)
        # Bound of a derivative entry (i, j, k, ...) is chain[max index]: with the joints
        # ordered, chain_ij = c[max(i, j)], and adding index k gives c[max(i, j, k)].
        index = np.arange(d)
        top = np.maximum(index[:, None], index[None, :])
        third = diagonal[np.maximum(top[:, :, None], index[None, None, :])]  # (i, j, k)
        variation = np.einsum('nk,ijk->nij', half, third)
        fourth_index = np.maximum(np.maximum(top[:, :, None, None], index[None, None, :, None]),
                                  index[None, None, None, :])
        fourth = diagonal[fourth_index]
        remainder = 0.5 * np.einsum('nk,nl,ijkl->nij', half, half, fourth)
        return np.minimum(variation, 2.0 * chain[None]), remainder

    def evaluate(self, low, high):
        """Classify boxes: 1 certified, -1 violated everywhere, 0 undecided; split scores."""
        centres = 0.5 * (low + high)
        half = 0.5 * (high - low)
        count, d = centres.shape
        points = self._points(centres)
        tables = self.potential.tables(points, 2)
        matrices = self.reduction.reduced[None] + self._matrices(tables)
        eigenvalues, vectors = np.linalg.eigh(matrices)
        smallest = eigenvalues[:, 0]
        self._track(points, smallest)
        status = np.zeros(count, dtype=int)
        half_full = np.zeros_like(points)
        half_full[:, self.active] = half
        variation, remainder = self.potential.box_bounds(points, half_full)
        derivatives = np.empty((count, d, d, d))
        curvatures = np.empty((count, d, d, d))
        for position in range(d):
            orders = [1 if p == position else 0 for p in range(d)]
            derivatives[:, position] = self._matrices(tables, orders)
            orders = [2 if p == position else 0 for p in range(d)]
            curvatures[:, position] = self._matrices(tables, orders)
        if self.chain_bound is not None:
            chain_variation, chain_remainder = self._chain_entry_bounds(half)
        # Violated everywhere: v^T A(x) v <= lambda(c) + sum_beta var_beta |v^T B_beta v| < 0.
        v = vectors[:, :, 0]
        spread = np.abs(np.einsum('nij,bij->nb', v[:, :, None] * v[:, None, :],
                                  self.basis_active))
        upper_bound = smallest + np.einsum('nb,nb->n', variation, spread)
        if self.chain_bound is not None:
            upper_bound = np.minimum(upper_bound, smallest + np.einsum(
                'ni,nij,nj->n', np.abs(v), chain_variation, np.abs(v)))
        upper_bound += d * self.residual
        positive = smallest > 0.0
        status[~positive & (upper_bound < 0.0)] = -1
        score = half * np.linalg.norm(derivatives, axis=(2, 3)) + 0.5 * half ** 2 * (
            np.linalg.norm(curvatures, axis=(2, 3)))
        index = np.flatnonzero(positive)
        if len(index):
            status[index], score[index] = self._certify(
                eigenvalues[index], vectors[index], half[index], derivatives[index],
                curvatures[index], variation[index], remainder[index],
                None if self.chain_bound is None else chain_variation[index],
                None if self.chain_bound is None else chain_remainder[index])
        return status, score

    def _certify(self, eigenvalues, vectors, half, derivatives, curvatures, variation,
                 remainder, chain_variation, chain_remainder):
        # Whitening P (P A(c) P^T = I); every bound below is on P (A(x) - A(c)) P^T.
        d = half.shape[1]
        whitening = np.swapaxes(vectors / np.sqrt(eigenvalues)[:, None, :], 1, 2)
        transpose = np.swapaxes(whitening, 1, 2)
        scaled = whitening[:, None] @ derivatives @ transpose[:, None]
        scaled_basis = whitening[:, None] @ self.basis_active[None] @ transpose[:, None]
        norms = np.sqrt(np.einsum('nbij,nbij->nb', scaled_basis, scaled_basis))
        floor = d * self.residual / eigenvalues[:, 0]
        remainder_bound = np.einsum('nb,nb->n', remainder, norms)
        variation_bound = np.einsum('nb,nb->n', variation, norms)
        if chain_variation is not None:
            absolute = np.abs(whitening)
            absolute_t = np.swapaxes(absolute, 1, 2)
            remainder_bound = np.minimum(remainder_bound, np.linalg.norm(
                absolute @ chain_remainder @ absolute_t, ord=2, axis=(1, 2)))
            variation_bound = np.minimum(variation_bound, np.linalg.norm(
                absolute @ chain_variation @ absolute_t, ord=2, axis=(1, 2)))
        certified = 1.0 - variation_bound - floor > _SAFETY
        rest = np.flatnonzero(~certified)
        if len(rest):
            certified[rest] = self._affine_positive(scaled[rest], half[rest],
                                                    remainder_bound[rest] + floor[rest])
        score = half * np.linalg.norm(scaled, axis=(2, 3)) + 0.5 * half ** 2 * np.linalg.norm(
            whitening[:, None] @ curvatures @ transpose[:, None], axis=(2, 3))
        return np.where(certified, 1, 0), score

    @staticmethod
    def _affine_positive(scaled, half, margin):
        # lambda_min(I + sum_k delta_k E_k) > margin on the box: a concave function of
        # delta, so checking every vertex suffices.
        count, d = half.shape
        identity = np.eye(scaled.shape[-1])
        if d > VERTEX_LIMIT:
            norms = np.linalg.norm(scaled, ord=2, axis=(2, 3))
            return 1.0 - np.einsum('nk,nk->n', half, norms) - margin > _SAFETY
        signs = np.array(list(itertools.product((-1.0, 1.0), repeat=d)))
        steps = signs[None, :, :] * half[:, None, :]
        shifted = (1.0 - margin - _SAFETY)[:, None, None, None] * identity
        matrices = shifted + np.einsum('nvk,nkab->nvab', steps, scaled)
        return np.all(_cholesky_positive(matrices), axis=1)

    def _track(self, points, smallest):
        self.violation_found |= bool(np.any(smallest <= 0.0))
        values = self.report(points)
        best = int(np.argmin(values))
        if values[best] < self.best_value:
            self.best_value = float(values[best])
            self.best_at = points[best].copy()

    def _priority(self, low, high):
        # Boxes nearest the summary centre first (0 if it contains it), larger first.
        span = self.upper_full[self.active] - self.lower_full[self.active]
        span = np.where(span > 0.0, span, 1.0)
        gap = np.maximum(np.maximum(low - self.centre, self.centre - high), 0.0) / span
        size = np.max((high - low) / span, axis=1)
        return np.max(gap, axis=1) - 1e-3 * size

    def run(self):
        """Search the whole box; returns leaves by status, boxes evaluated, completeness."""
        d = len(self.active)
        leaves = {1: [], -1: [], 0: []}

        def examine(batch_low, batch_high):
            take = len(batch_low)
            status, score = self.evaluate(batch_low, batch_high)
            width = batch_high - batch_low
            axis = np.argmax(score, axis=1)
            splittable = width[np.arange(take), axis] > self.resolution
            for value in (1, -1):
                chosen = status == value
                leaves[value].append(np.stack([batch_low[chosen], batch_high[chosen]], axis=1))
            stuck = (status == 0) & ~splittable
            leaves[0].append(np.stack([batch_low[stuck], batch_high[stuck]], axis=1))
            index = np.flatnonzero((status == 0) & splittable)
            return index, axis[index], None

        pending_low, pending_high, evaluated = branch_and_bound(
            self.lower_full[self.active][None, :], self.upper_full[self.active][None, :],
            examine, BATCH, self.max_boxes, priority=self._priority,
            stop=lambda: self.stop_on_violation and self.violation_found)
        leaves[0].append(np.stack([pending_low, pending_high], axis=1))  # budget or stop
        result = {}
        for value, parts in leaves.items():
            parts = [p for p in parts if len(p)]
            result[value] = np.concatenate(parts) if parts else np.zeros((0, 2, d))
        return result, evaluated, not len(pending_low)


def _whitened_bound(potential, reduction, lower, upper):
    """||(|P| G |P|^T)||_2 with P = K~^-1/2 and |d2V/dx2| <= G on the box, or None.

    A(x) = K~ + H(x) > 0 on the whole box if this is < 1; s W certifies for
    every s above it (K~ scales with W).
    """
    active = reduction.active
    centre = 0.5 * (lower + upper)[None, :]
    half = 0.5 * (upper - lower)[None, :]
    bound = potential.hessian_entry_bound(centre, half)[0][np.ix_(active, active)]
    eigenvalues, vectors = np.linalg.eigh(reduction.reduced)
    if eigenvalues[0] <= 1e-12 * max(1.0, eigenvalues[-1]):
        return None
    whitening = np.abs(vectors / np.sqrt(eigenvalues)[None, :]).T
    floor = len(active) * potential.residual_j / eigenvalues[0]
    return float(np.linalg.norm(whitening @ bound @ whitening.T, 2) + floor)


def _sufficient_stiffness(potential, lower, upper):
    # s with diag(s) + H diagonally dominant (non-negative diagonal) on the whole box.
    centre = 0.5 * (lower + upper)[None, :]
    half = 0.5 * (upper - lower)[None, :]
    bound = potential.hessian_entry_bound(centre, half)[0]
    rows = np.any(bound > 0.0, axis=1)
    floor = np.where(rows, potential.dof * potential.residual_j, 0.0)
    return (bound.sum(axis=1) + floor) * (1.0 + 1e-9)


class _MappedBound:
    """Entry bound |M^-T| G |M^-1| of d2V/dy2 (y = M x) from the bound G of |d2V/dx2|.

    The fallback when V(M^-1 y) is not a polynomial of y. It has what the hints
    need of a ``TrigPotential`` (``dof``, ``active``, ``residual_j``,
    ``hessian_entry_bound``), for the one joint box it is made for, rounding
    folded into the bound.
    """

    def __init__(self, potential, matrix, centre, half):
        n = potential.dof
        inverse = np.abs(np.linalg.inv(matrix))
        bound = potential.hessian_entry_bound(centre[None], half[None])[0]
        acted = np.zeros(n, dtype=bool)
        acted[potential.active] = True
        bound = bound + 4.0 * potential.residual_j * (acted[:, None] & acted[None, :])
        self.bound = inverse.T @ bound @ inverse
        self.dof = n
        self.residual_j = 0.0
        self.active = np.flatnonzero(np.any(self.bound > 0.0, axis=1))

    def hessian_entry_bound(self, centre, half_width):
        """The bound on the box it was made for, once per row of ``centre``."""
        count = len(np.atleast_2d(centre))
        return np.broadcast_to(self.bound, (count,) + self.bound.shape)


def _hints(model, potential, stiffness_w, matrix, low, high, free_joint_directions):
    """Whole-box results in the coordinates y = M x of W.

    Returns:
        dict: ``scale`` (None when W is singular on components gravity acts on),
        ``sufficient`` s (None when M is not square and invertible: W's
        coordinates do not span the joints), ``dominant`` (W - diag(s) > 0 off
        the free components, which proves the box) and ``same_free`` (the free
        directions found in y map onto those found in the joints, so that both
        prove the same statement as the joint search).
    """
    m, n = matrix.shape
    if m != n or abs(np.linalg.det(matrix)) < 1e-12:
        return {'scale': None, 'sufficient': None, 'dominant': False, 'same_free': False}
    if np.array_equal(matrix, np.eye(n)):
        bound, y_low, y_high = potential, low, high
    else:
        centre, half = 0.5 * (low + high), 0.5 * (high - low)
        y_centre, y_half = matrix @ centre, np.abs(matrix) @ half   # hull of the image
        y_low, y_high = y_centre - y_half, y_centre + y_half
        try:
            bound = TrigPotential(model, joint_map=matrix)
        except ModelError:
            bound = _MappedBound(potential, matrix, centre, half)
    reduction = _Reduction(bound, stiffness_w)
    active = bound.active
    scale = _whitened_bound(bound, reduction, y_low, y_high) if len(active) else None
    sufficient = _sufficient_stiffness(bound, y_low, y_high)
    # Reduced W (Schur complement of the stiff components gravity does not act on)
    # minus diag(s) > 0: then reduced W + d2V/dy2 > 0 (module docstring).
    dominant = bool(len(active)) and np.linalg.eigvalsh(
        reduction.reduced - np.diag(sufficient[active]))[0] > 0.0
    mapped = np.linalg.solve(matrix, reduction.free_directions)
    count = free_joint_directions.shape[1]
    same = mapped.shape[1] == count and (not count or np.linalg.matrix_rank(
        np.hstack([free_joint_directions, mapped]), tol=1e-9) == count)
    return {'scale': scale, 'sufficient': sufficient, 'dominant': bool(dominant),
            'same_free': bool(same)}


def _embed_boxes(boxes, active, lower, upper):
    full = np.empty((len(boxes), 2, len(lower)))
    full[:, 0] = lower
    full[:, 1] = upper
    full[:, :, active] = boxes
    return full


def _grow_region(centre, root_low, root_high, blockers):
    """A coordinate-wise maximal box around ``centre`` whose interior meets no blocker.

    First the box centre + t (root - centre) grows uniformly (largest t), then each
    side of each coordinate in turn moves out to the nearest blocker.
    """
    if not len(blockers):
        return np.stack([root_low, root_high])
    low_b, high_b = blockers[:, 0], blockers[:, 1]
    if np.any(np.all((low_b <= centre) & (high_b >= centre), axis=1)):
        return None
    with np.errstate(divide='ignore', invalid='ignore'):
        below = np.where(high_b <= centre, (centre - high_b) / (centre - root_low), 0.0)
        above = np.where(low_b >= centre, (low_b - centre) / (root_high - centre), 0.0)
    below = np.nan_to_num(below, nan=np.inf, posinf=np.inf)
    above = np.nan_to_num(above, nan=np.inf, posinf=np.inf)
    scale = min(1.0, float(np.min(np.max(np.maximum(below, above), axis=1))))
    low = centre - scale * (centre - root_low)
    high = centre + scale * (root_high - centre)
    for axis in range(len(centre)):
        others = np.ones(len(centre), dtype=bool)
        others[axis] = False
        overlapping = np.all((low_b[:, others] < high[others])
                             & (high_b[:, others] > low[others]), axis=1)
        lower_side = overlapping & (high_b[:, axis] <= low[axis])
        low[axis] = max([root_low[axis]] + list(high_b[lower_side, axis]))
        upper_side = overlapping & (low_b[:, axis] >= high[axis])
        high[axis] = min([root_high[axis]] + list(low_b[upper_side, axis]))
    return np.stack([low, high])


def _refine_minimum(report, low, high, start, active, rng, samples=1024, iterations=80):
    """Smallest ``report`` value near the best found: random samples, then a pattern search."""
    if not len(active):
        return float(report(start[None])[0]), start
    points = np.repeat(start[None], samples, axis=0)
    points[:, active] = rng.uniform(low[active], high[active], size=(samples, len(active)))
    points = np.vstack([start[None], points])
    values = report(points)
    best = int(np.argmin(values))
    point, value = points[best].copy(), float(values[best])
    step = 0.125 * (high - low)
    for _ in range(iterations):
        trial = np.repeat(point[None], 2 * len(active), axis=0)
        for row, axis in enumerate(active):
            trial[2 * row, axis] += step[axis]
            trial[2 * row + 1, axis] -= step[axis]
        trial = np.clip(trial, low, high)
        values = report(trial)
        best = int(np.argmin(values))
        if values[best] < value:
            point, value = trial[best], float(values[best])
        else:
            step = 0.5 * step
            if np.max(step[active]) < 1e-7:
                break
    return value, point


def joint_pd_certificate(model, W, joint_map=None, lower=None, upper=None, centre=None,
                         resolution_rad=DEFAULT_RESOLUTION_RAD, max_boxes=None,
                         potential=None, stop_on_violation=False):
    """Decide (3-40), W + d2V/dx2 > 0, for every joint position of a box.

    Args:
        model: The robot model.
        W: Stiffness of (3-36) in the coordinates y = M x: (m x m) matrix or its diagonal.
        joint_map: (m x dof) constant map M (e.g. S.I absolute angles); default y = x.
        lower, upper: The joint box (dof,); default the joint limits, [-pi, pi] for
            continuous joints. A revolute range wider than 2 pi is checked on the
            2 pi window about its middle (V is 2 pi-periodic in the joint angles).
        centre: Joint position around which to grow the summary box; default the
            hanging pose x = 0 (clipped into the box).
        resolution_rad: Boxes are not split below this width along the chosen joint.
        max_boxes: Budget of boxes to examine; default 20000 when at most 4 joints
            enter V, else 8000 (a few seconds either way).
        potential: A ``TrigPotential`` of ``model`` to reuse (built if None).
        stop_on_violation: Stop at the first violating point (verdict only, no region).

    Returns:
        PdCertificate: the verdict, the certified region and the smallest eigenvalue found.

    Raises:
        ConfigError: Bad W, map, box or budget.
    """
    stiffness, stiffness_w, matrix = joint_stiffness(model, W, joint_map)
    low, high = joint_box(model, lower, upper)
    # V is 2 pi-periodic in every revolute joint: a wider range adds no new Hessian.
    wide = np.asarray(model.is_revolute, dtype=bool) & (high - low > 2.0 * np.pi)
    middle = 0.5 * (low + high)
    low = np.where(wide, middle - np.pi, low)
    high = np.where(wide, middle + np.pi, high)
    if centre is None:
        centre = np.zeros(model.dof)
    centre = float_vector('centre', centre, model.dof)
    centre = np.clip(centre, low, high)
    if potential is None:
        potential = TrigPotential(model)
    if max_boxes is None:
        max_boxes = DEFAULT_MAX_BOXES if len(potential.active) <= 4 else LARGE_MAX_BOXES
    max_boxes = integer('max_boxes', max_boxes, minimum=1)
    resolution_rad = finite_float('resolution_rad', resolution_rad, minimum=1e-9)
    reduction = _Reduction(potential, stiffness)
    active = reduction.active
    report = _reporter(potential, stiffness, matrix, reduction)
    whole = np.stack([low, high])[None]
    empty = np.zeros((0, 2, model.dof))
    scale = None
    if len(active):
        scale = _whitened_bound(potential, reduction, low, high)
    hints = _hints(model, potential, stiffness_w, matrix, low, high, reduction.free_directions)
    best_scale = scale
    if hints['same_free'] and hints['scale'] is not None:
        best_scale = hints['scale'] if scale is None else min(scale, hints['scale'])
    sufficient = hints['sufficient']
    at_once = (best_scale is not None and best_scale < 1.0 - _SAFETY) or (
        hints['same_free'] and hints['dominant'])
    base = {'joint_names': tuple(model.joint_names),
            'free_joints': _free_names(model, reduction.free_directions),
            'lower': low, 'upper': high, 'region_centre': centre,
            'certifying_scale': best_scale, 'sufficient_stiffness': sufficient,
            '_active': active}
    rng = np.random.default_rng(3040)
    if not len(active) or at_once:
        # Gravity acts on no joint (K alone, positive definite off the free directions),
        # or the entrywise bound of d2V/dx2 (or of d2V/dy2, congruent) settles the whole
        # box at once, by the scale or by diagonal dominance.
        value, at = _refine_minimum(report, low, high, centre, active, rng)
        return PdCertificate(verdict='certified', min_eigenvalue=value, min_eigenvalue_at=at,
                             certified_boxes=whole, violated_boxes=empty, undecided_boxes=empty,
                             certified_fraction=1.0, region=whole[0], boxes_evaluated=0,
                             complete=True, **base)
    search = _Search(potential, reduction, low, high, centre, resolution_rad, max_boxes,
                     report, stop_on_violation)
    leaves, evaluated, complete = search.run()
    value, at = _refine_minimum(report, low, high, search.best_at, active, rng)
    reduced_at = reduction.reduced + potential.hessian(at[None])[0][np.ix_(active, active)]
    violated = search.violation_found or np.linalg.eigvalsh(reduced_at)[0] <= 0.0
    if value > search.best_value:
        value, at = search.best_value, search.best_at
    blockers = np.concatenate([leaves[-1], leaves[0]])
    verdict = 'certified' if not len(blockers) else ('violated' if violated else 'undecided')
    volume = np.prod(high[active] - low[active])
    certified_volume = float(np.sum(np.prod(leaves[1][:, 1] - leaves[1][:, 0], axis=1)))
    region = _grow_region(centre[active], low[active], high[active], blockers)
    if region is not None:
        full = np.stack([low, high])
        full[:, active] = region
        region = full
    return PdCertificate(
        verdict=verdict, min_eigenvalue=value, min_eigenvalue_at=at,
        certified_boxes=_embed_boxes(leaves[1], active, low, high),
        violated_boxes=_embed_boxes(leaves[-1], active, low, high),
        undecided_boxes=_embed_boxes(leaves[0], active, low, high),
        certified_fraction=certified_volume / volume if volume > 0 else float(not blockers),
        region=region, boxes_evaluated=evaluated, complete=complete, **base)


def _reporter(potential, stiffness, matrix, reduction):
    """Smallest eigenvalue in the coordinates of W when M is square, else of the reduced A."""
    m, n = matrix.shape
    active = reduction.active
    if m == n and abs(np.linalg.det(matrix)) > 1e-12:
        inverse = np.linalg.inv(matrix)
        free = reduction.free_directions
        # Free task components: y_i whose direction M^-1 e_i is a free joint-space direction.
        controlled = []
        for i in range(m):
            direction = inverse[:, i]
            if free.shape[1]:
                residual = direction - free @ (free.T @ direction)
                if np.linalg.norm(residual) < 1e-9 * np.linalg.norm(direction):
                    continue
            controlled.append(i)
        controlled = np.array(controlled, dtype=int)
        task_stiffness = inverse.T @ stiffness @ inverse

        def report(points):
            if not len(controlled):
                return np.full(len(points), np.inf)
            task = task_stiffness[None] + inverse.T[None] @ potential.hessian(points) @ (
                inverse[None])
            return np.linalg.eigvalsh(task[:, controlled][:, :, controlled])[:, 0]
        return report

    def report(points):
        reduced = reduction.reduced[None] + potential.hessian(points)[:, active][:, :, active]
        return np.linalg.eigvalsh(reduced)[:, 0]
    return report
