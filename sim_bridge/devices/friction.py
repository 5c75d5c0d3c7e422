"""Coulomb and viscous joint friction with stick–slip (SPEC §2.6).

Continuous-time law, per joint, at joint velocity ω:

    τ_f = −(F_c · tanh(ω / ω_s) + b · ω)

(the tanh only keeps it continuous at ω = 0; used as is when no substep is
given, e.g. for plotting).

Stepped law (Karnopp stick–slip), what a plant substep of length dt uses.
PyBullet integrates semi-implicitly: ω⁺ = ω + dt · R⁻¹ · τ with τ taken at the
start of the substep. With v = ω + dt · a the velocity the substep would end
with without friction (a = R⁻¹(τ_t − h(q, q̇)), τ_t the transmitted torque, h
gravity and velocity terms of the arm), friction is the torque that brings
the sticking joints S exactly to rest,

    (R⁻¹)_SS τ_S = −v_S / dt − (R⁻¹)_S,slip τ_slip,

where each joint may give at most F_max = F_c + b · |ω|: a joint whose stopping
torque would exceed that slips, with τ_f = ±F_max in the stopping direction,
and S is solved again without it. So an arm under loads below F_c sticks (it
does not creep), a moving joint sees F_c + b|ω| against its motion, and
friction on its own stops a joint but does not reverse it. Without
``free_acceleration`` a = 0 (friction acting on its own).

R⁻¹ and a use the inertia of the arm alone, supplied by the caller (the
emulated arm refreshes R⁻¹ every 10 substeps). Loads attached by constraints
(payload, crank) and external disturbances are not in h: under such a load a
joint creeps at about dt · (load acceleration), as an explicit friction model
does. Friction acts on the link side of the transmission (joint bearing and
the reflected friction of the drive).
"""

import numpy as np

from sim_bridge.devices.channel_device import broadcast, ChannelDevice
from takegaki_control.validation import channel_array


class Friction(ChannelDevice):
    """Per-joint Coulomb + viscous friction that sticks under loads below F_c.

    Args:
        coulomb_nm: Coulomb friction F_c, N·m, ≥ 0; scalar or one per joint.
        viscous_nm_s_per_rad: Viscous coefficient b, N·m·s/rad, ≥ 0.
        smoothing_rad_s: ω_s of the continuous-time law's tanh, rad/s, > 0.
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
        coulomb = channel_array(f'{field}.coulomb_nm', coulomb_nm, channel_count,
                                minimum=0.0)
        viscous = channel_array(f'{field}.viscous_nm_s_per_rad', viscous_nm_s_per_rad,
                                channel_count, minimum=0.0)
        smoothing = channel_array(f'{field}.smoothing_rad_s', smoothing_rad_s,
                                  channel_count, minimum=0.0, strict=True)
        self._set_parameters((coulomb, viscous, smoothing), channel_count)

    def reset(self, channel_count):
        """Size the model for ``channel_count`` joints."""
        self._check_count(channel_count)
        coulomb, viscous, smoothing = self._parameters
        self._count = channel_count
        self._coulomb = broadcast(coulomb, channel_count)
        self._viscous = broadcast(viscous, channel_count)
        self._inverse_smoothing = 1.0 / broadcast(smoothing, channel_count)
        self._scratch = np.zeros(channel_count)

    @property
    def active(self):
        """bool: True if any joint has non-zero friction."""
        coulomb, viscous, _ = self._parameters
        return bool(np.any(coulomb > 0.0) or np.any(viscous > 0.0))

    def torque(self, velocity_rad_s, dt_s=None, inverse_inertia=None, free_acceleration=None,
               out=None):
        """Friction torque at the given joint velocities.

        Args:
            velocity_rad_s: Joint velocities ω, rad/s, shape (n,).
            dt_s: Substep length, s; with ``inverse_inertia`` selects the stepped
                stick–slip law.
            inverse_inertia: R⁻¹, 1/(kg·m²), shape (n, n), or None for the
                continuous-time law.
            free_acceleration: a = R⁻¹(τ_t − h), rad/s², shape (n,): what the
                other torques do to each joint this substep; None for 0.
            out: Optional array of shape (n,) to write into.

        Returns:
            np.ndarray: τ_f, N·m.
        """
        velocity = np.asarray(velocity_rad_s, dtype=np.float64)
        if self._count is None:
            self.reset(velocity.size)
        if out is None:
            out = np.empty(self._count)
        if dt_s is None or inverse_inertia is None:
            np.multiply(velocity, self._inverse_smoothing, out=out)
            np.tanh(out, out=out)
            out *= self._coulomb
            np.multiply(velocity, self._viscous, out=self._scratch)
            out += self._scratch
            np.negative(out, out=out)
            return out
        limit = self._coulomb + self._viscous * np.abs(velocity)  # F_max
        target = -velocity / dt_s  # -v / dt, v the velocity without friction
        if free_acceleration is not None:
            target -= free_acceleration
        out[:] = 0.0
        sticking = np.ones(self._count, dtype=bool)
        while sticking.any():
            slipping = ~sticking
            stick = np.linalg.solve(inverse_inertia[np.ix_(sticking, sticking)],
                                    target[sticking]
                                    - inverse_inertia[np.ix_(sticking, slipping)] @ out[slipping])
            over = np.abs(stick) > limit[sticking]
            if not over.any():
                out[sticking] = stick
                break
            indices = np.flatnonzero(sticking)[over]
            out[indices] = np.copysign(limit[indices], stick[over])
            sticking[indices] = False
        return out
