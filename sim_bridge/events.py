"""Timed events the emulated arm applies to its plant (SPEC §2.6, §3.4).

- :class:`Payload`: a mass rigidly attached at a point of a link from a
  given time on, unknown to the controller's g(x). Thesis Fig. 6-13: "the
  mass of the hand part (link 4) increased by 2 kg" at t = 0, i.e. 2 kg at
  link 4's centre of mass, 0.15 m along the link (:meth:`Payload.thesis_fig_6_13`,
  as ``config/scenarios/fig6_13.yaml``).
- :class:`Disturbance`: an external force at a point of a link over a time
  window.

Points are given in the link's URDF frame (not its centre-of-mass frame);
the conversion PyBullet needs is done here.

The payload is a separate small body (a solid sphere of ``radius_m``, no
collision shape) fixed to the link by a ``JOINT_FIXED`` constraint. This
puts the mass at any point, which ``changeDynamics`` (mass only, centre of
mass unchanged) cannot; the constraint is solved by PyBullet's iterative
solver, so the load hangs on a stiff but not perfectly rigid joint.

An :class:`EventSchedule` is immutable and may serve many runs; the emulated
arm keeps the run's own progress through it.
"""

from dataclasses import dataclass
import math

import numpy as np
import pybullet

from sim_bridge.plant import IDENTITY_QUATERNION
from takegaki_control.errors import ConfigError, ConfigTypeError
from takegaki_control.validation import keys, mapping, real


def _as_point(field, value):
    if isinstance(value, (str, bytes)) or not hasattr(value, '__len__') or len(value) != 3:
        raise ConfigError(field, value, 'expected three finite numbers (x, y, z)')
    return tuple(real(f'{field}[{i}]', v) for i, v in enumerate(value))


def _as_link(field, value):
    if isinstance(value, bool) or not isinstance(value, (str, int)):
        raise ConfigTypeError(field, value, 'a link name or a PyBullet link index')
    return value


@dataclass(frozen=True)
class AttachedPayload:
    """A payload as attached in a plant.

    Attributes:
        payload: The event.
        body_id: The payload body in the plant's client.
        constraint_id: The fixed constraint holding it.
    """

    payload: object
    body_id: int
    constraint_id: int

    def joint_space_terms(self, plant):
        """The payload's share of the arm's joint-space inertia and gravity at the true state.

        For the rotor-inertia transform (``sim_bridge.devices.rotor_inertia``),
        whose R and h are the arm's alone: with these added, a payload's
        weight and inertia act against R + J_r like the arm's own links,
        not against the bare links through the constraint (on the 6-DOF
        wrist, J_r6 / R_66 = 40). The velocity-product terms of the payload
        are left out (m |v|^2 / r: well under its weight at arm speeds).

        Returns:
            tuple: (R_p, h_p): m J_v^T J_v + I J_w^T J_w, kg m^2, (n, n), and
            the gravity torque m g J_v^T e_z, N m, (n,) (I: the solid sphere's
            inertia 2/5 m r^2).
        """
        payload = self.payload
        index = plant.link_index(payload.link)
        q = plant.positions.tolist()
        zeros = [0.0] * len(q)
        linear, angular = pybullet.calculateJacobian(
            plant.body_id, index, [float(v) for v in payload.offset_m], q, zeros, zeros,
            physicsClientId=plant.client_id)
        linear, angular = np.array(linear), np.array(angular)
        mass = payload.mass_kg
        inertia = 0.4 * mass * payload.radius_m ** 2
        return (mass * linear.T @ linear + inertia * angular.T @ angular,
                mass * plant.gravity_mps2 * linear[2])


@dataclass(frozen=True)
class Payload:
    """A point-like mass rigidly attached to a link from ``time_s`` on.

    Args:
        time_s: When it is attached, s of plant time, ≥ 0.
        link: Link name (e.g. ``hand``, ``link4``) or PyBullet link index.
        mass_kg: Mass, kg, > 0.
        offset_m: Attachment point in the link's URDF frame, m.
        radius_m: Radius of the solid sphere giving its inertia, m, > 0.
        max_force_n: Largest force the fixed constraint may exert, N, > 0.

    Raises:
        ConfigError, ConfigTypeError: An invalid argument, naming it.
    """

    time_s: float
    link: object
    mass_kg: float
    offset_m: tuple = (0.0, 0.0, 0.0)
    radius_m: float = 0.02
    max_force_n: float = 1e5
    field: str = 'payload'

    KEYS = ('time_s', 'link', 'mass_kg', 'offset_m', 'radius_m', 'max_force_n')
    REQUIRED = ('time_s', 'link', 'mass_kg')

    def __post_init__(self):
        """Validate every field."""
        f = self.field
        object.__setattr__(self, 'time_s', real(f'{f}.time_s', self.time_s, minimum=0.0))
        object.__setattr__(self, 'link', _as_link(f'{f}.link', self.link))
        object.__setattr__(self, 'mass_kg', real(f'{f}.mass_kg', self.mass_kg, 0.0, strict=True))
        object.__setattr__(self, 'offset_m', _as_point(f'{f}.offset_m', self.offset_m))
        object.__setattr__(self, 'radius_m',
                           real(f'{f}.radius_m', self.radius_m, 0.0, strict=True))
        object.__setattr__(self, 'max_force_n',
                           real(f'{f}.max_force_n', self.max_force_n, 0.0, strict=True))

    @classmethod
    def thesis_fig_6_13(cls):
        """Return the load of thesis Fig. 6-13: 2 kg at S.I link 4's centre of mass at t = 0."""
        return cls(time_s=0.0, link='link4', mass_kg=2.0, offset_m=(0.0, 0.0, -0.15))

    @property
    def end_time_s(self):
        """float: Payloads stay attached: ``math.inf``."""
        return math.inf

    def attach(self, plant):
        """Create the payload body at the attachment point and fix it there.

        The body starts with the velocity of the point it is attached to, so
        attaching to a moving arm does not jolt it.

        Returns:
            AttachedPayload: The body and constraint ids.
        """
        client, arm = plant.client_id, plant.body_id
        index = plant.link_index(self.link)
        point_com = plant.point_in_com_frame(index, self.offset_m)
        com_position, com_orientation = plant.com_pose(index)
        position = pybullet.multiplyTransforms(com_position, com_orientation, point_com,
                                               IDENTITY_QUATERNION)[0]
        inertia = 0.4 * self.mass_kg * self.radius_m ** 2
        body = pybullet.createMultiBody(baseMass=self.mass_kg, baseCollisionShapeIndex=-1,
                                        baseVisualShapeIndex=-1, basePosition=position,
                                        baseOrientation=com_orientation,
                                        physicsClientId=client)
        pybullet.changeDynamics(body, -1, localInertiaDiagonal=[inertia] * 3,
                                linearDamping=0.0, angularDamping=0.0, physicsClientId=client)
        linear, angular = _point_velocity(plant, index, com_orientation, point_com)
        pybullet.resetBaseVelocity(body, linear, angular, physicsClientId=client)
        constraint = pybullet.createConstraint(
            arm, index, body, -1, pybullet.JOINT_FIXED, (0.0, 0.0, 0.0), point_com,
            (0.0, 0.0, 0.0), physicsClientId=client)
        pybullet.changeConstraint(constraint, maxForce=self.max_force_n, physicsClientId=client)
        return AttachedPayload(self, body, constraint)


def _point_velocity(plant, index, com_orientation, point_com):
    """World (linear, angular) velocity of a point given in a link's COM frame."""
    client = plant.client_id
    if index == -1:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    state = pybullet.getLinkState(plant.body_id, index, computeLinkVelocity=True,
                                  computeForwardKinematics=True, physicsClientId=client)
    v, w = state[6], state[7]
    r = pybullet.multiplyTransforms((0.0, 0.0, 0.0), com_orientation, point_com,
                                    IDENTITY_QUATERNION)[0]
    linear = (v[0] + w[1] * r[2] - w[2] * r[1], v[1] + w[2] * r[0] - w[0] * r[2],
              v[2] + w[0] * r[1] - w[1] * r[0])
    return linear, w


@dataclass(frozen=True)
class Disturbance:
    """An external force on a link over [time_s, time_s + duration_s).

    Args:
        time_s: Start, s of plant time, ≥ 0.
        duration_s: Length of the window, s, > 0.
        link: Link name or PyBullet link index.
        force_world_n: Force in the world frame, N.
        point_local_m: Point of application in the link's URDF frame, m.

    Raises:
        ConfigError, ConfigTypeError: An invalid argument, naming it.
    """

    time_s: float
    duration_s: float
    link: object
    force_world_n: tuple
    point_local_m: tuple = (0.0, 0.0, 0.0)
    field: str = 'disturbance'

    KEYS = ('time_s', 'duration_s', 'link', 'force_world_n', 'point_local_m')
    REQUIRED = ('time_s', 'duration_s', 'link', 'force_world_n')

    def __post_init__(self):
        """Validate every field."""
        f = self.field
        object.__setattr__(self, 'time_s', real(f'{f}.time_s', self.time_s, minimum=0.0))
        object.__setattr__(self, 'duration_s',
                           real(f'{f}.duration_s', self.duration_s, 0.0, strict=True))
        object.__setattr__(self, 'link', _as_link(f'{f}.link', self.link))
        object.__setattr__(self, 'force_world_n',
                           _as_point(f'{f}.force_world_n', self.force_world_n))
        object.__setattr__(self, 'point_local_m',
                           _as_point(f'{f}.point_local_m', self.point_local_m))

    @property
    def end_time_s(self):
        """float: End of the window, s."""
        return self.time_s + self.duration_s

    def apply(self, plant, link_index):
        """Apply the force for the coming physics step (PyBullet clears it after a step)."""
        position, orientation = plant.link_frame_pose(link_index)
        point = pybullet.multiplyTransforms(position, orientation, self.point_local_m,
                                            IDENTITY_QUATERNION)[0]
        pybullet.applyExternalForce(plant.body_id, link_index, self.force_world_n, point,
                                    pybullet.WORLD_FRAME, physicsClientId=plant.client_id)


_KINDS = {'payload': Payload, 'disturbance': Disturbance}


class EventSchedule:
    """An immutable list of events, ordered by start time (stable for ties).

    Args:
        events: Iterable of :class:`Payload` / :class:`Disturbance`.

    Raises:
        ConfigTypeError: An entry is not an event.
    """

    def __init__(self, events=()):
        events = list(events)
        for i, event in enumerate(events):
            if not isinstance(event, tuple(_KINDS.values())):
                raise ConfigTypeError(f'events[{i}]', event, 'a Payload or a Disturbance')
        self._events = tuple(sorted(events, key=lambda event: event.time_s))

    @classmethod
    def from_config(cls, config, field='events'):
        """Build from a list of mappings, each with ``type: payload | disturbance``.

        Example::

            [{'type': 'payload', 'time_s': 0.0, 'link': 'hand', 'mass_kg': 2.0},
             {'type': 'disturbance', 'time_s': 1.0, 'duration_s': 0.1,
              'link': 'link3', 'force_world_n': [5, 0, 0]}]

        Raises:
            ConfigError, ConfigTypeError: Naming ``events[i].<key>``.
        """
        if config is None:
            return cls(())
        if not isinstance(config, (list, tuple)):
            raise ConfigTypeError(field, config, 'a list of event mappings')
        events = []
        for i, entry in enumerate(config):
            entry_field = f'{field}[{i}]'
            entry = mapping(entry_field, entry, required=True)
            kind = entry.pop('type', None)
            if kind not in _KINDS:
                raise ConfigError(f'{entry_field}.type', kind,
                                  f'expected one of {sorted(_KINDS)}')
            event_class = _KINDS[kind]
            keys(entry_field, entry, event_class.KEYS)
            for key in event_class.REQUIRED:
                if key not in entry:
                    raise ConfigError(f'{entry_field}.{key}', None,
                                      f'missing; a {kind} needs {list(event_class.REQUIRED)}')
            events.append(event_class(field=entry_field, **entry))
        return cls(events)

    @property
    def events(self):
        """tuple: The events in start-time order."""
        return self._events

    def __iter__(self):
        """Iterate over the events in start-time order."""
        return iter(self._events)

    def __len__(self):
        """Return the number of events."""
        return len(self._events)
