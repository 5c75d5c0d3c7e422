"""Tests of sim_bridge.emulated_arm and sim_bridge.devices.device_config."""

import math
import os

import numpy as np
import pytest

from sim_bridge.crank import Crank
from sim_bridge.devices.device_config import DeviceConfig
from sim_bridge.emulated_arm import EmulatedArm
from sim_bridge.events import Disturbance, EventSchedule, Payload
from sim_bridge.plant import Plant
from takegaki_control.errors import ConfigError, ConfigTypeError, InputError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SI_URDF = os.path.join(ROOT, 'config', 'urdf', 'si_4dof.urdf')
ARM6_URDF = os.path.join(ROOT, 'config', 'urdf', 'arm_6dof.urdf')

SI_POSE = np.array([0.0, -0.7, 2.2, 0.07])
EVERY_DEVICE = {
    'amplifier': {'torque_constant_nm_per_a': 0.5, 'current_limit_a': [80.0, 80.0, 40.0, 20.0],
                  'time_constant_s': 0.002},
    'friction': {'coulomb_nm': 0.3, 'viscous_nm_s_per_rad': 0.05},
    'backlash': {'gap_rad': 0.005},
    'potentiometer': {'noise_std_rad': 1e-3, 'seed': 3},
    'crank_potentiometer': {'noise_std_rad': 1e-3, 'seed': 4},
}


def _run(period_s=0.0098, periods=150):
    """Run S.I with every device, events and a crank under a PD on the readings."""
    events = EventSchedule([Payload.thesis_fig_6_13(),
                            Disturbance(0.5, 0.2, 'link3', (5.0, 0.0, 0.0))])
    with Plant(SI_URDF, SI_POSE) as plant:
        crank = Crank(plant, 0.175, initial_angle_rad=0.4)
        arm = EmulatedArm(plant, DeviceConfig.from_dict(EVERY_DEVICE), events, crank)
        readings, previous = [], None
        for k in range(periods):
            reading = arm.read_sensors()
            q = reading.joint_positions
            velocity = np.zeros(4) if previous is None else (q - previous) / period_s
            previous = q
            target = SI_POSE + np.array([0.3, 0.2, -0.2, 0.1]) * min(1.0, k / 50)
            arm.apply(plant.gravity_torque(q) - 150.0 * (q - target) - 10.0 * velocity,
                      period_s)
            readings.append(np.concatenate([q, [reading.crank_angle]]))
        return (plant.positions, plant.velocities, crank.angle, np.array(readings),
                arm.last_applied)


def test_two_runs_with_the_same_inputs_are_bit_identical():
    """Every device, a payload, a disturbance and the crank on: two runs match bit for bit."""
    first, second = _run(), _run()
    for a, b in zip(first[:4], second[:4]):
        assert np.array_equal(a, b)
    assert np.array_equal(first[4].joint_torque_nm, second[4].joint_torque_nm)
    assert np.all(np.isfinite(first[0]))
    assert first[4].substeps == 10 and first[4].substep_s == 0.0098 / 10


def test_ideal_devices_equal_stepping_the_plant_directly():
    """With every device off, apply(τ, P) is exactly P/dt plant steps of τ."""
    torque = np.array([0.5, -1.0, 2.0, 0.3, -0.2, 0.1])
    with Plant(ARM6_URDF) as direct, Plant(ARM6_URDF) as emulated:
        arm = EmulatedArm(emulated)
        for _ in range(5):
            record = arm.apply(torque, 0.005)
            for _ in range(5):
                direct.step_once(torque)
        assert np.array_equal(direct.positions, emulated.positions)
        assert np.array_equal(direct.velocities, emulated.velocities)
        assert np.array_equal(arm.read_sensors().joint_positions, emulated.positions)
        assert record.joint_torque_nm == pytest.approx(torque, rel=1e-15)
        assert not record.saturated.any()
        assert arm.time_s == direct.time_s


def test_the_ideal_one_substep_shortcut_equals_the_general_substep_loop():
    """An ideal arm's one-substep apply (the bridge at 1 kHz) equals the general loop bit for bit.

    Same plant trajectory and the same AppliedEffort (commanded, motor,
    joint and friction torques, saturation) as the loop every device takes.
    """
    torques = [np.array([0.5, -1.0, 2.0, 0.3]) * k for k in (1.0, -0.5, 2.0, 0.25)]
    with Plant(SI_URDF, SI_POSE) as fast_plant, Plant(SI_URDF, SI_POSE) as loop_plant:
        fast, loop = EmulatedArm(fast_plant), EmulatedArm(loop_plant)
        loop._ideal = False  # the general path, as with any device on
        for torque in torques:
            records = fast.apply(torque, 0.001), loop.apply(torque, 0.001)
            for name in ('commanded_torque_nm', 'motor_torque_nm', 'joint_torque_nm',
                         'friction_torque_nm', 'saturated'):
                first, second = (getattr(record, name) for record in records)
                assert first.dtype == second.dtype and np.array_equal(first, second), name
            assert (records[0].substeps, records[0].substep_s) == (1, 0.001)
            assert np.array_equal(fast_plant.positions, loop_plant.positions)
            assert np.array_equal(fast_plant.velocities, loop_plant.velocities)
        assert fast.time_s == loop.time_s


def test_saturation_and_applied_torque_are_reported():
    """A command beyond K_t·i_max is flagged per joint and the mean applied torque is limited."""
    with Plant(SI_URDF, SI_POSE) as plant:
        arm = EmulatedArm(plant, {'amplifier': {'torque_constant_nm_per_a': 1.0,
                                                'current_limit_a': 5.0}})
        record = arm.apply([10.0, -2.0, -7.0, 0.0], 0.01)
        assert record.saturated.tolist() == [True, False, True, False]
        assert record.motor_torque_nm.tolist() == [5.0, -2.0, -5.0, 0.0]
        assert record.commanded_torque_nm.tolist() == [10.0, -2.0, -7.0, 0.0]
        assert arm.last_applied is record


def test_bad_commands_are_rejected_before_any_step():
    """A non-finite, wrong-length command or a bad duration raises InputError; time stays."""
    with Plant(SI_URDF) as plant:
        arm = EmulatedArm(plant)
        for command, duration in (([0.0, math.nan, 0.0, 0.0], 0.001), ([0.0] * 3, 0.001),
                                  (['a'] * 4, 0.001), ([0.0] * 4, 0.0), ([0.0] * 4, math.inf)):
            with pytest.raises(InputError):
                arm.apply(command, duration)
        assert arm.time_s == 0.0


def test_device_config_errors_name_the_field():
    """DeviceConfig.from_dict rejects unknown keys, bad types, values and lengths by field."""
    cases = [
        ({'amplifier': {'current_limit_a': -1.0}}, 'devices.amplifier.current_limit_a'),
        ({'amplifier': {'current_limit': 1.0}}, 'devices.amplifier.current_limit'),
        ({'amplfier': {}}, 'devices.amplfier'),
        ({'friction': {'coulomb_nm': math.inf}}, 'devices.friction.coulomb_nm'),
        ({'backlash': {'gap_rad': [0.01] * 3}}, 'devices.backlash.gap_rad'),
        ({'potentiometer': {'resolution_rad': -0.1}}, 'devices.potentiometer.resolution_rad'),
        ({'crank_potentiometer': {'offset_rad': [0.0, 0.1]}},
         'devices.crank_potentiometer.offset_rad'),
    ]
    for config, field in cases:
        with pytest.raises(ConfigError) as error:
            DeviceConfig.from_dict(config, joint_count=4)
        assert error.value.field == field
    with pytest.raises(ConfigError) as error:
        DeviceConfig.from_dict({'friction': {'coulomb_nm': [0.1, 0.2],
                                             'viscous_nm_s_per_rad': [0.1, 0.2, 0.3]}})
    assert error.value.field == 'devices.friction.viscous_nm_s_per_rad'
    for config, field in (({'friction': {'coulomb_nm': '0.3'}}, 'devices.friction.coulomb_nm'),
                          ({'backlash': 0.01}, 'devices.backlash'),
                          ({'amplifier': {'enabled': 'yes'}}, 'devices.amplifier.enabled')):
        with pytest.raises(ConfigTypeError) as error:
            DeviceConfig.from_dict(config)
        assert error.value.field == field
    unsized = DeviceConfig.from_dict({'backlash': {'gap_rad': [0.01] * 3}})
    with Plant(SI_URDF) as plant:
        with pytest.raises(ConfigError) as error:
            EmulatedArm(plant, unsized)
        assert error.value.field == 'devices.backlash.gap_rad'


def test_device_config_defaults_and_switches():
    """ideal() is all off; a section with enabled: false is off; others are normalised."""
    ideal = DeviceConfig.ideal()
    assert not any(ideal.enabled(name) for name in EVERY_DEVICE)
    assert DeviceConfig.from_dict(None) == ideal
    config = DeviceConfig.from_dict({'amplifier': {'enabled': False, 'time_constant_s': 0.1},
                                     'potentiometer': {}})
    assert not config.enabled('amplifier')
    assert config.potentiometer['resolution_rad'] == math.pi / 2048
    full = DeviceConfig.from_dict(EVERY_DEVICE, joint_count=4)
    assert DeviceConfig.from_dict(full.to_dict()) == full
    assert full.amplifier['current_limit_a'] == [80.0, 80.0, 40.0, 20.0]


def test_crank_reading_is_quantised_and_offset():
    """The crank potentiometer reads the crank angle on its own grid, with its own offset."""
    with Plant(SI_URDF, SI_POSE) as plant:
        crank = Crank(plant, 0.175, initial_angle_rad=0.4)
        arm = EmulatedArm(plant, {'crank_potentiometer': {'resolution_rad': 0.01,
                                                          'offset_rad': 0.1}}, crank=crank)
        reading = arm.read_sensors()
        assert reading.crank_angle == pytest.approx(0.5, abs=1e-12)
        assert reading.joint_positions.tolist() == SI_POSE.tolist()
    with Plant(SI_URDF, SI_POSE) as plant:
        assert EmulatedArm(plant).read_sensors().crank_angle is None
