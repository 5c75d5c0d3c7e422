"""Tests of sim_bridge.devices.dc_amplifier: current loop lag and current saturation."""

import math

import numpy as np
import pytest

from sim_bridge.devices.dc_amplifier import DcAmplifier
from takegaki_control.errors import ConfigError, ConfigTypeError, InputError


def test_step_response_has_the_configured_time_constant():
    """The current after a step is i_c (1 − e^(−t/T)) exactly: 63.2 % of i_c at t = T."""
    amplifier = DcAmplifier(torque_constant_nm_per_a=0.5, current_limit_a=10.0,
                            time_constant_s=0.005, channel_count=2)
    command = np.array([1.0, -2.0])
    current_command = command / 0.5
    amplifier.set_command(command)
    out = np.zeros(2)
    for k in range(1, 21):
        amplifier.advance(0.001, out)
        expected = current_command * (1.0 - math.exp(-k * 0.001 / 0.005))
        assert np.allclose(amplifier.current_a, expected, rtol=1e-12, atol=0.0)
        if k == 5:
            assert np.allclose(amplifier.current_a / current_command, 1.0 - math.exp(-1.0),
                               rtol=1e-12)
    assert not amplifier.saturated.any()


def test_torque_impulse_is_exact_for_any_substep():
    """Σ τ·dt over a period equals K_t·i_c·(t − T(1 − e^(−t/T))), whatever the substep."""
    t_end, tau_s = 0.01, 0.004
    expected = 0.5 * 4.0 * (t_end - tau_s * (1.0 - math.exp(-t_end / tau_s)))
    for dt in (0.001, 0.00025, 0.01):
        amplifier = DcAmplifier(0.5, None, tau_s, channel_count=1)
        amplifier.set_command([2.0])
        out = np.zeros(1)
        impulse = 0.0
        for _ in range(int(round(t_end / dt))):
            impulse += amplifier.advance(dt, out)[0] * dt
        assert impulse == pytest.approx(expected, rel=1e-12)


def test_current_saturates_at_the_limit_and_is_flagged():
    """A command beyond K_t·i_max settles at ±i_max, flagged on that joint only."""
    amplifier = DcAmplifier([1.0, 2.0, 0.5], [3.0, 3.0, 3.0], 0.002)
    flags = amplifier.set_command([5.0, -5.0, -1.0]).copy()
    assert flags.tolist() == [True, False, False]
    out = np.zeros(3)
    for _ in range(100):
        amplifier.advance(0.001, out)
        assert np.all(np.abs(amplifier.current_a) <= 3.0)
    assert amplifier.current_a == pytest.approx([3.0, -2.5, -2.0], rel=1e-12)
    assert out == pytest.approx([3.0, -5.0, -1.0], rel=1e-12)
    assert amplifier.torque_limit_nm.tolist() == [3.0, 6.0, 1.5]
    flags = amplifier.set_command([-9.0, 0.0, 2.0])
    assert flags.tolist() == [True, False, True]


def test_zero_time_constant_passes_the_command_through():
    """With T = 0 and no limit the applied torque is the command, bit for bit."""
    amplifier = DcAmplifier(0.7, None, 0.0)
    applied = amplifier.step([1.25, -3.5, 0.0], 0.001)
    assert applied.tolist() == [1.25, -3.5, 0.0]


def test_invalid_parameters_name_their_field():
    """Zero or negative constants, non-finite values, wrong types and unknown keys are rejected."""
    with pytest.raises(ConfigError) as error:
        DcAmplifier.from_config({'torque_constant_nm_per_a': 0.0})
    assert error.value.field == 'amplifier.torque_constant_nm_per_a'
    with pytest.raises(ConfigError) as error:
        DcAmplifier.from_config({'current_limit_a': -1.0}, field='devices.amplifier')
    assert error.value.field == 'devices.amplifier.current_limit_a'
    with pytest.raises(ConfigError) as error:
        DcAmplifier.from_config({'time_constant_s': math.inf})
    assert error.value.field == 'amplifier.time_constant_s'
    with pytest.raises(ConfigTypeError) as error:
        DcAmplifier.from_config({'time_constant_s': '2 ms'})
    assert error.value.field == 'amplifier.time_constant_s'
    with pytest.raises(ConfigError) as error:
        DcAmplifier.from_config({'gain': 1.0})
    assert error.value.field == 'amplifier.gain'
    with pytest.raises(ConfigError) as error:
        DcAmplifier.from_config({'current_limit_a': [1.0, 2.0, 3.0]}, channel_count=4)
    assert error.value.field == 'amplifier.current_limit_a'
    with pytest.raises(ConfigError) as error:
        DcAmplifier([1.0, 1.0], [2.0, 2.0, 2.0])
    assert error.value.field == 'amplifier.current_limit_a'


def test_bad_commands_raise_input_errors():
    """A non-finite or wrong-length torque command is rejected, not applied."""
    amplifier = DcAmplifier(1.0, 2.0, 0.0, channel_count=2)
    with pytest.raises(InputError):
        amplifier.set_command([1.0, math.nan])
    with pytest.raises(InputError):
        amplifier.set_command([1.0, 2.0, 3.0])
    assert amplifier.current_a.tolist() == [0.0, 0.0]


def test_configuration_round_trips():
    """to_config gives a mapping that from_config turns into the same amplifier."""
    amplifier = DcAmplifier([0.5, 0.6], 8.0, 0.002)
    copy = DcAmplifier.from_config(amplifier.to_config())
    assert copy.to_config() == amplifier.to_config()
    assert amplifier.to_config()['current_limit_a'] == 8.0
    assert DcAmplifier().to_config()['current_limit_a'] is None
