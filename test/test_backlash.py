"""Tests of sim_bridge.devices.backlash: the hybrid dead-zone transmission."""

import math
import os

import numpy as np
import pytest

from sim_bridge.devices.backlash import Backlash
from sim_bridge.emulated_arm import EmulatedArm
from sim_bridge.plant import Plant
from takegaki_control.errors import ConfigError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SI_URDF = os.path.join(ROOT, 'config', 'urdf', 'si_4dof.urdf')


def test_zero_gap_transmits_the_motor_torque_unchanged():
    """Without play the transmitted torque is the motor torque, bit for bit, at every substep."""
    backlash = Backlash(0.0)
    assert not backlash.active
    out = np.zeros(2)
    zeros = np.zeros(2)
    for torque in ([1.0, -2.0], [-3.0, 0.0], [0.0, 5.5]):
        backlash.transmit(np.array(torque), zeros, zeros, 1e-3, out)
        backlash.settle(zeros, zeros, 1e-3)
        assert out.tolist() == torque


def test_a_torque_reversal_drops_the_torque_while_the_gap_is_crossed():
    """Reversing the torque transmits nothing for ≈ √(2·gap·J_m/|τ|), then knocks and re-engages.

    The link is held at rest (its state is fed in), gap 0.01 rad,
    J_m = 1e-4 kg·m², |τ| = 1 N·m: the motor needs 1.41 ms to cross (under
    semi-implicit Euler with 0.1 ms substeps: contact in the 14th substep).
    The contact substep hands over the motor's momentum, i.e. the whole
    torque impulse dropped while crossing; after it the full torque flows.
    """
    dt = 1e-4
    backlash = Backlash(0.01, 1e-4, channel_count=1)
    link = np.zeros(1)
    out = np.zeros(1)
    backlash.transmit(np.array([1.0]), link, link, dt, out)
    backlash.settle(link, link, dt)
    assert out[0] == 1.0 and backlash.engaged_side.tolist() == [1]
    substeps = 0
    while True:
        backlash.transmit(np.array([-1.0]), link, link, dt, out)
        backlash.settle(link, link, dt)
        substeps += 1
        if backlash.engaged_side[0] != 0:
            break
        assert out[0] == 0.0
    assert substeps == 14
    assert substeps * dt == pytest.approx(math.sqrt(2 * 0.01 * 1e-4 / 1.0), abs=dt)
    assert backlash.engaged_side.tolist() == [-1]
    assert out[0] * dt == pytest.approx(-1.0 * substeps * dt, rel=1e-12)
    backlash.transmit(np.array([-1.0]), link, link, dt, out)
    assert out[0] == -1.0


def test_a_light_motor_crosses_within_one_substep_without_losing_torque():
    """With dt²·|τ|/J_m ≥ gap a reversal is resolved within one substep: no torque is dropped."""
    backlash = Backlash(0.01, 1e-4, channel_count=1)
    link = np.zeros(1)
    out = np.zeros(1)
    backlash.transmit(np.array([20.0]), link, link, 1e-3, out)
    backlash.settle(link, link, 1e-3)
    backlash.transmit(np.array([-20.0]), link, link, 1e-3, out)
    assert out[0] == pytest.approx(-20.0, rel=1e-12)
    assert backlash.engaged_side.tolist() == [-1]


def test_backlash_in_a_stiff_pd_loop_is_stable_at_1_khz():
    """A stiff PD hold and step of S.I through 0.01 rad of play stays stable at 1 kHz.

    Gains that are near the explicit-stability edge of the lightest joint
    (K_d·dt/R ≈ 0.7) are used on purpose. After 1 s of holding, the loaded
    joints 2–4 sit on one flank; then a step of the target is followed to
    within the play's order. Nothing diverges.
    """
    pose = np.array([0.0, -0.3, 1.5, 0.37])
    step = np.array([0.2, 0.3, -0.3, 0.5])
    with Plant(SI_URDF, pose) as plant:
        arm = EmulatedArm(plant, {'backlash': {'gap_rad': 0.01}})
        target = pose
        for k in range(3000):
            if k == 1000:
                assert np.all(arm.backlash.engaged_side[1:] != 0)
                assert np.max(np.abs(plant.positions - pose)) < 0.01
                target = pose + step
            q = plant.positions
            torque = plant.gravity_torque(q) - 200.0 * (q - target) - 20.0 * plant.velocities
            arm.apply(torque, 0.001)
            assert np.max(np.abs(plant.velocities)) < 20.0
        assert np.max(np.abs(plant.positions - target)) < 0.02
        assert np.max(np.abs(plant.velocities)) < 0.05


def test_invalid_parameters_name_their_field():
    """A negative gap, a zero motor inertia or an unknown key is rejected by field."""
    with pytest.raises(ConfigError) as error:
        Backlash.from_config({'gap_rad': -0.01}, field='devices.backlash')
    assert error.value.field == 'devices.backlash.gap_rad'
    with pytest.raises(ConfigError) as error:
        Backlash.from_config({'motor_inertia_kgm2': 0.0})
    assert error.value.field == 'backlash.motor_inertia_kgm2'
    with pytest.raises(ConfigError) as error:
        Backlash.from_config({'gap': 0.01})
    assert error.value.field == 'backlash.gap'
    with pytest.raises(ConfigError) as error:
        Backlash.from_config({'gap_rad': [0.01, 0.02]}, channel_count=4)
    assert error.value.field == 'backlash.gap_rad'
