"""Chain backlash between each motor and its link (SPEC §2.6).

Model: a rigid transmission with a dead zone of width ``gap_rad`` (total
play, in link angle) and a motor-side inertia J_m (reflected to the link)
that matters only while the play is crossed; a hybrid per joint:

- *engaged* (motor against one flank, side c = ±1): the motor angle is
  slaved to the link, θ_m = θ_l + c·gap/2, and the transmitted torque is
  the motor torque: engaged, the motor's inertia is taken as part of the
  link's (the 6-DOF URDF's joint-axis inertias already include reflected
  rotor inertia). The flank separates when keeping it would need a pulling
  torque, c·(τ_m − J_m·θ̈_l) < 0, θ̈_l the link acceleration of the last
  substep.
- *in the gap* (c = 0): no torque reaches the link. The motor moves on its
  own, ω_m += dt·τ_m/J_m, θ_m += dt·ω_m (semi-implicit Euler), against the
  link's predicted θ_l + dt·ω_l. In the substep in which it reaches a flank
  the impact is perfectly inelastic: the motor's momentum relative to the
  link, J_m·(ω_m − ω_l), goes to the link within that same substep (so the
  whole torque impulse dropped while crossing arrives at once, the
  "knock"), and the joint is engaged. A contact the link makes by itself
  (e.g. falling onto the motor) is found after the step and its, small,
  impulse J_m·Δω passed on in the next substep.

Why this and not a stiff deadband spring between motor and link: a spring
stiff enough to look like a chain (10⁴ N·m/rad) against a light motor
inertia has a natural frequency far above what an explicit coupling at 1 kHz
can integrate, while a soft one lets gravity deflect the joint by degrees.
The hybrid model has no stiffness, so no step-size limit of its own; impacts
are inelastic, so it only dissipates. Handing the impact over in the same
substep matters: a version that delivered it one substep late doubled the
torque of the next substep and drove stiff PD loops unstable at 1 kHz. The
cost of the model is a crossing resolved to one substep, and its
assumptions: J_m well below the link's effective inertia (the impulse is
computed as if the link did not give way), potentiometers on the link side
(the play is not seen by the sensors, only felt through the torque).

The first command (or :meth:`engage`) starts every joint engaged on the side
its torque pushes, as if the arm had been holding its pose already; a joint
with zero initial torque starts centred in the gap.
"""

import math

import numpy as np

from sim_bridge.devices.channel_device import broadcast, ChannelDevice
from takegaki_control.validation import channel_array


class Backlash(ChannelDevice):
    """Per-joint backlash with a light motor-side inertia (hybrid contact model).

    Args:
        gap_rad: Total play of each transmission, rad of link angle, ≥ 0;
            scalar or one per joint. 0 = rigid (pass-through).
        motor_inertia_kgm2: Motor-side inertia J_m reflected to the link,
            kg·m², > 0; keep it well below the links' effective inertias.
        channel_count: Number of joints, or None to take it from the first call.
        field: Dotted prefix of error fields.

    Raises:
        ConfigError, ConfigTypeError: A parameter is invalid; ``field`` names it.
    """

    KEYS = ('gap_rad', 'motor_inertia_kgm2')
    DEFAULT_FIELD = 'backlash'

    def __init__(self, gap_rad=0.0, motor_inertia_kgm2=1e-4, channel_count=None,
                 field='backlash'):
        self._field = field
        gap = channel_array(f'{field}.gap_rad', gap_rad, channel_count, minimum=0.0)
        inertia = channel_array(f'{field}.motor_inertia_kgm2', motor_inertia_kgm2,
                                channel_count, minimum=0.0, strict=True)
        self._started = False
        self._set_parameters((gap, inertia), channel_count)

    def reset(self, channel_count):
        """Size the model for ``channel_count`` joints; the next call engages afresh."""
        self._check_count(channel_count)
        gap, inertia = self._parameters
        self._count = channel_count
        self._half_gap = (0.5 * broadcast(gap, channel_count)).tolist()
        self._inertia = broadcast(inertia, channel_count).tolist()
        self._side = [0] * channel_count
        self._motor_position = [0.0] * channel_count
        self._motor_velocity = [0.0] * channel_count
        self._impulse_torque = [0.0] * channel_count
        self._previous_velocity = [0.0] * channel_count
        self._link_acceleration = [0.0] * channel_count
        self._started = False

    @property
    def active(self):
        """bool: True if any joint has play (gap > 0)."""
        return bool(np.any(self._parameters[0] > 0.0))

    @property
    def engaged_side(self):
        """np.ndarray: Per joint +1 / −1 (flank in contact) or 0 (in the gap)."""
        return np.array(self._side, dtype=np.int64)

    def engage(self, motor_torque_nm, link_positions, link_velocities):
        """Start every joint engaged on the side its torque pushes (centred if zero)."""
        if self._count is None:
            self.reset(len(link_positions))
        for i in range(self._count):
            side = int(math.copysign(1.0, motor_torque_nm[i])) if motor_torque_nm[i] else 0
            self._side[i] = side
            self._motor_position[i] = link_positions[i] + side * self._half_gap[i]
            self._motor_velocity[i] = link_velocities[i]
            self._impulse_torque[i] = 0.0
            self._previous_velocity[i] = link_velocities[i]
            self._link_acceleration[i] = 0.0
        self._started = True

    def transmit(self, motor_torque_nm, link_positions, link_velocities, dt_s, out):
        """Torque reaching each link during the coming substep.

        Args:
            motor_torque_nm: Motor torques τ_m, N·m, shape (n,).
            link_positions: Link angles θ_l at the start of the substep, rad.
            link_velocities: Link velocities ω_l at the start of the substep, rad/s.
            dt_s: Substep length, s.
            out: Array of shape (n,) receiving the transmitted torque, N·m.

        Returns:
            np.ndarray: ``out``.
        """
        if not self._started:
            self.engage(motor_torque_nm, link_positions, link_velocities)
        side = self._side
        for i in range(self._count):
            torque = float(motor_torque_nm[i])
            if self._half_gap[i] == 0.0:
                out[i] = torque
                continue
            inertia = self._inertia[i]
            if side[i] and side[i] * (torque - inertia * self._link_acceleration[i]) < 0.0:
                side[i] = 0
                self._motor_velocity[i] = float(link_velocities[i])
            if side[i]:
                out[i] = torque + self._impulse_torque[i]
            else:
                out[i] = self._impulse_torque[i] + self._cross(i, torque, float(link_positions[i]),
                                                               float(link_velocities[i]), dt_s)
            self._impulse_torque[i] = 0.0
        return out

    def _cross(self, i, torque, link_position, link_velocity, dt_s):
        """Move joint i's free motor one substep; return the torque its impact passes on."""
        inertia = self._inertia[i]
        half_gap = self._half_gap[i]
        velocity = self._motor_velocity[i] + dt_s * torque / inertia
        position = self._motor_position[i] + dt_s * velocity
        offset = position - (link_position + dt_s * link_velocity)
        if -half_gap < offset < half_gap:
            self._motor_velocity[i] = velocity
            self._motor_position[i] = position
            return 0.0
        contact = 1 if offset > 0.0 else -1
        self._side[i] = contact
        return contact * max(0.0, contact * inertia * (velocity - link_velocity) / dt_s)

    def settle(self, link_positions, link_velocities, dt_s):
        """Update contacts after the physics substep.

        Args:
            link_positions: Link angles θ_l at the end of the substep, rad.
            link_velocities: Link velocities ω_l at the end of the substep, rad/s.
            dt_s: Length of the substep just taken, s.
        """
        side = self._side
        for i in range(self._count):
            position = float(link_positions[i])
            velocity = float(link_velocities[i])
            self._link_acceleration[i] = (velocity - self._previous_velocity[i]) / dt_s
            self._previous_velocity[i] = velocity
            half_gap = self._half_gap[i]
            if half_gap == 0.0:
                continue
            if side[i]:
                self._motor_position[i] = position + side[i] * half_gap
                self._motor_velocity[i] = velocity
                continue
            offset = self._motor_position[i] - position
            if offset >= half_gap or offset <= -half_gap:
                contact = 1 if offset > 0.0 else -1
                approach = self._motor_velocity[i] - velocity
                if contact * approach > 0.0:
                    self._impulse_torque[i] = self._inertia[i] * approach / dt_s
                side[i] = contact
                self._motor_position[i] = position + contact * half_gap
                self._motor_velocity[i] = velocity
