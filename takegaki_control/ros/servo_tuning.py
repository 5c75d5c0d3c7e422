"""A change of the servo's parameters, validated once: :class:`ServoTuning`.

ROS-free. The servo node holds one :class:`ServoTuning`; its on-set
parameters callback calls :meth:`ServoTuning.propose` with the requested
values, which checks each value once against the table, the resulting
combination once as a whole (one ``ServoConfig``) and returns the
:class:`ParameterChange` or raises a ``ConfigError`` naming the parameter.
Its post-set callback takes the change with :meth:`ServoTuning.commit` and
the servo applies it from the next cycle (:meth:`ParameterChange.apply_to`),
with nothing validated again.
"""

from dataclasses import dataclass

from takegaki_control.ros.servo_parameters import (config_from_checked, LAW_KINDS, SPECS, TABLE,
                                                   task_names)

#: Parameters that change the task space (so its component names).
_TASK_PARAMETERS = ('servo_system', 'cylinder_centre')


@dataclass(frozen=True)
class ParameterChange:
    """A validated change of the servo's parameters.

    Attributes:
        names: The parameters of the request, in its order.
        values: Every parameter's value after the change (checked).
        changed: The parameters whose value changes, sorted.
        config: The ServoConfig after the change (validated).
        task_names: The task component names of ``config``.
    """

    names: tuple
    values: dict
    changed: tuple
    config: object
    task_names: tuple

    @property
    def kinds(self):
        """frozenset: How the changed parameters apply (``servo_parameters.APPLY_KINDS``)."""
        return frozenset(SPECS[name].apply for name in self.changed)

    @property
    def rebuilds(self):
        """bool: Whether the change needs a new Servo (a new reference from the current y).

        A new servo system or reference, or an emptied ``target`` (hold the y
        of the next state).
        """
        kinds = self.kinds
        return 'rebuild' in kinds or ('target' in kinds and not self.values['target'])

    @property
    def changes_law(self):
        """bool: Whether the law changes (the servo reports it on /diagnostics)."""
        return bool(self.kinds & LAW_KINDS)

    @property
    def changes_node(self):
        """bool: Whether the node's own settings (timers, stamp checks) change."""
        return 'node' in self.kinds

    def apply_to(self, servo):
        """Apply a change that does not rebuild to ``servo``, from its next cycle.

        Gains, adaptation settings (the changed adaptive gains restart from their
        new values, the others keep adapting) and a new target; nothing is
        validated again.

        Raises:
            ValueError: The change needs a new Servo (:attr:`rebuilds`).
        """
        if self.rebuilds:
            raise ValueError('this change needs a new Servo (ParameterChange.rebuilds)')
        kinds = self.kinds
        if 'gains' in kinds:
            servo.use_gains(self.config.gains)
        if 'adaptive' in kinds and servo.adaptive is not None:
            servo.update_adaptive(self.config.adaptive,
                                  [name for name in ('K1', 'K2', 'K3', 'k')
                                   if name in self.changed])
        if 'target' in kinds:
            servo.set_target(self.config.reference.target)


class ServoTuning:
    """The servo's parameter values and configuration, and their validated changes.

    Args:
        values: Parameter name -> value (missing names take their defaults).
        model: The servo's ``RobotModel``.

    Raises:
        ConfigError: A value or the combination is invalid.
    """

    def __init__(self, values, model):
        self.model = model
        self.values = TABLE.checked(values)
        self.task_names = tuple(task_names(model, self.values))
        self.config = config_from_checked(self.values, model, list(self.task_names))
        self._proposed = None

    def propose(self, changes):
        """Validate a change of some parameters: each value once, the combination once.

        Names that are not servo parameters (e.g. ``use_sim_time``) are left to
        the node. The change is remembered for :meth:`commit`.

        Args:
            changes: Parameter name -> requested value.

        Returns:
            ParameterChange.

        Raises:
            ConfigError: A value or the resulting combination is invalid; ``field``
                names the parameter, ``reason`` what is expected.
        """
        self._proposed = None
        checked = {name: TABLE.check(name, value) for name, value in changes.items()
                   if name in TABLE}
        changed = tuple(sorted(name for name, value in checked.items()
                               if value != self.values[name]))
        values = dict(self.values)
        values.update(checked)
        config, names = self.config, self.task_names
        if any(SPECS[name].apply != 'node' for name in changed):
            if any(name in _TASK_PARAMETERS for name in changed):
                names = tuple(task_names(self.model, values))
            config = config_from_checked(values, self.model, list(names))
        change = ParameterChange(names=tuple(changes), values=values, changed=changed,
                                 config=config, task_names=names)
        self._proposed = change
        return change

    def commit(self, names):
        """Make the last proposed change, if it was for ``names``, the current one.

        Args:
            names: The names of the parameters that were set, in order.

        Returns:
            ParameterChange or None: The change, or None if none was proposed for
            ``names`` (then nothing changes).
        """
        change, self._proposed = self._proposed, None
        if change is None or change.names != tuple(names):
            return None
        self.values = change.values
        self.config = change.config
        self.task_names = change.task_names
        return change
