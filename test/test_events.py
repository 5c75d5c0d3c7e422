"""Tests of sim_bridge.events: payloads and disturbances applied by the emulated arm."""

import math
import os

import numpy as np
import pytest

from sim_bridge.emulated_arm import EmulatedArm
from sim_bridge.events import Disturbance, EventSchedule, Payload
from sim_bridge.plant import Plant
from takegaki_control.errors import ConfigError, ConfigTypeError
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SI_URDF = os.path.join(ROOT, 'config', 'urdf', 'si_4dof.urdf')
LENGTHS = (0.6, 0.5, 0.3)


def _settle_with_pd(arm, pose, seconds=2.0):
    """Hold ``pose`` with bare-arm gravity + a stiff PD; return the PD's share of the torque."""
    plant = arm.plant
    for _ in range(int(round(seconds / 0.001))):
        q = plant.positions
        torque = plant.gravity_torque(q) - 400.0 * (q - pose) - 40.0 * plant.velocities
        arm.apply(torque, 0.001)
    return -400.0 * (plant.positions - pose)


def test_payload_adds_exactly_m_g_lever_to_the_hold_torque():
    """A 2 kg payload at the hand needs m·g·lever more holding torque at each joint.

    At S.I's equilibrium pose θ (absolute angles), the lever of the hand
    about pitch joint j is Σᵢ≥ⱼ lᵢ sin θᵢ; the azimuth joint carries none.
    The extra torque the PD supplies (beyond the bare arm's g(q)) matches
    m·g·lever to 1e-3 N·m (the constraint is solved iteratively).
    """
    pose = np.array([0.2, -0.3, 1.5, 0.37])
    with Plant(SI_URDF, pose) as plant:
        arm = EmulatedArm(plant, events=EventSchedule([Payload(0.0, 'hand', 2.0)]))
        hold = _settle_with_pd(arm, pose, seconds=3.0)
        q = plant.positions
        assert np.max(np.abs(plant.velocities)) < 1e-5
        theta = np.cumsum(q[1:])
        levers = [sum(length * math.sin(angle) for length, angle in zip(LENGTHS[j:], theta[j:]))
                  for j in range(3)]
        expected = 2.0 * 9.8 * np.array([0.0] + levers)
        assert np.max(np.abs(hold - expected)) < 1e-3
        jacobian = plant.point_jacobian('hand')
        assert np.max(np.abs(hold - jacobian.T @ np.array([0.0, 0.0, 2.0 * 9.8]))) < 1e-3
        assert len(arm.payloads) == 1


def test_payload_at_an_offset_uses_the_link_frame():
    """A payload on link4 at (0, 0, −0.3) in its URDF frame acts like one at the hand."""
    pose = np.array([0.0, -0.2, 1.0, 0.6])
    holds = []
    for link, offset in (('hand', (0.0, 0.0, 0.0)), ('link4', (0.0, 0.0, -0.3))):
        with Plant(SI_URDF, pose) as plant:
            arm = EmulatedArm(plant, events=EventSchedule([Payload(0.0, link, 1.0, offset)]))
            holds.append(_settle_with_pd(arm, pose, seconds=1.0))
    assert np.max(np.abs(holds[0] - holds[1])) < 1e-6


def test_events_fire_when_plant_time_reaches_them():
    """A payload at t = 0.05 s is attached in the servo period that reaches 0.05 s, not before.

    Periods of 9.8 ms: the fifth ends at 0.049 s, the sixth attaches it.
    """
    pose = np.array([0.0, -0.3, 1.5, 0.37])
    with Plant(SI_URDF, pose) as plant:
        arm = EmulatedArm(plant, events=EventSchedule([Payload(0.05, 'hand', 1.0)]))
        for _ in range(5):
            arm.apply(plant.gravity_torque(), 0.0098)
        assert arm.payloads == ()
        assert np.max(np.abs(plant.positions - pose)) < 1e-9
        arm.apply(plant.gravity_torque(), 0.0098)
        assert len(arm.payloads) == 1
        assert arm.time_s == pytest.approx(6 * 0.0098, rel=1e-12)
        assert np.max(np.abs(plant.positions - pose)) > 1e-5


def test_disturbance_acts_like_the_jacobian_transpose_of_its_force():
    """During its window a force F at a link point is cancelled by −Jᵀ F; outside it is gone.

    Holding with g(q) − Jᵀ F keeps the arm still while the disturbance acts;
    once the window closes the same torque sets the arm moving.
    """
    pose = np.array([0.3, -0.3, 1.5, 0.37])
    force = np.array([3.0, -2.0, 5.0])
    point = (0.01, 0.0, -0.1)
    with Plant(SI_URDF, pose) as plant:
        event = Disturbance(0.0, 0.2, 'link4', tuple(force), point)
        arm = EmulatedArm(plant, events=EventSchedule([event]))
        for _ in range(200):
            torque = plant.gravity_torque() - plant.point_jacobian('link4', point).T @ force
            arm.apply(torque, 0.001)
        assert np.max(np.abs(plant.positions - pose)) < 1e-6
        for _ in range(50):
            torque = plant.gravity_torque() - plant.point_jacobian('link4', point).T @ force
            arm.apply(torque, 0.001)
        assert np.max(np.abs(plant.positions - pose)) > 1e-3


def test_thesis_fig_6_13_load_is_two_kilograms_on_link_4_at_time_zero():
    """The Fig. 6-13 preset is fig6_13.yaml's event: 2 kg at link 4's centre of mass, t = 0."""
    payload = Payload.thesis_fig_6_13()
    assert (payload.time_s, payload.link, payload.mass_kg, payload.offset_m) == (
        0.0, 'link4', 2.0, (0.0, 0.0, -0.15))
    with open(os.path.join(ROOT, 'config', 'scenarios', 'fig6_13.yaml')) as stream:
        event = yaml.safe_load(stream)['events'][0]
    configured = EventSchedule.from_config([event]).events[0]
    assert (configured.time_s, configured.link, configured.mass_kg, configured.offset_m) == (
        payload.time_s, payload.link, payload.mass_kg, payload.offset_m)


def test_event_configuration_errors_name_their_field():
    """Schedules from mappings validate type, keys and values, naming events[i].<key>."""
    schedule = EventSchedule.from_config([
        {'type': 'disturbance', 'time_s': 1.0, 'duration_s': 0.1, 'link': 'link3',
         'force_world_n': [5, 0, 0]},
        {'type': 'payload', 'time_s': 0.0, 'link': 'hand', 'mass_kg': 2.0}])
    assert [type(event).__name__ for event in schedule] == ['Payload', 'Disturbance']
    cases = [
        ([{'type': 'anvil'}], 'events[0].type'),
        ([{'type': 'payload', 'time_s': 0.0, 'link': 'hand'}], 'events[0].mass_kg'),
        ([{'type': 'payload', 'time_s': 0.0, 'link': 'hand', 'mass_kg': -2.0}],
         'events[0].mass_kg'),
        ([{'type': 'payload', 'time_s': math.nan, 'link': 'hand', 'mass_kg': 2.0}],
         'events[0].time_s'),
        ([{'type': 'payload', 'time_s': 0.0, 'link': 'hand', 'mass_kg': 2.0, 'colour': 1}],
         'events[0].colour'),
        ([{'type': 'disturbance', 'time_s': 0.0, 'duration_s': 0.0, 'link': 'hand',
           'force_world_n': [0, 0, 1]}], 'events[0].duration_s'),
        ([{'type': 'disturbance', 'time_s': 0.0, 'duration_s': 1.0, 'link': 'hand',
           'force_world_n': [0, 1]}], 'events[0].force_world_n'),
    ]
    for config, field in cases:
        with pytest.raises(ConfigError) as error:
            EventSchedule.from_config(config)
        assert error.value.field == field
    with pytest.raises(ConfigTypeError):
        EventSchedule.from_config({'type': 'payload'})
    with Plant(SI_URDF) as plant:
        with pytest.raises(ConfigError) as error:
            EmulatedArm(plant, events=EventSchedule([Payload(0.0, 'gripper', 1.0)]))
        assert error.value.field == 'events[0].link'
