"""Coulomb and viscous joint friction (SPEC §2.6).

Model, per joint, at joint velocity ω:

    τ_f = −(F_c · tanh(ω / ω_s) + b · ω),   then   |τ_f| ≤ |ω| / (dt · (R⁻¹)ᵢᵢ).

PyBullet integrates semi-implicitly: the substep's velocity change is
dt · R⁻¹ · τ with τ evaluated at the start of the substep. A pure Coulomb
term (sign ω) would then overshoot zero every substep near rest and chatter;
tanh smoothing alone needs ω_s so large (ω_s > dt · F_c · (R⁻¹)ᵢᵢ) that it
turns into a soft viscous law. The cap is the stick–slip fix: it is the
torque that brings joint i exactly to rest within one substep, so friction on
its own can slow a joint down to zero but never reverse it, and since τ_f·ω ≤
0 always it never injects energy. The tanh (with a small ω_s) only keeps τ_f
continuous at ω = 0, so a joint at rest sees no friction until something
moves it. Near rest under a load below F_c, the joint creeps at about
dt · (load acceleration) instead of sticking exactly: the price of an
explicit torque model, negligible at 1 kHz.

(R⁻¹)ᵢᵢ is the diagonal of the inverse joint-space inertia of the arm alone,
supplied by the caller; loads attached by constraints (payload, crank) only
add inertia, so the cap stays conservative with them. With several joints
moving, the coupling terms of R⁻¹ are not in the cap, and a caller may
refresh (R⁻¹)ᵢᵢ only every few substeps (the emulated arm does so every 10):
the guarantee is per joint and up to that inertia error, a relative
overshoot of the same small order that the next substep's friction removes.
Friction acts on the link side of the transmission (joint bearing and the
reflected friction of the drive).
"""

import numpy as np

from sim_bridge.channel_device import ChannelDevice
from sim_bridge.device_config import as_channel_array, broadcast


#: The cap is scaled by this factor so that rounding cannot take a velocity past 0.
CAP_MARGIN = 1.0 - 1e-9


class Friction(ChannelDevice):
    """Per-joint Coulomb + viscous friction, capped so it never reverses motion.

    Args:
        coulomb_nm: Coulomb friction F_c, N·m, ≥ 0; scalar or one per joint.
        viscous_nm_s_per_rad: Viscous coefficient b, N·m·s/rad, ≥ 0.
        smoothing_rad_s: ω_s of the tanh, rad/s, > 0.
        channel_count: Number of joints, or None to take it from the first call.
        field: Dotted prefix of error fields.

    Raises:
        ConfigError, ConfigTypeError: A parameter is invalid; ``field`` names it.
    """

    KEYS = ('coulomb_nm', 'viscous_nm_s_per_rad', 'smoothing_rad_s')
    DEFAULT_FIELD = 'friction'

    def __init__(self, coulomb_nm=0.0, viscous_nm_s_per_rad=0.0, smoothing_rad_s=1e-3,
                 channel_count=None, field='friction'):
        self._field = field
        coulomb = as_channel_array(f'{field}.coulomb_nm', coulomb_nm, channel_count,
                                   minimum=0.0)
        viscous = as_channel_array(f'{field}.viscous_nm_s_per_rad', viscous_nm_s_per_rad,
                                   channel_count, minimum=0.0)
        smoothing = as_channel_array(f'{field}.smoothing_rad_s', smoothing_rad_s,
                                     channel_count, minimum=0.0, strict=True)
        self._parameters = (coulomb, viscous, smoothing)
        self._count = None
        count = self._check_count(channel_count)
        if count is not None:
            self.reset(count)

    def reset(self, channel_count):
        """Size the model for ``channel_count`` joints."""
        self._check_count(channel_count)
        coulomb, viscous, smoothing = self._parameters
        self._count = channel_count
        self._coulomb = broadcast(coulomb, channel_count)
        self._viscous = broadcast(viscous, channel_count)
        self._inverse_smoothing = 1.0 / broadcast(smoothing, channel_count)
        self._scratch = np.zeros(channel_count)
        self._cap = np.zeros(channel_count)

    @property
    def active(self):
        """bool: True if any joint has non-zero friction."""
        coulomb, viscous, _ = self._parameters
        return bool(np.any(coulomb > 0.0) or np.any(viscous > 0.0))

    def torque(self, velocity_rad_s, dt_s=None, inverse_inertia_diagonal=None, out=None):
        """Friction torque at the given joint velocities.

        Args:
            velocity_rad_s: Joint velocities ω, rad/s, shape (n,).
            dt_s: Substep length, s; with ``inverse_inertia_diagonal`` enables
                the stick–slip cap.
            inverse_inertia_diagonal: (R⁻¹)ᵢᵢ, 1/(kg·m²), shape (n,), or None
                for no cap (the uncapped law, e.g. for plotting).
            out: Optional array of shape (n,) to write into.

        Returns:
            np.ndarray: τ_f, N·m, each entry opposite to ω or zero.
        """
        velocity = np.asarray(velocity_rad_s, dtype=np.float64)
        if self._count is None:
            self.reset(velocity.size)
        if out is None:
            out = np.empty(self._count)
        np.multiply(velocity, self._inverse_smoothing, out=out)
        np.tanh(out, out=out)
        out *= self._coulomb
        np.multiply(velocity, self._viscous, out=self._scratch)
        out += self._scratch
        if dt_s is not None and inverse_inertia_diagonal is not None:
            cap = self._cap
            np.multiply(inverse_inertia_diagonal, dt_s / CAP_MARGIN, out=cap)
            np.abs(velocity, out=self._scratch)
            np.divide(self._scratch, cap, out=cap)
            np.minimum(out, cap, out=out)
            np.negative(cap, out=cap)
            np.maximum(out, cap, out=out)
        np.negative(out, out=out)
        return out
