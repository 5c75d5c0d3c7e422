"""Tests of sim_bridge.crank: the crank URDF and the hand's grip on its handle."""

import math
import os
import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest

from sim_bridge.crank import Crank, crank_urdf
from sim_bridge.plant import Plant
from takegaki_control.errors import ConfigError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SI_URDF = os.path.join(ROOT, 'config', 'urdf', 'si_4dof.urdf')
ARM6_URDF = os.path.join(ROOT, 'config', 'urdf', 'arm_6dof.urdf')
CRANK_URDF = os.path.join(ROOT, 'config', 'urdf', 'crank.urdf')


def _numbers(root):
    """Every numeric attribute of a URDF tree, keyed by element path and attribute."""
    found = {}
    for parent in root.iter():
        for child in parent:
            key = (parent.get('name'), child.tag)
            for node in child.iter():
                for attribute, value in node.attrib.items():
                    if attribute == 'name':
                        continue
                    try:
                        found[key + (node.tag, attribute)] = [float(v) for v in value.split()]
                    except ValueError:
                        found[key + (node.tag, attribute)] = value
    return found


def test_crank_urdf_at_the_thesis_radius_is_the_shipped_file():
    """crank_urdf(0.175) has the same links, joints and numbers as config/urdf/crank.urdf."""
    generated = ElementTree.fromstring(crank_urdf(0.175))
    shipped = ElementTree.parse(CRANK_URDF).getroot()
    assert _numbers(generated) == _numbers(shipped)


def test_crank_urdf_scales_with_the_radius():
    """At radius r the handle sits at r, the arm's centre of mass at r/2, its inertia ∝ r²."""
    root = ElementTree.fromstring(crank_urdf(0.35))
    handle_joint = root.find("joint[@name='handle_joint']/origin").get('xyz').split()
    assert float(handle_joint[0]) == 0.35
    arm = root.find("link[@name='crank_arm']/inertial")
    assert float(arm.find('origin').get('xyz').split()[0]) == 0.175
    assert float(arm.find('inertia').get('izz')) == pytest.approx(0.0008 * 4, rel=1e-12)
    with pytest.raises(ConfigError) as error:
        crank_urdf(0.0)
    assert error.value.field == 'crank.radius_m'


def test_crank_placed_at_the_hand_follows_the_arm_round_a_circle():
    """The hand keeps the handle within 1 mm while a joint PD turns it; φ follows the hand.

    S.I is posed with its hand 0.41 m from the base axis and the crank
    centre placed on that axis (radius = the hand's distance, initial angle
    = the hand's azimuth), so turning joint 1 at 0.2 turn/s while PD holds
    joints 2–4 moves the hand along the crank circle: φ = φ₀ + q₁.
    """
    pose = np.array([0.0, -0.7, 2.2, 0.07])
    with Plant(SI_URDF, pose) as plant:
        hand = plant.point_world('hand')
        radius = math.hypot(hand[0], hand[1])
        start_angle = math.atan2(hand[1], hand[0])
        crank = Crank(plant, radius, initial_angle_rad=start_angle)
        assert crank.grip_error_m() < 1e-6
        assert np.max(np.abs(crank.centre_world[:2])) < 1e-9
        assert crank.centre_world[2] == pytest.approx(hand[2], abs=1e-12)
        rate = 2.0 * math.pi / 5.0
        worst = 0.0
        for k in range(4000):
            t = k * plant.time_step_s
            reference = pose.copy()
            reference[0] = rate * (t - 0.5 if t > 1.0 else 0.5 * t * t)
            q = plant.positions
            plant.step_once(plant.gravity_torque(q) - 400.0 * (q - reference)
                            - 40.0 * plant.velocities)
            worst = max(worst, crank.grip_error_m())
        assert worst < 1e-3
        assert plant.positions[0] > 2.0 * math.pi * 0.5
        assert crank.angle == pytest.approx(start_angle + plant.positions[0], abs=1e-4)
        assert crank.velocity == pytest.approx(plant.velocities[0], abs=1e-3)


def test_bearing_damping_is_applied_as_a_reported_torque():
    """Each step the crank's bearing gets −b·φ̇ (b = 0.05 from the URDF), reported exactly."""
    pose = np.array([0.0, -0.7, 2.2, 0.07])
    with Plant(SI_URDF, pose) as plant:
        crank = Crank(plant, 0.175, initial_angle_rad=0.3)
        assert crank.damping_nm_s_per_rad == 0.05
        torque = np.array([2.0, 0.0, 0.0, 0.0])
        for _ in range(100):
            velocity = crank.velocity
            plant.step_once(plant.gravity_torque() + torque)
            assert crank.bearing_torque_nm == -0.05 * velocity
        assert crank.velocity != 0.0


def test_fixed_grip_holds_the_hand_pose_on_the_six_dof_arm():
    """A fixed grip keeps hand and handle together at rest; a far centre_world is refused."""
    pose = np.array([0.3, 0.4, 0.5, -0.8, 0.2, 0.3])
    with Plant(ARM6_URDF, pose) as plant:
        crank = Crank(plant, 0.175, initial_angle_rad=0.5, grip='fixed')
        for _ in range(500):
            plant.step_once(plant.gravity_torque() - 50.0 * (plant.positions - pose)
                            - 2.0 * plant.velocities)
        assert crank.grip_error_m() < 1e-6
        assert np.max(np.abs(plant.positions - pose)) < 1e-6
        assert crank.angle == pytest.approx(0.5, abs=1e-6)
    with Plant(ARM6_URDF, pose) as plant:
        hand = plant.point_world('hand')
        with pytest.raises(ConfigError) as error:
            Crank(plant, 0.175, centre_world=hand + np.array([0.3, 0.0, 0.0]))
        assert error.value.field == 'crank.centre_world'
        crank = Crank(plant, 0.175, centre_world=hand + np.array([0.0, -0.175, 0.0]))
        assert crank.angle == pytest.approx(math.pi / 2, abs=1e-9)
        assert crank.grip_error_m() < 1e-6
        with pytest.raises(ConfigError) as error:
            Crank(plant, grip='glue')
        assert error.value.field == 'crank.grip'
