"""The thesis's experimental hardware around a plant (SPEC §2.6).

:class:`EmulatedArm` is what a servo talks to: it reads potentiometers and
takes a torque command for one servo period. Per physics substep the
command goes

    command τ_c ─► DC amplifier (current loop, saturation) ─► τ_m
        ─► backlash ─► τ_t ─► + friction(q̇) = τ ─► joint torque of the plant,

where, with the drives' reflected rotor inertia J_r emulated, the plant
receives τ' = R (R + diag J_r)⁻¹ (τ − h) + h instead of τ
(:mod:`sim_bridge.devices.rotor_inertia`),
while due events fire and active disturbances push. Each device is off
(ideal) unless configured. Runs are deterministic: the same plant set-up,
devices, events and call sequence give bit-identical states.

The period is split by :func:`~sim_bridge.plant.substep_plan` into equal
substeps no longer than ``max_substep_s``. An event fires at the first
substep whose start time is at or past its time (within 1e-9 s).
"""

from dataclasses import dataclass
import math

import numpy as np

from sim_bridge.devices.device_config import DeviceConfig
from sim_bridge.events import Disturbance, EventSchedule, Payload
from sim_bridge.plant import substep_plan
from takegaki_control.errors import ConfigError, ConfigTypeError, InputError

#: Tolerance on event times against substep start times, s.
EVENT_TIME_TOLERANCE_S = 1e-9

#: Substeps between refreshes of the inverse-inertia diagonal used by friction.
INERTIA_REFRESH_SUBSTEPS = 10


@dataclass(frozen=True, eq=False)
class SensorReading:
    """One set of sensor readings.

    Attributes:
        time_s: Plant time of the reading, s.
        joint_positions: Potentiometer readings of the joints, rad, shape (n,).
        crank_angle: Reading of the crank potentiometer, rad, or None without a crank.
    """

    time_s: float
    joint_positions: np.ndarray
    crank_angle: object


@dataclass(frozen=True, eq=False)
class AppliedEffort:
    """What one :meth:`EmulatedArm.apply` did (means are over its substeps).

    Attributes:
        start_time_s: Plant time at the start of the period, s.
        duration_s: Length of the period, s.
        substeps: Number of physics substeps.
        substep_s: Length of each substep, s.
        commanded_torque_nm: The command as received, N·m.
        motor_torque_nm: Mean amplifier output torque K_t·i, N·m.
        joint_torque_nm: Mean torque applied at the joints (after backlash and
            friction; with rotor inertia, τ before the transform), N·m.
        friction_torque_nm: Mean friction torque, N·m.
        saturated: Per joint, True if the amplifier limited the command.
    """

    start_time_s: float
    duration_s: float
    substeps: int
    substep_s: float
    commanded_torque_nm: np.ndarray
    motor_torque_nm: np.ndarray
    joint_torque_nm: np.ndarray
    friction_torque_nm: np.ndarray
    saturated: np.ndarray


class EmulatedArm:
    """Amplifiers, transmission, friction, sensors and events around a plant.

    Args:
        plant: The :class:`~sim_bridge.plant.Plant`; its time step at
            construction is the default ``max_substep_s``.
        devices: A :class:`~sim_bridge.devices.device_config.DeviceConfig`, a mapping
            for :meth:`DeviceConfig.from_dict`, or None (ideal).
        events: An :class:`~sim_bridge.events.EventSchedule` (or None).
        crank: A :class:`~sim_bridge.crank.Crank` held by the plant's hand, or None.
        max_substep_s: Largest physics substep, s.

    Raises:
        ConfigError, ConfigTypeError: Invalid devices (``devices.*``), an
            event on an unknown link (``events[i].link``) or a bad step.
    """

    def __init__(self, plant, devices=None, events=None, crank=None, max_substep_s=None):
        if devices is None:
            devices = DeviceConfig.ideal()
        elif isinstance(devices, dict):
            devices = DeviceConfig.from_dict(devices, joint_count=plant.dof)
        elif not isinstance(devices, DeviceConfig):
            raise ConfigTypeError('devices', devices, 'a DeviceConfig or a mapping')
        if events is None:
            events = EventSchedule(())
        elif not isinstance(events, EventSchedule):
            raise ConfigTypeError('events', events, 'an EventSchedule')
        if max_substep_s is None:
            max_substep_s = plant.time_step_s
        if not (isinstance(max_substep_s, (int, float)) and math.isfinite(max_substep_s)
                and max_substep_s > 0.0):
            raise ConfigError('max_substep_s', max_substep_s, 'expected a finite time > 0 in s')
        n = plant.dof
        self._plant = plant
        self._crank = crank
        self._devices = devices
        self._max_substep_s = float(max_substep_s)
        self._amplifier = devices.build('amplifier', n)
        friction = devices.build('friction', n)
        self._friction = friction if friction is not None and friction.active else None
        backlash = devices.build('backlash', n)
        self._backlash = backlash if backlash is not None and backlash.active else None
        rotor = devices.build('rotor_inertia', n)
        self._rotor = rotor if rotor is not None and rotor.active else None
        self._potentiometer = devices.build('potentiometer', n)
        self._crank_potentiometer = devices.build('crank_potentiometer', 1)
        self._events = events
        self._event_links = []
        for i, event in enumerate(events):
            try:
                self._event_links.append(plant.link_index(event.link))
            except ConfigError:
                raise ConfigError(f'events[{i}].link', event.link,
                                  f'unknown link; expected one of {plant.link_names}') from None
        self._next_event = 0
        self._active = []
        self._payloads = []
        self._motor = np.zeros(n)
        self._joint = np.zeros(n)
        self._friction_torque = np.zeros(n)
        self._plant_torque = np.zeros(n)
        self._inverse_inertia = np.eye(n)
        self._zero_acceleration = np.zeros(n)
        self._inertia_age = INERTIA_REFRESH_SUBSTEPS
        self._crank_angle_buffer = np.zeros(1)
        self._last_applied = None
        self._substep_plans = {}
        self._ideal = (self._amplifier is None and self._friction is None
                       and self._backlash is None and self._rotor is None and not len(events))

    @property
    def plant(self):
        """Plant: The true arm."""
        return self._plant

    @property
    def crank(self):
        """Crank or None: The crank the hand holds."""
        return self._crank

    @property
    def devices(self):
        """DeviceConfig: The emulated devices."""
        return self._devices

    @property
    def time_s(self):
        """float: Plant time, s."""
        return self._plant.time_s

    @property
    def max_substep_s(self):
        """float: Largest physics substep, s."""
        return self._max_substep_s

    @property
    def amplifier(self):
        """The amplifier model (DcAmplifier), None if not emulated."""
        return self._amplifier

    @property
    def backlash(self):
        """Backlash or None: The backlash model, if emulated with a gap."""
        return self._backlash

    @property
    def rotor_inertia(self):
        """The reflected rotor inertia (RotorInertia), None if not emulated or zero."""
        return self._rotor

    @property
    def payloads(self):
        """Payloads attached so far (tuple of AttachedPayload)."""
        return tuple(self._payloads)

    @property
    def last_applied(self):
        """The record (AppliedEffort) of the last :meth:`apply`, None before."""
        return self._last_applied

    def read_sensors(self):
        """Read every potentiometer once (each read draws fresh noise).

        Returns:
            SensorReading: Joint readings and the crank reading (or None).
        """
        q = self._plant.positions
        if self._potentiometer is not None:
            q = self._potentiometer.read(q)
        crank_angle = None
        if self._crank is not None:
            crank_angle = self._crank.angle
            if self._crank_potentiometer is not None:
                self._crank_angle_buffer[0] = crank_angle
                crank_angle = float(self._crank_potentiometer.read(self._crank_angle_buffer)[0])
        return SensorReading(self._plant.time_s, q, crank_angle)

    def apply(self, torque_command, duration_s):
        """Hold a joint torque command for ``duration_s`` of plant time.

        Args:
            torque_command: Commanded joint torques, N·m, in joint order.
            duration_s: Length of the servo period, s, > 0.

        Returns:
            AppliedEffort: What reached the joints (also :attr:`last_applied`).

        Raises:
            InputError: A command of the wrong length or with a non-finite
                entry, or a bad duration; nothing is stepped then.
        """
        plant = self._plant
        n = plant.dof
        try:
            command = np.array(torque_command, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError('torque_command', torque_command, f'expected {n} floats') from None
        forces = command.tolist() if command.shape == (n,) else None
        if forces is None or not all(map(math.isfinite, forces)):
            raise InputError('torque_command', torque_command,
                             f'expected {n} finite torques in N·m, one per joint')
        plan = self._substep_plans.get(duration_s)
        if plan is None:
            plan = self._substep_plans[duration_s] = substep_plan(duration_s,
                                                                  self._max_substep_s)
        count, dt = plan
        plant.set_time_step(dt)
        start_time_s = plant.time_s
        if self._ideal and count == 1:  # nothing between the command and the joints
            plant.step_unchecked(forces)
            self._last_applied = AppliedEffort(
                start_time_s, float(duration_s), 1, dt, command, command.copy(),
                command.copy(), np.zeros(n), np.zeros(n, dtype=bool))
            return self._last_applied
        amplifier, backlash, friction = self._amplifier, self._backlash, self._friction
        rotor = self._rotor
        fast = backlash is None and friction is None and rotor is None
        motor, friction_torque = self._motor, self._friction_torque
        joint = motor if fast else self._joint
        motor_sum, joint_sum, friction_sum = np.zeros(n), np.zeros(n), np.zeros(n)
        if amplifier is not None:
            saturated = amplifier.set_command(command).copy()
        else:
            saturated = np.zeros(n, dtype=bool)
            motor[:] = command
        constant = forces if fast and amplifier is None else None
        events = self._events.events
        for k in range(count):
            time_s = start_time_s + k * dt
            if self._next_event < len(events) and (
                    events[self._next_event].time_s <= time_s + EVENT_TIME_TOLERANCE_S):
                self._fire_events(time_s)
            if amplifier is not None:
                amplifier.advance(dt, motor)
            if not fast:
                q, qd = plant.state_buffers()
                if backlash is not None:
                    backlash.transmit(motor, q, qd, dt, joint)
                else:
                    joint[:] = motor
                if rotor is not None:
                    mass = plant.mass_matrix()
                    bias = plant.inverse_dynamics(q, qd, self._zero_acceleration)  # h(q, qd)
                    for attached in self._payloads:  # payloads move with the rotors too
                        payload_mass, payload_bias = attached.joint_space_terms(plant)
                        mass += payload_mass
                        bias += payload_bias
                if friction is not None:
                    if rotor is not None:  # friction stops the arm with its rotors
                        self._inverse_inertia[:] = np.linalg.inv(
                            rotor.augmented_mass_matrix(mass))
                    else:
                        self._refresh_inverse_inertia()
                        bias = plant.inverse_dynamics(q, qd, self._zero_acceleration)
                    free = self._inverse_inertia @ (joint - bias)
                    friction.torque(qd, dt, self._inverse_inertia, free, out=friction_torque)
                    joint += friction_torque
                    friction_sum += friction_torque
            if self._active:
                self._push_disturbances(time_s)
            if rotor is not None:
                applied = rotor.plant_torque(joint, mass, bias, out=self._plant_torque).tolist()
            else:
                applied = joint.tolist() if constant is None else constant
            plant.step_unchecked(applied)
            if backlash is not None:
                q, qd = plant.state_buffers()
                backlash.settle(q, qd, dt)
            motor_sum += motor
            joint_sum += joint
        scale = 1.0 / count
        self._last_applied = AppliedEffort(
            start_time_s, float(duration_s), count, dt, command, motor_sum * scale,
            joint_sum * scale, friction_sum * scale, saturated)
        return self._last_applied

    def _refresh_inverse_inertia(self):
        self._inertia_age += 1
        if self._inertia_age >= INERTIA_REFRESH_SUBSTEPS:
            self._inertia_age = 0
            self._inverse_inertia[:] = np.linalg.inv(self._plant.mass_matrix())

    def _fire_events(self, time_s):
        events = self._events.events
        while (self._next_event < len(events)
               and events[self._next_event].time_s <= time_s + EVENT_TIME_TOLERANCE_S):
            event = events[self._next_event]
            link = self._event_links[self._next_event]
            if isinstance(event, Payload):
                self._payloads.append(event.attach(self._plant))
            elif isinstance(event, Disturbance):
                self._active.append((event, link))
            self._next_event += 1

    def _push_disturbances(self, time_s):
        still_active = []
        for event, link in self._active:
            if time_s < event.end_time_s - EVENT_TIME_TOLERANCE_S:
                event.apply(self._plant, link)
                still_active.append((event, link))
        self._active = still_active
