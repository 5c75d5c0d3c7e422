"""Error hierarchy of takegaki_control.

Every error names the offending field and the value that was rejected, so a
user reading a log or a rejected parameter set knows what to fix.
"""


class TakegakiError(Exception):
    """Base class of every error raised by this package."""


class ConfigError(TakegakiError, ValueError):
    """A configuration value is invalid.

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


class ModelError(TakegakiError, ValueError):
    """A robot description cannot be turned into a serial-chain model.

    Args:
        field: The URDF element or attribute at fault (e.g. ``joint[j2].axis``).
        value: The offending value.
        reason: What is wrong with it.
    """

    def __init__(self, field, value, reason):
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f'{field}: {reason} (got {value!r})')


class InputError(TakegakiError, ValueError):
    """A runtime input (a state, a command, a target) is rejected.

    Args:
        field: The message field at fault (e.g. ``joint_states.position``).
        value: The offending value.
        reason: Why it was rejected.
    """

    def __init__(self, field, value, reason):
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f'{field}: {reason} (got {value!r})')
