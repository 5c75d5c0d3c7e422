"""Tests of sim_bridge.bridge_config: the bridge's parameter table and its validation, no ROS."""

import dataclasses

import pytest
from sim_bridge.bridge_config import BridgeConfig, PARAMETER_NAMES, PARAMETERS
from takegaki_control.errors import ConfigError, ConfigTypeError
from takegaki_control.ros.servo_parameters import ParameterSpec

#: The Python type of a default of each parameter type.
DEFAULT_TYPES = {'bool': bool, 'integer': int, 'double': float, 'string': str,
                 'integer_array': list, 'double_array': list}


@pytest.mark.parametrize('values, field', [
    ({'period_s': 0.0}, 'period_s'),
    ({'period_s': 1e-10}, 'period_s'),
    ({'lockstep': 1}, 'lockstep'),
    ({'missing_command_policy': 'pray'}, 'missing_command_policy'),
    ({'urdf_path': 'no_such.urdf'}, 'urdf_path'),
    ({'devices': '{a: [1, 2'}, 'devices'),
    ({'crank_centre_world': [0.0, 1.0]}, 'crank_centre_world'),
    ({'initial_positions': [0.0, 'x']}, 'initial_positions[1]'),
    ({'diagnostics_period_s': 3600.0}, 'diagnostics_period_s'),
    ({'crank_options': '{radius: 1.0}'}, 'crank_options.radius'),
    ({'no_such_parameter': 1}, 'no_such_parameter'),
])
def test_config_names_the_bad_parameter(values, field):
    """An invalid parameter raises an error whose field is the parameter's name."""
    with pytest.raises((ConfigError, ConfigTypeError)) as caught:
        BridgeConfig.from_parameters(values)
    assert caught.value.field == field


def test_parameter_table_is_the_servo_kind_and_read_only():
    """Each bridge parameter is a ParameterSpec, read-only, its default of its declared type."""
    assert len(set(PARAMETER_NAMES)) == len(PARAMETERS) == len(PARAMETER_NAMES)
    for spec in PARAMETERS:
        assert isinstance(spec, ParameterSpec)
        assert spec.read_only and spec.apply == 'startup', spec.name
        assert type(spec.default) is DEFAULT_TYPES[spec.value_type], spec.name
        assert spec.description, spec.name


def test_defaults_validate_to_every_field():
    """The table's defaults give a valid config, and every parameter lands in a field."""
    config = BridgeConfig.from_parameters({})
    fields = {field.name for field in dataclasses.fields(BridgeConfig)}
    assert set(PARAMETER_NAMES) <= fields
    assert config.period_ns == 1_000_000 and config.duration_ns == 0
    assert config.devices is None and config.initial_positions is None
