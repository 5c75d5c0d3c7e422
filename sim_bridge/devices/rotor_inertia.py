"""Reflected rotor inertia of geared joint drives (SPEC §2.6: DC motors, chain drives).

A motor of rotor inertia J_m driving a joint through a reduction N adds
J_r = J_m · N² (kg·m², at the joint side) to the joint's diagonal inertia:

    (R(q) + diag(J_r)) q̈ = τ − h(q, q̇)

(h: gravity, Coriolis and centrifugal terms of the arm). A URDF holds link
inertias only and PyBullet has no joint armature, so the emulated arm
applies, at the start of each physics substep,

    τ' = R (R + diag(J_r))⁻¹ (τ − h) + h,

with R = ``calculateMassMatrix`` and h = ``calculateInverseDynamics`` at
zero acceleration, both at the substep's start state. PyBullet's
semi-implicit step takes q̈ = R⁻¹(τ' − h) at that state, which is then
exactly (R + diag(J_r))⁻¹ (τ − h).

Exact for the arm alone. A payload's inertia and weight are added to R and
h by the emulated arm (``AttachedPayload.joint_space_terms``; its
velocity-product terms left out), so it moves with the rotors too. Other
forces PyBullet adds inside the step act against the arm's inertia without
J_r: constraint forces of joint limits and the crank grip, external
disturbances and the URDF's joint damping (off by default). The rotor is
modelled on the joint side of the transmission (as friction is); backlash
separates the drive's own small motor-side inertia
(``backlash.motor_inertia_kgm2``), not this one.

It is the arm, not an imperfection of its hardware: a comparison run on
"ideal hardware" keeps it.
"""

import numpy as np

from sim_bridge.devices.channel_device import broadcast, ChannelDevice
from takegaki_control.validation import channel_array


class RotorInertia(ChannelDevice):
    """Per-joint reflected rotor inertia J_r = J_m · N², emulated by a torque transform.

    Args:
        inertia_kg_m2: J_r per joint, kg·m², ≥ 0 (at the joint side); scalar
            or one per joint.
        channel_count: Number of joints, or None to take it from the first call.
        field: Dotted prefix of error fields.

    Raises:
        ConfigError, ConfigTypeError: A parameter is invalid; ``field`` names it.
    """

    KEYS = ('inertia_kg_m2',)
    DEFAULT_FIELD = 'rotor_inertia'

    def __init__(self, inertia_kg_m2=0.0, channel_count=None, field='rotor_inertia'):
        self._field = field
        inertia = channel_array(f'{field}.inertia_kg_m2', inertia_kg_m2, channel_count,
                                minimum=0.0)
        self._set_parameters((inertia,), channel_count)

    def reset(self, channel_count):
        """Size the model for ``channel_count`` joints."""
        self._check_count(channel_count)
        self._count = channel_count
        self._inertia = broadcast(self._parameters[0], channel_count)

    @property
    def active(self):
        """bool: True if any joint has a non-zero J_r."""
        return bool(np.any(self._parameters[0] > 0.0))

    @property
    def inertia_kg_m2(self):
        """np.ndarray: J_r per joint, kg·m² (a copy); needs the channel count known."""
        return self._inertia.copy()

    def augmented_mass_matrix(self, mass_matrix):
        """Return R + diag(J_r), kg·m², shape (n, n) (a new array)."""
        mass_matrix = np.asarray(mass_matrix, dtype=np.float64)
        if self._count is None:
            self.reset(mass_matrix.shape[0])
        augmented = mass_matrix.copy()
        augmented[np.diag_indices_from(augmented)] += self._inertia
        return augmented

    def plant_torque(self, torque_nm, mass_matrix, bias_nm, out=None):
        """Torque τ' to apply to a plant without J_r so that it moves as the arm with it.

        Args:
            torque_nm: Joint torque τ the arm (with its rotors) receives, N·m, shape (n,).
            mass_matrix: R(q) of the plant at the substep's start state, kg·m², (n, n).
            bias_nm: h(q, q̇) of the plant at that state (inverse dynamics at
                q̈ = 0: gravity, Coriolis, centrifugal), N·m, shape (n,).
            out: Optional array of shape (n,) to write into.

        Returns:
            np.ndarray: τ' = R (R + diag(J_r))⁻¹ (τ − h) + h, N·m.
        """
        mass_matrix = np.asarray(mass_matrix, dtype=np.float64)
        bias = np.asarray(bias_nm, dtype=np.float64)
        acceleration = np.linalg.solve(self.augmented_mass_matrix(mass_matrix),
                                       np.asarray(torque_nm, dtype=np.float64) - bias)
        if out is None:
            out = np.empty(bias.shape)
        np.matmul(mass_matrix, acceleration, out=out)
        out += bias
        return out
