"""Tests of sim_bridge.devices.potentiometer: quantisation grid, seeded noise, offset."""

import math

import numpy as np
import pytest

from sim_bridge.devices.device_config import DeviceConfig
from sim_bridge.devices.potentiometer import Potentiometer
from takegaki_control.errors import ConfigError, ConfigTypeError, InputError

RESOLUTION = math.pi / 2048


def test_readings_lie_on_the_resolution_grid_within_half_a_step():
    """Without noise every reading is k·π/2048 and within half a step of the true angle."""
    sensor = Potentiometer()
    rng = np.random.default_rng(0)
    for _ in range(200):
        angles = rng.uniform(-7.0, 7.0, size=6)
        readings = sensor.read(angles)
        steps = readings / RESOLUTION
        assert np.all(np.abs(steps - np.round(steps)) < 1e-9)
        assert np.all(np.abs(readings - angles) <= RESOLUTION / 2 * (1 + 1e-12))
    near_zero = np.array([0.4, 0.6, -0.6]) * RESOLUTION
    assert Potentiometer().read(near_zero).tolist() == [0.0, RESOLUTION, -RESOLUTION]


def test_noise_is_seeded_and_deterministic():
    """The same seed gives bit-identical readings; another seed differs; the spread is σ."""
    first = Potentiometer(noise_std_rad=1e-3, seed=7)
    second = Potentiometer(noise_std_rad=1e-3, seed=7)
    other = Potentiometer(noise_std_rad=1e-3, seed=8)
    angles = np.linspace(-1.0, 1.0, 4)
    a = np.array([first.read(angles) for _ in range(5000)])
    b = np.array([second.read(angles) for _ in range(5000)])
    c = np.array([other.read(angles) for _ in range(5000)])
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    steps = a / RESOLUTION
    assert np.all(np.abs(steps - np.round(steps)) < 1e-9)
    spread = np.std(a - angles, axis=0)
    assert np.all(np.abs(spread - math.hypot(1e-3, RESOLUTION / math.sqrt(12))) < 1e-4)


def test_crank_potentiometer_does_not_draw_the_joints_noise_by_default():
    """DeviceConfig: with default seeds the crank sensor's noise is not joint 1's noise."""
    config = DeviceConfig.from_dict({'potentiometer': {'noise_std_rad': 1e-3},
                                     'crank_potentiometer': {'noise_std_rad': 1e-3}},
                                    joint_count=1)
    joints, crank = config.build('potentiometer', 1), config.build('crank_potentiometer', 1)
    joint_noise = [joints.read([0.0])[0] for _ in range(200)]
    crank_noise = [crank.read([0.0])[0] for _ in range(200)]
    assert joint_noise != crank_noise


def test_zero_resolution_is_unquantised_and_offset_is_added():
    """Resolution 0 returns the true angle plus offset exactly; channels may differ."""
    sensor = Potentiometer(resolution_rad=[0.0, 0.1], offset_rad=[0.01, -0.02])
    assert sensor.read([0.123456, 0.123456]).tolist() == [0.123456 + 0.01, 0.1]
    exact = Potentiometer(resolution_rad=0.0)
    assert exact.read([1.0 / 3.0]).tolist() == [1.0 / 3.0]


def test_invalid_parameters_and_inputs_are_rejected():
    """Bad parameters name their field; a wrong-length or non-finite angle is an InputError."""
    with pytest.raises(ConfigError) as error:
        Potentiometer.from_config({'resolution_rad': -1.0}, field='devices.potentiometer')
    assert error.value.field == 'devices.potentiometer.resolution_rad'
    with pytest.raises(ConfigError) as error:
        Potentiometer.from_config({'noise_std_rad': math.nan})
    assert error.value.field == 'potentiometer.noise_std_rad'
    with pytest.raises(ConfigTypeError) as error:
        Potentiometer.from_config({'seed': 1.5})
    assert error.value.field == 'potentiometer.seed'
    with pytest.raises(ConfigError) as error:
        Potentiometer.from_config({'bits': 12})
    assert error.value.field == 'potentiometer.bits'
    sensor = Potentiometer(channel_count=2)
    with pytest.raises(InputError):
        sensor.read([0.0, math.inf])
    with pytest.raises(InputError):
        sensor.read([0.0])
