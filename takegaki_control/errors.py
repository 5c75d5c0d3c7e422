"""Error hierarchy of takegaki_control.

Every error names the offending field and the value that was rejected, so a
user reading a log or a rejected parameter set knows what to fix.
"""


class TakegakiError(Exception):
    """Base class of every error raised by this package."""


class FieldError(TakegakiError):
    """An error about one named field.

    Args:
        field: Dotted name of the offending field (e.g. ``gains.W``).
        value: The rejected value.
        reason: Human-readable reason, phrased as what is expected.
    """

    def __init__(self, field, value, reason):
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f'{field}: {reason} (got {value!r})')


class ConfigError(FieldError, ValueError):
    """A configuration value is invalid."""


class ModelError(FieldError, ValueError):
    """A robot description cannot be turned into a serial-chain model.

    ``field`` names the URDF element or attribute at fault (``joint[j2].axis``).
    """


class InputError(FieldError, ValueError):
    """A runtime input (a state, a command, a target) is rejected.

    ``field`` names the message field at fault (``joint_states.position``).
    """


class ConfigTypeError(TakegakiError, TypeError):
    """A configuration value has the wrong type.

    Args:
        field: Dotted name of the offending field.
        value: The rejected value.
        expected: Description of the expected type.
    """

    def __init__(self, field, value, expected):
        self.field = field
        self.value = value
        self.reason = f'expected {expected}, got {type(value).__name__}'
        super().__init__(f'{field}: {self.reason} (got {value!r})')
