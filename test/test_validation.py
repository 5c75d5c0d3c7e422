"""Tests of takegaki_control.validation: every error names the field it is about."""

import array
import math

import numpy as np
import pytest
from takegaki_control import validation
from takegaki_control.errors import ConfigError, ConfigTypeError


# -- from i9-bridge

@pytest.mark.parametrize('call, field, error', [
    (lambda: validation.check_mapping('devices', [1]), 'devices', ConfigTypeError),
    (lambda: validation.check_keys('devices', {'x': 1}, ('a',)), 'devices.x', ConfigError),
    (lambda: validation.as_real('p', True), 'p', ConfigTypeError),
    (lambda: validation.as_real('p', math.nan), 'p', ConfigError),
    (lambda: validation.as_real('p', 0.0, 0.0, strict=True), 'p', ConfigError),
    (lambda: validation.as_real('p', -1.0, 0.0), 'p', ConfigError),
    (lambda: validation.as_int('n', 1.0), 'n', ConfigTypeError),
    (lambda: validation.as_int('n', 0, 1), 'n', ConfigError),
    (lambda: validation.as_bool('b', 1), 'b', ConfigTypeError),
    (lambda: validation.as_string('s', 1), 's', ConfigTypeError),
    (lambda: validation.as_choice('c', 'x', ('a', 'b')), 'c', ConfigError),
    (lambda: validation.as_choice('c', 1, ('a', 'b')), 'c', ConfigTypeError),
    (lambda: validation.as_real_list('q', 'abc'), 'q', ConfigTypeError),
    (lambda: validation.as_real_list('q', [0.0, 'x']), 'q[1]', ConfigTypeError),
    (lambda: validation.as_yaml('y', '{a: [1'), 'y', ConfigError),
    (lambda: validation.as_whole_nanoseconds('t', 1.5e-10), 't', ConfigError),
    (lambda: validation.as_channel_array('g', [], 2), 'g', ConfigError),
    (lambda: validation.as_channel_array('g', [1.0, 2.0, 3.0], 2), 'g', ConfigError),
    (lambda: validation.as_channel_array('g', [1.0, -2.0], 2, 0.0), 'g[1]', ConfigError),
])
def test_bridge_and_device_validators_name_the_field(call, field, error):
    """Each bridge and device validator raises the documented error naming the field."""
    with pytest.raises(error) as caught:
        call()
    assert caught.value.field == field


def test_bridge_and_device_validators_return_normalised_values():
    """Valid values come back normalised: floats, lists of floats, None for empty, ns."""
    assert validation.as_real('p', 2) == 2.0 and isinstance(validation.as_real('p', 2), float)
    assert validation.as_int('n', 3, 1) == 3
    assert validation.as_choice('c', 'b', ('a', 'b')) == 'b'
    assert validation.as_real_list('q', array.array('d', [1.0, 2.0])) == [1.0, 2.0]
    assert validation.as_real_list('q', []) is None
    assert validation.as_yaml('y', '  ') is None
    assert validation.as_yaml('y', '{a: 1}') == {'a': 1}
    assert validation.as_whole_nanoseconds('t', 0.001) == 1_000_000
    assert np.array_equal(validation.as_channel_array('g', 0.5, 3), [0.5, 0.5, 0.5])
    assert np.array_equal(validation.as_channel_array('g', 0.5), [0.5])
