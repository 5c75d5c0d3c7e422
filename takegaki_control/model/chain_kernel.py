"""Compiled forward pass of a serial chain: frames, gravity and Jacobians in one call.

A servo cycle needs the gravity torque, the hand pose, the hand Jacobian and
the rates of the hand frame's axes. Done with numpy, each is a handful of
small-array calls whose fixed per-call cost dominates (tens of microseconds
for 6 joints). Here one loop over the chain computes all of them; with numba
installed (it is pinned in requirements.txt) the loop is compiled once and
cached on disk, without it the same code runs as plain Python.
"""

import math

import numpy as np
from numpy.typing import ArrayLike

from takegaki_control.model.compiled import njit


# Columns of the packed chain constants, one row per joint.
FIXED_ROTATION, FIXED_POSITION, AXIS, REVOLUTE, MASS, COM, SUBTREE_MASS = (
    slice(0, 9), slice(9, 12), slice(12, 15), 15, 16, slice(17, 20), 20)
CHAIN_COLUMNS = 21


def pack_chain(fixed_rotation: ArrayLike, fixed_position: ArrayLike, axis: ArrayLike,
               revolute: ArrayLike, body_mass: ArrayLike, body_com: ArrayLike,
               subtree_mass: ArrayLike) -> np.ndarray:
    """Pack the per-joint constants into the (n, 21) array ``forward_pass`` reads."""
    n = len(np.asarray(axis))
    chain = np.empty((n, CHAIN_COLUMNS))
    chain[:, FIXED_ROTATION] = np.reshape(fixed_rotation, (n, 9))
    chain[:, FIXED_POSITION] = fixed_position
    chain[:, AXIS] = axis
    chain[:, REVOLUTE] = revolute
    chain[:, MASS] = body_mass
    chain[:, COM] = body_com
    chain[:, SUBTREE_MASS] = subtree_mass
    return chain


def pack_extra(tip: ArrayLike, gravity: ArrayLike) -> np.ndarray:
    """Pack the hand frame (4, 4) and gravity (3,) into the (19,) array ``forward_pass`` reads."""
    return np.concatenate([np.reshape(tip, 16), gravity])


@njit(cache=True)
def _offsets(n):  # pragma: no cover - compiled
    # Start of each output in the buffer of forward_pass, and its total size.
    return (0, 9 * n, 12 * n, 15 * n, 18 * n, 18 * n + 3, 18 * n + 12, 19 * n + 12,
            25 * n + 12, 28 * n + 12, 37 * n + 12)


OUTPUTS = (('rotations', (3, 3), 'n'), ('origins', (3,), 'n'), ('axes', (3,), 'n'),
           ('coms', (3,), 'n'), ('hand_position', (3,), ''), ('hand_rotation', (3, 3), ''),
           ('torque', (), 'n'), ('jacobian', (6,), 'n'), ('arms', (3,), 'n'),
           ('axis_rates', (3, 3), 'n'))


def output_layout(n: int) -> tuple[dict, int]:
    """Where each output of ``forward_pass`` sits in its buffer: name -> (slice, shape)."""
    offsets = _offsets(n)
    layout = {}
    for index, (name, shape, per_joint) in enumerate(OUTPUTS):
        if per_joint and name in ('jacobian', 'axis_rates'):
            shape = shape + (n,)
        elif per_joint:
            shape = (n,) + shape
        layout[name] = (slice(offsets[index], offsets[index + 1]), shape)
    return layout, offsets[-1]


# Row kinds of a task plan for gather_task.
HAND_POSITION, HAND_AXIS, LINEAR, PYTHON = 0, 1, 2, 3


@njit(cache=True, nogil=True)
def gather_task(buffer: np.ndarray, q: np.ndarray, plan: np.ndarray,
                linear: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Stack task values and Jacobian rows read from a forward-pass buffer.

    Args:
        buffer: Output of ``forward_pass`` at ``q``.
        q: (n,) joint positions.
        plan: (m, 3) int rows (kind, a, b): HAND_POSITION (component a),
            HAND_AXIS (axis a, component b), LINEAR (row a of ``linear``), or
            PYTHON (left for the caller to fill).
        linear: (L, n) rows of linear joint maps.

    Returns:
        np.ndarray: (m + m n,) buffer: y, then J row-major.
    """
    m = plan.shape[0]
    out = np.zeros(m + m * q.shape[0])
    _gather_into(buffer, q, plan, linear, out, 0)
    return out


@njit(cache=True, nogil=True)
def _gather_into(buffer, q, plan, linear, out, start):  # pragma: no cover - compiled
    # gather_task's rows into out[start:start + m + m n]; PYTHON rows are left as they are.
    n = q.shape[0]
    m = plan.shape[0]
    offsets = _offsets(n)
    hand_position, hand_rotation, jacobian, rates = offsets[4], offsets[5], offsets[7], offsets[9]
    for r in range(m):
        kind, a, b = int(plan[r, 0]), int(plan[r, 1]), int(plan[r, 2])
        row = start + m + r * n
        if kind == 0:
            out[start + r] = buffer[hand_position + a]
            for k in range(n):
                out[row + k] = buffer[jacobian + a * n + k]
        elif kind == 1:
            out[start + r] = buffer[hand_rotation + b * 3 + a]
            for k in range(n):
                out[row + k] = buffer[rates + (a * 3 + b) * n + k]
        elif kind == 2:
            value = 0.0
            for k in range(n):
                value += linear[a, k] * q[k]
                out[row + k] = linear[a, k]
            out[start + r] = value


def pack_servo(chain: np.ndarray, extra: np.ndarray, plan: np.ndarray,
               linear: np.ndarray) -> np.ndarray:
    """Pack a model's and a task plan's constants into the one (flat) array ``servo_pass`` reads.

    Layout: n, m, L, then ``chain`` (n x 21), ``extra`` (19,), ``plan`` (m x 3,
    as floats) and ``linear`` (L x n), each row-major.
    """
    n, m, rows = chain.shape[0], plan.shape[0], linear.shape[0]
    return np.concatenate([[n, m, rows], np.ravel(chain), extra, np.ravel(plan),
                           np.ravel(linear)]).astype(np.float64)


def servo_pass_size(n: int, m: int) -> int:
    """Length of the ``out`` array of ``servo_pass`` for n joints and m task rows."""
    return output_layout(n)[1] + m + m * n


@njit(cache=True, nogil=True)
def servo_pass(q: np.ndarray, constants: np.ndarray,
               out: np.ndarray) -> None:  # pragma: no cover - compiled
    """A servo cycle's model work in one call: ``forward_pass`` then ``gather_task``.

    Three arrays cross the boundary and none is created inside (both cost
    microseconds per call): ``out`` is allocated by the caller.

    Args:
        q: (n,) joint positions.
        constants: From ``pack_servo``.
        out: (``servo_pass_size(n, m)``,) filled with the forward-pass buffer
            (``output_layout(n)``), then y (m,) and J (m x n) row-major as
            ``gather_task`` (PYTHON rows zero).
    """
    n = q.shape[0]
    m = int(constants[1])
    rows = int(constants[2])
    start = 3
    chain = constants[start:start + CHAIN_COLUMNS * n].reshape((n, CHAIN_COLUMNS))
    start += CHAIN_COLUMNS * n
    extra = constants[start:start + 19]
    start += 19
    plan = constants[start:start + 3 * m].reshape((m, 3))
    start += 3 * m
    linear = constants[start:start + rows * n].reshape((rows, n))
    size = _offsets(n)[10]
    _forward_into(q, chain, extra, out)
    out[size:] = 0.0
    _gather_into(out, q, plan, linear, out, size)


@njit(cache=True, nogil=True)
def forward_pass(q: np.ndarray, chain: np.ndarray,
                 extra: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """One pass base to tip, into one buffer (one array crosses the boundary).

    Args:
        q: (n,) joint positions.
        chain: (n, 21) constants from ``pack_chain``: per joint the pose of its
            frame (before its motion) in the previous body frame, its unit axis
            in its own frame, 1.0 for revolute (0.0 prismatic), the mass and
            centre of mass of its body (in the body frame), and the mass it
            carries (suffix sum).
        extra: (19,) from ``pack_extra``: the hand frame in the last body frame
            (4 x 4, row-major) and gravity in the base frame, m/s^2.

    Returns:
        np.ndarray: buffer laid out as ``output_layout(n)``: joint rotations,
        origins, axes, body centres of mass (base frame); hand position and
        rotation; gravity torque; hand Jacobian (6, n); moment arms
        d_j = sum_{i>=j} m_i (p_ci - o_j); hand axis rates, [i, c, k] =
        d(e_i)_c / dq_k.
    """
    buffer = np.empty(_offsets(q.shape[0])[10])
    _forward_into(q, chain, extra, buffer)
    return buffer


@njit(cache=True, nogil=True)
def _frames_into(q, chain, rotations, origins, axes, coms):  # pragma: no cover - compiled
    # Each joint's rotation, origin and axis and each body's centre of mass (base
    # frame), base to tip. No array is allocated (each costs tens of ns): the 3 x 3
    # products run on scalars, the constants are read in place: f[0:9] is the fixed
    # rotation (row-major), f[9:12] its position, f[12:15] the axis, f[17:20] the body's
    # centre of mass (FIXED_ROTATION, FIXED_POSITION, AXIS, COM).
    n = q.shape[0]
    # The previous body's rotation and origin (the base: identity, zero).
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    px, py, pz = 0.0, 0.0, 0.0
    for k in range(n):
        f = chain[k]
        ax, ay, az = f[12], f[13], f[14]
        angle = q[k] * f[REVOLUTE]
        s, v = math.sin(angle), 1.0 - math.cos(angle)
        # Rodrigues: I + s K + (1 - c) K^2 about the joint axis.
        t00 = 1.0 - v * (ay * ay + az * az)
        t01 = -s * az + v * ax * ay
        t02 = s * ay + v * ax * az
        t10 = s * az + v * ax * ay
        t11 = 1.0 - v * (ax * ax + az * az)
        t12 = -s * ax + v * ay * az
        t20 = -s * ay + v * ax * az
        t21 = s * ax + v * ay * az
        t22 = 1.0 - v * (ax * ax + ay * ay)
        # local = fixed rotation . turn
        l00 = f[0] * t00 + f[1] * t10 + f[2] * t20
        l01 = f[0] * t01 + f[1] * t11 + f[2] * t21
        l02 = f[0] * t02 + f[1] * t12 + f[2] * t22
        l10 = f[3] * t00 + f[4] * t10 + f[5] * t20
        l11 = f[3] * t01 + f[4] * t11 + f[5] * t21
        l12 = f[3] * t02 + f[4] * t12 + f[5] * t22
        l20 = f[6] * t00 + f[7] * t10 + f[8] * t20
        l21 = f[6] * t01 + f[7] * t11 + f[8] * t21
        l22 = f[6] * t02 + f[7] * t12 + f[8] * t22
        ox = px + r00 * f[9] + r01 * f[10] + r02 * f[11]
        oy = py + r10 * f[9] + r11 * f[10] + r12 * f[11]
        oz = pz + r20 * f[9] + r21 * f[10] + r22 * f[11]
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = (
            r00 * l00 + r01 * l10 + r02 * l20, r00 * l01 + r01 * l11 + r02 * l21,
            r00 * l02 + r01 * l12 + r02 * l22, r10 * l00 + r11 * l10 + r12 * l20,
            r10 * l01 + r11 * l11 + r12 * l21, r10 * l02 + r11 * l12 + r12 * l22,
            r20 * l00 + r21 * l10 + r22 * l20, r20 * l01 + r21 * l11 + r22 * l21,
            r20 * l02 + r21 * l12 + r22 * l22)
        wx = r00 * ax + r01 * ay + r02 * az
        wy = r10 * ax + r11 * ay + r12 * az
        wz = r20 * ax + r21 * ay + r22 * az
        if f[REVOLUTE] == 0.0:
            ox += wx * q[k]
            oy += wy * q[k]
            oz += wz * q[k]
        px, py, pz = ox, oy, oz
        rotations[k, 0, 0], rotations[k, 0, 1], rotations[k, 0, 2] = r00, r01, r02
        rotations[k, 1, 0], rotations[k, 1, 1], rotations[k, 1, 2] = r10, r11, r12
        rotations[k, 2, 0], rotations[k, 2, 1], rotations[k, 2, 2] = r20, r21, r22
        origins[k, 0], origins[k, 1], origins[k, 2] = ox, oy, oz
        axes[k, 0], axes[k, 1], axes[k, 2] = wx, wy, wz
        coms[k, 0] = px + (r00 * f[17] + r01 * f[18] + r02 * f[19])
        coms[k, 1] = py + (r10 * f[17] + r11 * f[18] + r12 * f[19])
        coms[k, 2] = pz + (r20 * f[17] + r21 * f[18] + r22 * f[19])


@njit(cache=True, nogil=True)
def _forward_into(q, chain, extra, buffer):  # pragma: no cover - compiled
    # forward_pass into buffer[:_offsets(n)[10]]; allocates nothing.
    n = q.shape[0]
    o = _offsets(n)
    rotations = buffer[o[0]:o[1]].reshape((n, 3, 3))
    origins = buffer[o[1]:o[2]].reshape((n, 3))
    axes = buffer[o[2]:o[3]].reshape((n, 3))
    coms = buffer[o[3]:o[4]].reshape((n, 3))
    hand_position = buffer[o[4]:o[5]]
    hand_rotation = buffer[o[5]:o[6]].reshape((3, 3))
    torque = buffer[o[6]:o[7]]
    jacobian = buffer[o[7]:o[8]].reshape((6, n))
    arms = buffer[o[8]:o[9]].reshape((n, 3))
    axis_rates = buffer[o[9]:o[10]].reshape((3, 3, n))
    jacobian[:, :] = 0.0
    axis_rates[:, :, :] = 0.0
    gravity = extra[16:19]
    _frames_into(q, chain, rotations, origins, axes, coms)
    last = n - 1
    r00, r01, r02 = rotations[last, 0, 0], rotations[last, 0, 1], rotations[last, 0, 2]
    r10, r11, r12 = rotations[last, 1, 0], rotations[last, 1, 1], rotations[last, 1, 2]
    r20, r21, r22 = rotations[last, 2, 0], rotations[last, 2, 1], rotations[last, 2, 2]
    px, py, pz = origins[last, 0], origins[last, 1], origins[last, 2]
    for j in range(3):  # the hand frame, extra[0:16] row-major
        hand_rotation[0, j] = r00 * extra[j] + r01 * extra[4 + j] + r02 * extra[8 + j]
        hand_rotation[1, j] = r10 * extra[j] + r11 * extra[4 + j] + r12 * extra[8 + j]
        hand_rotation[2, j] = r20 * extra[j] + r21 * extra[4 + j] + r22 * extra[8 + j]
    hand_position[0] = px + (r00 * extra[3] + r01 * extra[7] + r02 * extra[11])
    hand_position[1] = py + (r10 * extra[3] + r11 * extra[7] + r12 * extra[11])
    hand_position[2] = pz + (r20 * extra[3] + r21 * extra[7] + r22 * extra[11])

    cx, cy, cz = 0.0, 0.0, 0.0
    gx, gy, gz = gravity[0], gravity[1], gravity[2]
    for k in range(n - 1, -1, -1):
        f = chain[k]
        ax, ay, az = axes[k, 0], axes[k, 1], axes[k, 2]
        cx += f[MASS] * coms[k, 0]
        cy += f[MASS] * coms[k, 1]
        cz += f[MASS] * coms[k, 2]
        arms[k, 0] = cx - f[SUBTREE_MASS] * origins[k, 0]
        arms[k, 1] = cy - f[SUBTREE_MASS] * origins[k, 1]
        arms[k, 2] = cz - f[SUBTREE_MASS] * origins[k, 2]
        if f[REVOLUTE] != 0.0:
            # dV/dq_k = -d_k . (g x a_k)
            torque[k] = -(arms[k, 0] * (gy * az - gz * ay) + arms[k, 1] * (gz * ax - gx * az)
                          + arms[k, 2] * (gx * ay - gy * ax))
            rx = hand_position[0] - origins[k, 0]
            ry = hand_position[1] - origins[k, 1]
            rz = hand_position[2] - origins[k, 2]
            jacobian[0, k] = ay * rz - az * ry
            jacobian[1, k] = az * rx - ax * rz
            jacobian[2, k] = ax * ry - ay * rx
            jacobian[3, k] = ax
            jacobian[4, k] = ay
            jacobian[5, k] = az
            for i in range(3):
                ex, ey, ez = hand_rotation[0, i], hand_rotation[1, i], hand_rotation[2, i]
                axis_rates[i, 0, k] = ay * ez - az * ey
                axis_rates[i, 1, k] = az * ex - ax * ez
                axis_rates[i, 2, k] = ax * ey - ay * ex
        else:
            torque[k] = -f[SUBTREE_MASS] * (ax * gx + ay * gy + az * gz)
            jacobian[0, k] = ax
            jacobian[1, k] = ay
            jacobian[2, k] = az


@njit(cache=True, nogil=True)
def kinetic_energy(q: np.ndarray, q_dot: np.ndarray, chain: np.ndarray, extra: np.ndarray,
                   inertia: np.ndarray) -> float:  # pragma: no cover - compiled
    """Kinetic energy 1/2 x_dot^T R(x) x_dot of the chain, J, without forming R.

    Sums 1/2 (m_i |v_ci|^2 + w_i^T I_i w_i) over the bodies, with each body's
    centre-of-mass velocity v_ci and angular velocity w_i from the joint axes
    of one forward pass (the same terms as ``Kinematics.mass_matrix``).

    Args:
        q: (n,) joint positions, rad or m.
        q_dot: (n,) joint velocities, rad/s or m/s.
        chain: As ``forward_pass``.
        extra: As ``forward_pass`` (unused: the hand frame adds no energy).
        inertia: (n, 3, 3) inertia of each body about its centre of mass, body frame.
    """
    n = q.shape[0]
    rotations = np.empty((n, 3, 3))
    origins = np.empty((n, 3))
    axes = np.empty((n, 3))
    coms = np.empty((n, 3))
    _frames_into(q, chain, rotations, origins, axes, coms)  # as _forward_into
    return _energy_of_frames(q_dot, chain, inertia, rotations, origins, axes, coms)


@njit(cache=True, nogil=True)
def _energy_of_frames(q_dot, chain, inertia, rotations, origins, axes,
                      coms):  # pragma: no cover - compiled
    # 1/2 sum (m_i |v_ci|^2 + w_i^T I_i w_i) from one pass's frames, in one sweep base to
    # tip: w_i = sum a_j q_dot_j (revolute j <= i), and v_ci = sum a_j x (c_i - o_j) q_dot_j
    # (revolute) + a_j q_dot_j (prismatic) = w_i x c_i + u_i with u_i = sum -(a_j x o_j)
    # q_dot_j (revolute) + a_j q_dot_j (prismatic).
    n = q_dot.shape[0]
    wx, wy, wz = 0.0, 0.0, 0.0
    ux, uy, uz = 0.0, 0.0, 0.0
    energy = 0.0
    for i in range(n):
        ax, ay, az = axes[i, 0] * q_dot[i], axes[i, 1] * q_dot[i], axes[i, 2] * q_dot[i]
        if chain[i, REVOLUTE] != 0.0:
            ox, oy, oz = origins[i, 0], origins[i, 1], origins[i, 2]
            wx += ax
            wy += ay
            wz += az
            ux -= ay * oz - az * oy
            uy -= az * ox - ax * oz
            uz -= ax * oy - ay * ox
        else:
            ux += ax
            uy += ay
            uz += az
        cx, cy, cz = coms[i, 0], coms[i, 1], coms[i, 2]
        vx = wy * cz - wz * cy + ux
        vy = wz * cx - wx * cz + uy
        vz = wx * cy - wy * cx + uz
        # w in the body frame: R_i^T w
        bx = rotations[i, 0, 0] * wx + rotations[i, 1, 0] * wy + rotations[i, 2, 0] * wz
        by = rotations[i, 0, 1] * wx + rotations[i, 1, 1] * wy + rotations[i, 2, 1] * wz
        bz = rotations[i, 0, 2] * wx + rotations[i, 1, 2] * wy + rotations[i, 2, 2] * wz
        spin = (bx * (inertia[i, 0, 0] * bx + inertia[i, 0, 1] * by + inertia[i, 0, 2] * bz)
                + by * (inertia[i, 1, 0] * bx + inertia[i, 1, 1] * by + inertia[i, 1, 2] * bz)
                + bz * (inertia[i, 2, 0] * bx + inertia[i, 2, 1] * by + inertia[i, 2, 2] * bz))
        energy += chain[i, MASS] * (vx * vx + vy * vy + vz * vz) + spin
    return 0.5 * energy


@njit(cache=True, nogil=True)
def kinetic_energies(q_rows: np.ndarray, q_dot_rows: np.ndarray, chain: np.ndarray,
                     extra: np.ndarray, inertia: np.ndarray,
                     out: np.ndarray) -> None:  # pragma: no cover - compiled
    """``kinetic_energy`` of every row of a recorded run, in one call, into ``out``.

    Each value equals ``kinetic_energy`` of its row bit for bit: the frames,
    axes and centres of mass come from ``_forward_into``'s ``_frames_into``
    (only those; no hand pose, gravity or Jacobian), the sum is
    ``kinetic_energy``'s (``_energy_of_frames``), and the scratch arrays are
    allocated once.

    Args:
        q_rows: (N, n) joint positions, rad or m.
        q_dot_rows: (N, n) joint velocities, rad/s or m/s.
        chain: As ``forward_pass``.
        extra: As ``forward_pass`` (unused: the hand frame adds no energy).
        inertia: As ``kinetic_energy``.
        out: (N,) kinetic energies, J.
    """
    n = q_rows.shape[1]
    rotations = np.empty((n, 3, 3))
    origins = np.empty((n, 3))
    axes = np.empty((n, 3))
    coms = np.empty((n, 3))
    for row in range(q_rows.shape[0]):
        q, q_dot = q_rows[row], q_dot_rows[row]
        _frames_into(q, chain, rotations, origins, axes, coms)  # as _forward_into
        out[row] = _energy_of_frames(q_dot, chain, inertia, rotations, origins, axes, coms)
