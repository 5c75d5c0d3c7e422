"""Tests of takegaki_control.ros.parameter_table: one parameter-table kind for every node."""

import pytest
from takegaki_control.errors import ConfigError, ConfigTypeError
from takegaki_control.ros.parameter_table import ParameterSpec, ParameterTable
from takegaki_control.ros.recorder_node import PARAMETERS as RECORDER
from takegaki_control.ros.servo_parameters import TABLE as SERVO

TABLE = ParameterTable((
    ParameterSpec('period_s', 'double', 0.5, 's', 'a period', minimum=0.0,
                  above_minimum=True, apply='startup'),
    ParameterSpec('depth', 'integer', 10, '', 'a depth', minimum=0),
    ParameterSpec('names', 'string_array', ['a'], '', 'names'),
    ParameterSpec('gains', 'double_array', [], '', 'gains', maximum=5.0),
    ParameterSpec('cpus', 'integer_array', [], '', 'cpus', minimum=0, apply='startup'),
), 'test node')


def test_values_are_checked_by_type_and_bounds_naming_the_parameter():
    """Wrong types, bounds and a period of 0 are refused with the parameter as field."""
    assert TABLE.check('period_s', 1) == 1.0
    for name, value, error in (('period_s', 0.0, ConfigError), ('period_s', 'x', ConfigTypeError),
                               ('depth', -1, ConfigError), ('depth', 1.5, ConfigTypeError),
                               ('names', ['a', 1], ConfigTypeError),
                               ('gains', [1.0, 6.0], ConfigError), ('other', 1, ConfigError),
                               ('cpus', [0, -1], ConfigError), ('cpus', [1.0], ConfigTypeError),
                               ('cpus', [True], ConfigTypeError), ('cpus', 1, ConfigTypeError)):
        with pytest.raises(error) as caught:
            TABLE.check(name, value)
        assert caught.value.field == name


def test_convert_retypes_what_ros_typed_otherwise_without_checking():
    """Integers for doubles and double arrays, numbers for strings; bounds are not checked."""
    assert TABLE.convert('period_s', 0) == 0.0 and isinstance(TABLE.convert('period_s', 0), float)
    assert TABLE.convert('gains', [7, 8]) == [7.0, 8.0]
    assert TABLE.convert('names', 'a') == 'a'
    assert SERVO.convert('integral_start', 1.6) == '1.6'
    assert TABLE.convert('cpus', 3) == [3] and TABLE.convert('cpus', [1.0]) == [1.0]
    assert TABLE.convert('cpus', ['']) == [''] and TABLE.convert('cpus', ()) == []
    assert TABLE.check('cpus', TABLE.convert('cpus', 3)) == [3]


def test_number_arrays_document_their_entry_bounds():
    """An integer array's bound is documented per entry, as a double array's."""
    from takegaki_control.ros.parameter_table import descriptor_fields
    assert descriptor_fields(TABLE.get('cpus'))['additional_constraints'] == 'entries >= 0'
    assert '| `cpus` | integer_array | `[]` |  | each [0, inf] | startup |' in TABLE.markdown()


def test_servo_and_recorder_declare_from_the_same_kind():
    """Both nodes' tables are ParameterTables; every recorder parameter is read-only."""
    assert isinstance(SERVO, ParameterTable) and isinstance(RECORDER, ParameterTable)
    assert all(spec.read_only for spec in RECORDER)
    assert RECORDER.check('flush_period_s', 1) == 1.0
    with pytest.raises(ConfigError):
        RECORDER.check('flush_period_s', 0.0)
