"""Tests of the validation vocabulary (takegaki_control.validation)."""

import array
import math

import numpy as np
import pytest

from takegaki_control.errors import ConfigError, ConfigTypeError
from takegaki_control.validation import (boolean, channel_array, choice, finite_float, integer,
                                         keys, mapping, positive, real, real_list, string,
                                         whole_nanoseconds, wrap_angle, yaml_file, yaml_text)


@pytest.mark.parametrize('value, kwargs, error', [
    (True, {}, ConfigTypeError),
    ('1', {}, ConfigTypeError),
    (math.nan, {}, ConfigError),
    (math.inf, {}, ConfigError),
    (-1.0, {'minimum': 0.0}, ConfigError),
    (0.0, {'minimum': 0.0, 'strict': True}, ConfigError),
    (2.0, {'maximum': 1.0}, ConfigError),
    (1.0, {'maximum': 1.0, 'strict': True}, ConfigError),
])
def test_real_rejects_by_field(value, kwargs, error):
    """real() rejects bools, non-numbers, non-finite and out-of-bound values, naming the field."""
    with pytest.raises(error) as caught:
        real('a.b', value, **kwargs)
    assert caught.value.field == 'a.b'


def test_real_accepts_bounds_and_returns_float():
    """real() returns a float; inclusive bounds admit the bound, strict ones exclude only it."""
    assert real('x', 3) == 3.0 and isinstance(real('x', 3), float)
    assert real('x', 0.0, minimum=0.0) == 0.0
    assert real('x', 1e-9, minimum=0.0, strict=True) == 1e-9
    assert finite_float('x', 1.0, 0.0, 1.0) == 1.0
    assert positive('x', 2.0) == 2.0
    with pytest.raises(ConfigError):
        positive('x', 0.0)
    with pytest.raises(ConfigError):
        positive('x', 3.0, maximum=2.0)


def test_integer_boolean_string_choice():
    """integer/boolean/string/choice accept their type and reject others by field."""
    assert integer('n', 3, minimum=0) == 3
    for bad in (True, 1.5, '2'):
        with pytest.raises(ConfigTypeError):
            integer('n', bad)
    with pytest.raises(ConfigError):
        integer('n', -1, minimum=0)
    with pytest.raises(ConfigError):
        integer('n', 5, maximum=4)
    assert boolean('b', False) is False
    with pytest.raises(ConfigTypeError, match='true or false'):
        boolean('b', 1)
    assert string('s', '') == ''
    with pytest.raises(ConfigTypeError):
        string('s', '', non_empty=True)
    with pytest.raises(ConfigTypeError):
        string('s', 3)
    assert choice('c', 'a', ('a', 'b')) == 'a'
    with pytest.raises(ConfigError):
        choice('c', 'z', ('a', 'b'))


def test_mapping_and_keys_name_the_unknown_key():
    """mapping() copies a dict, rejects non-mappings and names the first unknown key."""
    assert mapping('m', None) == {}
    with pytest.raises(ConfigTypeError):
        mapping('m', None, required=True)
    with pytest.raises(ConfigTypeError):
        mapping('m', [1])
    source = {'a': 1}
    copy = mapping('m', source, ('a',))
    assert copy == source and copy is not source
    with pytest.raises(ConfigError) as caught:
        mapping('m', {'a': 1, 'zz': 2}, ('a',))
    assert caught.value.field == 'm.zz' and "['a']" in caught.value.reason
    with pytest.raises(ConfigError) as caught:
        keys('m', {'q': 1}, ('a',))
    assert caught.value.field == 'm.q'


def test_channel_array_and_real_list():
    """channel_array broadcasts a scalar, checks length and entries; real_list names entries."""
    np.testing.assert_array_equal(channel_array('k', 2.0, 3), [2.0, 2.0, 2.0])
    np.testing.assert_array_equal(channel_array('k', 2.0), [2.0])
    np.testing.assert_array_equal(channel_array('k', [1, 2]), [1.0, 2.0])
    with pytest.raises(ConfigError):
        channel_array('k', [1.0, 2.0], 3)
    with pytest.raises(ConfigError):
        channel_array('k', [])
    with pytest.raises(ConfigError) as caught:
        channel_array('k', [1.0, 0.0], minimum=0.0, strict=True)
    assert caught.value.field == 'k[1]'
    assert real_list('r', (1, 2.5)) == [1.0, 2.5]
    with pytest.raises(ConfigError) as caught:
        real_list('r', [1.0, math.nan])
    assert caught.value.field == 'r[1]'
    with pytest.raises(ConfigTypeError):
        real_list('r', 'abc')


def test_wrap_angle_is_periodic_and_in_range():
    """wrap_angle maps angles into [-pi, pi) keeping them equal modulo 2 pi, arrays too."""
    angles = np.linspace(-20.0, 20.0, 401)
    wrapped = wrap_angle(angles)
    assert np.all(wrapped >= -math.pi) and np.all(wrapped < math.pi)
    np.testing.assert_allclose(np.cos(wrapped), np.cos(angles), atol=1e-12)
    np.testing.assert_allclose(np.sin(wrapped), np.sin(angles), atol=1e-12)
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(0.5) == pytest.approx(0.5)


def test_real_bounds_after_minimum_are_keywords():
    """The bounds maximum and strict are keyword-only: a positional 4th argument is a TypeError."""
    with pytest.raises(TypeError):
        real('x', 1.0, 0.0, True)


def test_yaml_documents_and_nanoseconds(tmp_path):
    """yaml_text/yaml_file parse or name the field; whole_nanoseconds rejects fractions."""
    assert yaml_text('t', '') is None and yaml_text('t', 'a: 1') == {'a': 1}
    with pytest.raises(ConfigTypeError):
        yaml_text('t', 3)
    with pytest.raises(ConfigError) as caught:
        yaml_text('t', 'a: [1')
    assert caught.value.field == 't'
    path = tmp_path / 'x.yaml'
    path.write_text('b: 2\n', encoding='utf-8')
    assert yaml_file('doc', str(path)) == {'b': 2}
    with pytest.raises(ConfigError) as caught:
        yaml_file('doc', str(tmp_path / 'missing.yaml'))
    assert caught.value.field == 'doc' and 'cannot read' in caught.value.reason
    assert whole_nanoseconds('p', 0.002) == 2_000_000
    with pytest.raises(ConfigError):
        whole_nanoseconds('p', 1e-10)


def test_bridge_and_device_cases_the_vocabulary_covers():
    """Array parameters as ROS hands them (array.array), entry types and lengths, by field."""
    assert real_list('q', array.array('d', [1.0, 2.0])) == [1.0, 2.0]
    assert real_list('q', []) == []
    with pytest.raises(ConfigTypeError) as caught:
        real_list('q', [0.0, 'x'])
    assert caught.value.field == 'q[1]'
    with pytest.raises(ConfigTypeError):
        real_list('q', 2.0)
    with pytest.raises(ConfigError) as caught:
        channel_array('g', [1.0, 2.0, 3.0], 2)
    assert caught.value.field == 'g'
    with pytest.raises(ConfigError) as caught:
        channel_array('g', [1.0, -2.0], 2, 0.0)
    assert caught.value.field == 'g[1]'
    with pytest.raises(ConfigError) as caught:
        keys('devices', {'a': 1, 'x': 2}, ('a',))
    assert caught.value.field == 'devices.x' and caught.value.value == 2
    with pytest.raises(ConfigError) as caught:
        keys('', {'x': 2}, ('a',))
    assert caught.value.field == 'x'
    assert yaml_text('y', '  ') is None
