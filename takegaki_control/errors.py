"""Error hierarchy of takegaki_control.

Every error names the offending field and the value that was rejected, so a
user reading a log or a rejected parameter set knows what to fix.
"""

#: Exit status of a command or node: a clean stop (a signal, or the end of its run).
EXIT_OK = 0
#: Exit status of a command or node that failed while running.
EXIT_RUNTIME_ERROR = 1
#: Exit status of a command or node that did not start: invalid arguments, environment,
#: parameters or configuration.
EXIT_CONFIG_ERROR = 2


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

    def prefixed(self, prefix, field=None):
        """Return the same error with ``prefix.`` before its field (or before ``field``).

        For a value read from inside a larger document, e.g. a scenario's
        ``servo`` section or a parameter file's ``ros__parameters``.
        """
        return self.renamed(f'{prefix}.{self.field if field is None else field}')

    def renamed(self, field):
        """Return the same error naming ``field`` instead (e.g. a flat name of a nested key)."""
        error = type(self).__new__(type(self))
        error.__dict__.update(self.__dict__)
        error.field = field
        error.args = (f'{field}: {self.reason} (got {self.value!r})',)
        return error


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


class ConfigTypeError(FieldError, TypeError):
    """A configuration value has the wrong type.

    Args:
        field: Dotted name of the offending field.
        value: The rejected value.
        expected: Description of the expected type.
    """

    def __init__(self, field, value, expected):
        super().__init__(field, value, f'expected {expected}, got {type(value).__name__}')
