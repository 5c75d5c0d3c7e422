"""The potential V(x) of a serial chain as an exact trigonometric polynomial.

Each joint transform is affine in (1, cos x_k, sin x_k) for a revolute joint
and in (1, x_k) for a prismatic one, so every centre of mass, and therefore
V(x) = -sum_b m_b g . p_b(x), is a multi-affine polynomial in those per-joint
basis functions:

    V(x) = sum_alpha C_alpha prod_k b_{alpha_k}(x_k).

The coefficients C follow exactly from V on the tensor grid x_k in {0, 2pi/3,
4pi/3} (revolute) or {0, 1} (prismatic), one small linear solve per axis, and
are checked against the model at random points. Every derivative of V is then
the same kind of polynomial, with coefficients obtained by differentiating
along one axis at a time, and can be evaluated on many points at once; and
over a box every basis product is bounded exactly, which is what the rigorous
bounds of the gain certificates need (``pd_certificate``,
``region_of_attraction``). For offline analysis only: a servo cycle
uses ``RobotModel.kinematics``.

With a joint map M the same is done for V as a function of y = M x
(x = M^-1 y), which is again such a polynomial when every component is a
sum of joint angles along parallel axes (S.I's absolute angles); the fit
check says when it is not. Without gravity (or with only vertical axes) V is
constant: no joint is active and every derivative is zero.
"""

import numpy as np

from takegaki_control.errors import ModelError

_REVOLUTE_GRID = np.array([0.0, 2.0 * np.pi / 3.0, 4.0 * np.pi / 3.0])
_PRISMATIC_GRID = np.array([0.0, 1.0])
# Derivative along one axis, acting on that axis's coefficients (new = D @ old):
# revolute (1, cos, sin)' = (0, -sin, cos); prismatic (1, x)' = (0, 1).
_REVOLUTE_D = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
_PRISMATIC_D = np.array([[0.0, 1.0], [0.0, 0.0]])
# Relative size below which a coefficient counts as rounding noise of the fit.
COEFFICIENT_TOLERANCE = 1e-12
FIT_TOLERANCE = 1e-9


def _basis_revolute(x, order):
    # Values of the order-th derivative of (1, cos, sin) at x, shape x.shape + (3,).
    cos, sin = np.cos(x), np.sin(x)
    ones = np.zeros_like(x) if order else np.ones_like(x)
    phase = [(cos, sin), (-sin, cos), (-cos, -sin), (sin, -cos)][order % 4]
    return np.stack([ones, phase[0], phase[1]], axis=-1)


def _basis_prismatic(x, order):
    if order == 0:
        return np.stack([np.ones_like(x), x], axis=-1)
    if order == 1:
        return np.stack([np.zeros_like(x), np.ones_like(x)], axis=-1)
    return np.zeros(x.shape + (2,))


def _apply_along(tensor, matrix, axis):
    # tensor with ``matrix`` applied to index ``axis`` (new[..., i, ...] = sum_j M_ij old[..., j]).
    return np.moveaxis(np.tensordot(matrix, tensor, axes=([1], [axis])), 0, axis)


def _sup_abs_cos(low, high):
    # sup |cos| over [low, high] (elementwise): 1 if a multiple of pi lies inside.
    inside = np.floor(high / np.pi) >= np.ceil(low / np.pi)
    return np.where(inside, 1.0, np.maximum(np.abs(np.cos(low)), np.abs(np.cos(high))))


def _sup_abs_sin(low, high):
    inside = np.floor(high / np.pi - 0.5) >= np.ceil(low / np.pi - 0.5)
    return np.where(inside, 1.0, np.maximum(np.abs(np.sin(low)), np.abs(np.sin(high))))


class TrigPotential:
    """V(x) of a ``RobotModel`` as a multi-affine trigonometric polynomial.

    Only the joints that enter V (``active``) carry a basis axis; the others
    are provably absent (every coefficient involving them is rounding noise,
    whose total is kept in ``residual_j``).

    Args:
        model: The robot model.
        joint_map: Square invertible (dof x dof) M: fit V(M^-1 y) as a polynomial of
            y = M x instead (each component revolute if it moves revolute joints only,
            prismatic if prismatic only). Default: the joints x themselves.

    Attributes:
        model: The model.
        joint_map: M, or None for the joints themselves.
        active: Indices of the joints (components of y) V depends on.
        coefficients: Tensor C, one axis per active joint (size 3 revolute, 2 prismatic), J.
        residual_j: Sum of |C| dropped as noise plus a rounding allowance, J; bounds the
            error of V and of each derivative entry (revolute joints).
        hessian_basis: (basis, n, n) matrices B_beta with d2V/dx2 = sum phi_beta(x) B_beta.
        derivative_bound: (n, n) matrix c[max(i, j)] bounding |d2V/dx_i dx_j| for every
            x; more generally c[m] = derivative_bound[m, m] bounds every derivative of V
            whose largest joint index is m (revolute chains without a joint map; None
            otherwise), N m.

    Raises:
        ModelError: V is not such a polynomial (it always is for a rigid serial chain
            in its joints, which would mean a modelling assumption broke; with a joint
            map it need not be), or the map mixes revolute and prismatic joints.
    """

    def __init__(self, model, joint_map=None):
        """Fit the coefficients on the tensor grid and check them at random points."""
        self.model = model
        n = model.dof
        joint_revolute = np.asarray(model.is_revolute, dtype=bool)
        self.joint_map = None
        self._inverse = np.eye(n)
        revolute = joint_revolute
        if joint_map is not None:
            self.joint_map = np.array(joint_map, dtype=float)
            self._inverse = np.linalg.inv(self.joint_map)
            moves = np.abs(self._inverse) > 0.0            # (joint, component)
            revolute = np.all(~moves | joint_revolute[:, None], axis=0)
            prismatic = np.all(~moves | ~joint_revolute[:, None], axis=0)
            if np.any(~revolute & ~prismatic):
                raise ModelError('joint_map', self.joint_map.tolist(),
                                 'a component moves both revolute and prismatic joints')
        grids = [_REVOLUTE_GRID if r else _PRISMATIC_GRID for r in revolute]
        shape = tuple(len(g) for g in grids)
        mesh = np.stack(np.meshgrid(*grids, indexing='ij'), axis=-1).reshape(-1, n)
        values = np.array([model.potential(self._inverse @ y) for y in mesh]).reshape(shape)
        coefficients = values
        for axis, is_revolute in enumerate(revolute):
            basis = (_basis_revolute if is_revolute else _basis_prismatic)(grids[axis], 0)
            coefficients = _apply_along(coefficients, np.linalg.inv(basis), axis)
        scale = max(float(np.abs(coefficients).max()), 1e-300)
        noise = np.abs(coefficients) < COEFFICIENT_TOLERANCE * scale
        dropped = float(np.abs(coefficients[noise]).sum())
        coefficients = np.where(noise, 0.0, coefficients)
        active = []
        for axis in range(n):
            moved = np.moveaxis(coefficients, axis, 0)[1:]
            if np.any(moved != 0.0):
                active.append(axis)
        self.active = np.array(active, dtype=int)
        inactive = [axis for axis in range(n) if axis not in active]
        # Joints V does not depend on: keep only their constant basis function.
        index = tuple(0 if axis in inactive else slice(None) for axis in range(n))
        self.coefficients = coefficients[index]
        self._revolute = revolute[self.active]
        self.residual_j = dropped + 64.0 * np.finfo(float).eps * float(
            np.abs(self.coefficients).sum())
        self.scale_j = scale
        self._build_hessian_basis()
        self._check(np.random.default_rng(20250101))
        self.derivative_bound = None if joint_map is not None else self._physical_bound()

    def _physical_bound(self):
        # Every derivative of V of order >= 2 with sorted joint indices i <= ... <= m is
        # -g . (a_i x (... x (a_m x d_m))), d_m = sum_{b >= m} m_b (p_b - o_m), so it is at
        # most |g| sum_{b >= m} m_b |a_m x (p_b - o_m)|. Along the chain that lever arm is
        # at most |a_m x (o_{m+1} - o_m)| (fixed in frame m) plus the later segment lengths
        # plus |p_b - o_b|, all constant for revolute joints. None with prismatic joints.
        model = self.model
        if not np.all(model.is_revolute):
            return None
        kinematics = model.kinematics(np.zeros(model.dof))
        origins = kinematics.joint_origins_world
        axes = kinematics.joint_axes_world
        centres = kinematics.body_coms_world()
        n = model.dof
        segments = np.linalg.norm(np.diff(origins, axis=0), axis=1)
        offsets = np.linalg.norm(centres - origins, axis=1)
        masses = model.body_masses
        moments = np.zeros(n)
        for joint in range(n):
            axis = axes[joint]
            moments[joint] = masses[joint] * np.linalg.norm(np.cross(axis, centres[joint]
                                                                     - origins[joint]))
            if joint + 1 < n:
                first = np.linalg.norm(np.cross(axis, origins[joint + 1] - origins[joint]))
                for body in range(joint + 1, n):
                    arm = first + segments[joint + 1:body].sum() + offsets[body]
                    moments[joint] += masses[body] * arm
        bound_by_max = np.linalg.norm(model.gravity_world) * moments * (1.0 + 1e-9)
        index = np.arange(n)
        return bound_by_max[np.maximum(index[:, None], index[None, :])]

    @property
    def dof(self):
        """Number of joints of the model."""
        return self.model.dof

    def _derivative_matrix(self, position):
        return _REVOLUTE_D if self._revolute[position] else _PRISMATIC_D

    def _build_hessian_basis(self):
        n, active = self.dof, self.active
        d = len(active)
        size = self.coefficients.size
        basis = np.zeros((size, n, n))
        for a in range(d):
            first = _apply_along(self.coefficients, self._derivative_matrix(a), a)
            for b in range(a, d):
                second = _apply_along(first, self._derivative_matrix(b), b).reshape(-1)
                basis[:, active[a], active[b]] = second
                basis[:, active[b], active[a]] = second
        if d:
            multi_index = np.array(np.unravel_index(np.arange(size), self.coefficients.shape),
                                   dtype=int).T.reshape(size, d)
        else:  # V is constant (no gravity, or only vertical axes): one constant term
            multi_index = np.zeros((size, 0), dtype=int)
        keep = np.any(basis != 0.0, axis=(1, 2))
        self.hessian_index = multi_index[keep]
        self.hessian_basis = basis[keep]
        nonzero = self.coefficients.reshape(-1) != 0.0
        self.value_index = multi_index[nonzero]
        self.value_coefficients = self.coefficients.reshape(-1)[nonzero]

    def _check(self, rng):
        model = self.model
        low = np.where(np.isfinite(model.lower_limits), model.lower_limits, -np.pi)
        high = np.where(np.isfinite(model.upper_limits), model.upper_limits, np.pi)
        joints = rng.uniform(low, high, size=(8, self.dof))
        points = joints if self.joint_map is None else joints @ self.joint_map.T
        potential = self.potential(points)
        hessian = self.hessian(points)
        scale = self.scale_j * max(1, self.coefficients.ndim)
        inverse = self._inverse
        for q, value, matrix in zip(joints, potential, hessian):
            expected = inverse.T @ model.gravity_hessian(q) @ inverse
            if (abs(value - model.potential(q)) > FIT_TOLERANCE * scale
                    or np.abs(matrix - expected).max() > FIT_TOLERANCE * scale):
                of = 'the joints' if self.joint_map is None else 'y = M x'
                raise ModelError('potential', q.tolist(),
                                 f'is not a multi-affine trigonometric polynomial of {of}')

    def tables(self, x, max_order=2):
        """Basis function derivatives at points ``x`` (N, dof) for the active joints.

        Returns:
            ndarray: (max_order + 1, N, active, 3): [order, point, joint, basis]; a
            prismatic joint's third basis slot is unused (zero).
        """
        x = np.atleast_2d(np.asarray(x, dtype=float))
        result = np.zeros((max_order + 1, x.shape[0], len(self.active), 3))
        for position, (joint, revolute) in enumerate(zip(self.active, self._revolute)):
            for order in range(max_order + 1):
                if revolute:
                    result[order, :, position] = _basis_revolute(x[:, joint], order)
                else:
                    result[order, :, position, :2] = _basis_prismatic(x[:, joint], order)
        return result

    @staticmethod
    def products(tables, multi_index, orders=None):
        """Basis products prod_k b_{index_k}^{(order_k)}(x_k) from ``tables``.

        Args:
            tables: Output of ``tables``.
            multi_index: (B, active) basis indices.
            orders: (active,) derivative order per joint (default 0).

        Returns:
            ndarray: (N, B).
        """
        count = tables.shape[1]
        result = np.ones((count, len(multi_index)))
        for position in range(multi_index.shape[1]):
            order = 0 if orders is None else orders[position]
            result *= tables[order][:, position, multi_index[:, position]]
        return result

    def potential(self, x):
        """V at points ``x`` (N, dof), J."""
        tables = self.tables(x, 0)
        return self.products(tables, self.value_index) @ self.value_coefficients

    def gradient(self, x):
        """g(x) = (dV/dx)^T at points ``x``, shape (N, dof), N m."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        tables = self.tables(x, 1)
        result = np.zeros(x.shape)
        d = len(self.active)
        for position, joint in enumerate(self.active):
            orders = [1 if p == position else 0 for p in range(d)]
            result[:, joint] = self.products(tables, self.value_index,
                                             orders) @ self.value_coefficients
        return result

    def hessian(self, x, tables=None, orders=None):
        """d2V/dx2 at points ``x`` (N, dof), shape (N, dof, dof).

        With ``orders`` (per active joint), the corresponding derivative of d2V/dx2;
        ``tables`` (from ``tables``) may be passed to reuse them.
        """
        if tables is None:
            tables = self.tables(x, 0 if orders is None else max(orders))
        values = self.products(tables, self.hessian_index, orders)
        return np.einsum('nb,bij->nij', values, self.hessian_basis)

    def hessian_derivative(self, x, position, order=1):
        """d^order/dx_k^order of d2V/dx2 for active joint number ``position``, (N, dof, dof)."""
        orders = [order if p == position else 0 for p in range(len(self.active))]
        return self.hessian(x, orders=orders)

    def box_bounds(self, centre, half_width):
        """Bounds of every Hessian basis product phi_beta over boxes, for Taylor remainders.

        With a_k = |b_k(c_k)|, e_k >= sup |b_k(x_k) - b_k(c_k)| and
        r_k >= sup |b_k(x_k) - b_k(c_k) - b_k'(c_k)(x_k - c_k)| per factor,
        expanding prod (b_k(c_k) + d_k) gives over the box |x - c| <= h

            sup |phi(x) - phi(c)| <= sum_{|S|>=1} prod_S e_k prod_{not S} a_m,
            sup |phi(x) - phi(c) - grad phi(c) (x - c)|
                <= sum_k r_k prod_{m!=k} a_m + sum_{|S|>=2} prod_S e_k prod_{not S} a_m.

        Args:
            centre: (N, dof) box centres.
            half_width: (N, dof) half-widths (>= 0).

        Returns:
            tuple: (variation, remainder), each (N, hessian basis).
        """
        centre = np.atleast_2d(np.asarray(centre, dtype=float))
        half_width = np.atleast_2d(np.asarray(half_width, dtype=float))
        count = centre.shape[0]
        shape = (count, len(self.hessian_index))
        c0, c1, c2, r1 = np.ones(shape), np.zeros(shape), np.zeros(shape), np.zeros(shape)
        for position, (joint, revolute) in enumerate(zip(self.active, self._revolute)):
            c, h = centre[:, joint], half_width[:, joint]
            if revolute:
                low, high = c - h, c + h
                value = np.abs(_basis_revolute(c, 0))
                slope = np.abs(_basis_revolute(c, 1))
                sup_d1 = np.stack([np.zeros_like(c), _sup_abs_sin(low, high),
                                   _sup_abs_cos(low, high)], axis=-1)
                sup_d2 = np.stack([np.zeros_like(c), _sup_abs_cos(low, high),
                                   _sup_abs_sin(low, high)], axis=-1)
                first = np.minimum(sup_d1 * h[:, None], 2.0 * (sup_d1 > 0.0))
                second = np.minimum(0.5 * sup_d2 * (h * h)[:, None],
                                    first + slope * h[:, None])
            else:
                value = np.abs(_basis_prismatic(c, 0))
                first = np.stack([np.zeros_like(c), h], axis=-1)
                second = np.zeros_like(first)
            column = self.hessian_index[:, position]
            a, e, r = value[:, column], first[:, column], second[:, column]
            c2 = c2 * (a + e) + c1 * e
            r1 = r1 * a + c0 * r
            c1 = c1 * a + c0 * e
            c0 = c0 * a
        return c1 + c2, r1 + c2

    def hessian_entry_bound(self, centre, half_width):
        """Entrywise bound on |d2V/dx2| over boxes, shape (N, dof, dof).

        The smaller of the basis bound sum_beta |B_beta| prod_k sup|b_k| and the
        chain bound ``derivative_bound``.
        """
        centre = np.atleast_2d(np.asarray(centre, dtype=float))
        half_width = np.atleast_2d(np.asarray(half_width, dtype=float))
        sup = np.ones((centre.shape[0], len(self.hessian_index)))
        for position, (joint, revolute) in enumerate(zip(self.active, self._revolute)):
            c, h = centre[:, joint], half_width[:, joint]
            low, high = c - h, c + h
            if revolute:
                table = np.stack([np.ones_like(c), _sup_abs_cos(low, high),
                                  _sup_abs_sin(low, high)], axis=-1)
            else:
                table = np.stack([np.ones_like(c), np.maximum(np.abs(low), np.abs(high))],
                                 axis=-1)
            sup *= table[:, self.hessian_index[:, position]]
        bound = np.einsum('nb,bij->nij', sup, np.abs(self.hessian_basis))
        if self.derivative_bound is not None:
            bound = np.minimum(bound, self.derivative_bound[None])
        return bound
