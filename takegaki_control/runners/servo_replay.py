"""The servo's per-cycle outputs rebuilt from a run's inputs: the core servo over a bag.

ROS-free. A lock-step run over ROS records what control needs (the states,
the commands, the parameter events and the servo's statuses), not the task
state, reference and adaptive gains the servo computed each cycle (the
servo's message budget, ``docs/servo_node.md``). :class:`ServoReplay` steps
a :class:`~takegaki_control.law.servo.Servo` built as the servo node builds
it (``ServoTuning`` of :mod:`takegaki_control.ros.servo_tuning` from the
scenario's parameters, the default ``clock_jump_s``) over every recorded
state the servo answered, in stamp order, with the crank reading of the same
stamp, and applies each recorded change of the servo's parameters (each new
target) from the cycle its ``parameters`` (``target``) status names, as the
node did. The servo is deterministic, so each cycle's y, y_dot, reference
and gains are the node's; each rebuilt torque is compared with the recorded
command, and a cycle where they differ is counted
(:attr:`ServoReplay.command_mismatches`; a real-time run whose servo paired
a state with an older crank reading would differ).
"""

import numpy as np

from takegaki_control.errors import TakegakiError
from takegaki_control.law.servo import Servo
from takegaki_control.ros.servo_parameters import parameters_from_config, SPECS
from takegaki_control.ros.servo_tuning import ServoTuning
from takegaki_control.validation import NANOSECONDS_PER_SECOND


class ServoReplay:
    """The servo of a run, stepped again over its recorded states.

    Args:
        scenario: The run's :class:`~takegaki_control.runners.scenario.Scenario`.
        parameter_events: ``[(stamp_ns, {name: value})]`` of the servo's
            ``/parameter_events``, in order.
        markers: ``[(applies_after_stamp_ns, changed names)]`` of its
            ``parameters`` statuses, in order.
        targets: ``[(applies_after_stamp_ns, target)]`` of its ``target`` statuses.

    Attributes:
        records: ``stamp_ns -> ServoRecord`` of each cycle stepped.
        command_mismatches: Cycles whose rebuilt torque differs from the recorded command.
        changes: ``[(applies_after_ns, {name: value})]``, the changes applied.
    """

    def __init__(self, scenario, parameter_events=(), markers=(), targets=()):
        self.model = scenario.model
        self._tuning = ServoTuning(parameters_from_config(scenario.servo), self.model)
        self.servo = self._new_servo(self._tuning.config)
        self._needs = self.servo.task.needs_measurements
        self._measured_velocity = self.servo.config.velocity_source == 'measured'
        self.records = {}
        self.command_mismatches = 0
        self.changes = []
        pending = self._schedule(parameter_events, list(markers))
        pending += [(after_ns, np.asarray(target, dtype=float)) for after_ns, target in targets]
        self._pending = sorted(pending, key=lambda entry: entry[0])  # stable: recorded order

    def _new_servo(self, config):
        return Servo(self.model, config, clock_jump_s=self._tuning.values['clock_jump_s'] or None)

    def _schedule(self, events, markers):
        """Validate each recorded change once, in order: ``[(applies_after_ns, change)]``."""
        scheduled = []
        for event_ns, values in events:
            requested = {name: value for name, value in values.items()
                         if name in SPECS and not SPECS[name].read_only}
            if not requested:
                continue
            try:
                change = self._tuning.propose(requested)
            except TakegakiError:
                continue  # the node refused it too
            change = self._tuning.commit(list(requested))
            if change is None or not change.changed:
                continue
            after_ns = event_ns
            if change.changes_law and markers:
                after_ns = markers.pop(0)[0]
            scheduled.append((after_ns, change))
            self.changes.append((after_ns, {name: change.values[name]
                                            for name in change.changed}))
        return scheduled

    def _apply_changes(self, stamp_ns):
        while self._pending and stamp_ns > self._pending[0][0]:
            change = self._pending.pop(0)[1]
            if isinstance(change, np.ndarray):  # a target from /servo/target
                self.servo.set_target(change)
                continue
            if change.rebuilds:
                self.servo = self._new_servo(change.config)
                self._needs = self.servo.task.needs_measurements
                self._measured_velocity = self.servo.config.velocity_source == 'measured'
            else:
                change.apply_to(self.servo)
            if change.changes_node:
                self.servo.time_base.jump_s = change.values['clock_jump_s'] or None

    def step(self, stamp_ns, q, q_dot, crank_angle=None, command=None):
        """Step the servo with one recorded state (model joint order); return its record.

        Args:
            stamp_ns: The state's stamp, ns.
            q: Joint positions, rad.
            q_dot: Joint velocities, rad/s, or None (not published).
            crank_angle: The crank reading of the same stamp, rad (tasks reading the crank).
            command: The recorded command of this state (N m), to compare, or None.

        Returns:
            ServoRecord or None: None if the servo rejects the state (no crank reading).
        """
        self._apply_changes(stamp_ns)
        measured = None
        if self._needs:
            if crank_angle is None:
                return None
            measured = {component: float(crank_angle) for component in self._needs}
        sec, nanosec = divmod(int(stamp_ns), NANOSECONDS_PER_SECOND)
        t_s = sec + nanosec * 1e-9  # as the node: wire.stamp_s
        velocity = q_dot if self._measured_velocity else None
        try:
            torque, record = self.servo.step(t_s, q, velocity, measured)
        except TakegakiError:
            return None
        if command is not None and not np.array_equal(torque, command):
            self.command_mismatches += 1
        self.records[stamp_ns] = record
        return record
