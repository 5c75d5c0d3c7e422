"""Current-controlled DC amplifier of the experimental arm (SPEC §2.6).

The servo computes a joint torque; the amplifier turns it into a current
command i_c = τ / K_t, limits it to ±i_max, and its current loop follows the
command with a first-order lag of time constant T. The motor then produces
τ_applied = K_t · i.

The current loop is discretised exactly for a command held over a substep
of length dt (zero-order hold):

    i(t_k + dt) = i_c + (i(t_k) − i_c) · e^(−dt/T)

and the torque handed to the physics for that substep is K_t times the mean
current over it,

    ī = i_c + (i(t_k) − i_c) · (T/dt) · (1 − e^(−dt/T)),

so the torque impulse over every substep is exact whatever dt is. T = 0
is an ideal current loop (i = i_c). Saturating the command (not the state)
keeps |i| ≤ i_max for every dt, since a first-order lag never overshoots.
"""

import math

import numpy as np

from sim_bridge.devices.channel_device import as_list_or_scalar, broadcast, ChannelDevice
from takegaki_control.validation import channel_array


class DcAmplifier(ChannelDevice):
    """Per-joint current-controlled amplifier and DC motor.

    Args:
        torque_constant_nm_per_a: K_t, N·m/A, > 0; scalar or one per joint.
        current_limit_a: i_max, A, > 0; scalar, one per joint, or None for
            no limit.
        time_constant_s: Current-loop time constant T, s, ≥ 0 (0 = ideal).
        channel_count: Number of joints, or None to take it from the first
            command.
        field: Dotted prefix of error fields.

    Raises:
        ConfigError, ConfigTypeError: A parameter is invalid; ``field`` names it.
    """

    KEYS = ('torque_constant_nm_per_a', 'current_limit_a', 'time_constant_s')
    DEFAULT_FIELD = 'amplifier'

    def __init__(self, torque_constant_nm_per_a=1.0, current_limit_a=None, time_constant_s=0.0,
                 channel_count=None, field='amplifier'):
        self._field = field
        k_t = channel_array(f'{field}.torque_constant_nm_per_a', torque_constant_nm_per_a,
                            channel_count, minimum=0.0, strict=True)
        if current_limit_a is None:
            limit = np.full(k_t.size, math.inf)
        else:
            limit = channel_array(f'{field}.current_limit_a', current_limit_a,
                                  channel_count, minimum=0.0, strict=True)
        tau = channel_array(f'{field}.time_constant_s', time_constant_s, channel_count,
                            minimum=0.0)
        self._limited = current_limit_a is not None
        self._set_parameters((k_t, limit, tau), channel_count)

    def to_config(self):
        """Return the parameters as a mapping :meth:`from_config` accepts."""
        k_t, limit, tau = self._parameters
        return {'torque_constant_nm_per_a': as_list_or_scalar(k_t),
                'current_limit_a': as_list_or_scalar(limit) if self._limited else None,
                'time_constant_s': as_list_or_scalar(tau)}

    def reset(self, channel_count):
        """Size the amplifier for ``channel_count`` joints and zero the currents."""
        self._check_count(channel_count)
        k_t, limit, tau = self._parameters
        self._count = channel_count
        self._k_t = broadcast(k_t, channel_count)
        self._limit = broadcast(limit, channel_count)
        self._tau = broadcast(tau, channel_count)
        self._current = np.zeros(channel_count)
        self._command = np.zeros(channel_count)
        self._saturated = np.zeros(channel_count, dtype=bool)
        self._decay = np.zeros(channel_count)
        self._mean_gain = np.zeros(channel_count)
        self._scratch = np.zeros(channel_count)
        self._dt_s = None

    @property
    def current_a(self):
        """np.ndarray: Motor currents at the end of the last substep, A (a copy)."""
        return self._current.copy()

    @property
    def saturated(self):
        """np.ndarray: Per joint, True if the last command exceeded the limit (a copy)."""
        return self._saturated.copy()

    @property
    def torque_limit_nm(self):
        """np.ndarray: Largest torque magnitude the amplifier can give, K_t·i_max."""
        return self._k_t * self._limit

    def set_command(self, torque_command_nm):
        """Latch a torque command for the following substeps.

        Args:
            torque_command_nm: Commanded joint torques, N·m, one per joint.

        Returns:
            np.ndarray: The saturation flags (internal buffer; do not keep).

        Raises:
            InputError: Wrong length or a non-finite entry.
        """
        command = self._channel_input('torque_command', torque_command_nm, 'torques in N·m')
        np.divide(command, self._k_t, out=self._command)
        np.greater(np.abs(self._command), self._limit, out=self._saturated)
        np.clip(self._command, -self._limit, self._limit, out=self._command)
        return self._saturated

    def advance(self, dt_s, out):
        """Advance the current loop one substep under the latched command.

        Args:
            dt_s: Substep length, s, > 0.
            out: Array of shape (n,) receiving K_t times the mean current, N·m.

        Returns:
            np.ndarray: ``out``.
        """
        if dt_s != self._dt_s:
            self._discretise(dt_s)
        scratch = self._scratch
        np.subtract(self._current, self._command, out=scratch)
        np.multiply(scratch, self._mean_gain, out=out)
        out += self._command
        out *= self._k_t
        scratch *= self._decay
        np.add(self._command, scratch, out=self._current)
        return out

    def step(self, torque_command_nm, dt_s):
        """Latch ``torque_command_nm`` and advance one substep of ``dt_s``.

        Returns:
            np.ndarray: Applied torque K_t·ī, N·m (fresh array).
        """
        self.set_command(torque_command_nm)
        return self.advance(dt_s, np.empty(self._count))

    def _discretise(self, dt_s):
        """Cache e^(−dt/T) and (T/dt)(1 − e^(−dt/T)) for substep ``dt_s``."""
        lagged = self._tau > 0.0
        ratio = np.divide(dt_s, self._tau, out=np.full(self._count, math.inf), where=lagged)
        np.exp(-ratio, out=self._decay)
        self._mean_gain[:] = 0.0
        np.divide(-np.expm1(-ratio), ratio, out=self._mean_gain, where=lagged)
        self._dt_s = dt_s
