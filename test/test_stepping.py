"""Tests of sim_bridge.stepping: the bridge's stepping driven without ROS.

A fake arm records what each period holds, a fake clock stands in for the
wall clock, and the publish callbacks record what the node would publish.
"""

import math

import numpy as np
import pytest
from sim_bridge.bridge_config import BridgeConfig
from sim_bridge.stepping import CommandParser, DelayQueue, Stepper

JOINTS = ['joint1', 'joint2', 'joint3', 'joint4']
LIMITS = np.array([10.0, 10.0, 5.0, 5.0])
GRAVITY = np.array([0.0, 3.0, 2.0, 1.0])
PERIOD_NS = 1_000_000


class FakeClock:
    """Monotonic wall time that moves only when told to, s."""

    def __init__(self):
        self.now_s = 100.0

    def __call__(self):
        """The current fake wall time, s."""
        return self.now_s


class Harness:
    """A Stepper with a fake arm, clock, publishers and timer."""

    def __init__(self, **parameters):
        self.config = BridgeConfig.from_parameters(parameters)
        self.clock = FakeClock()
        self.applied = []
        self.states = []
        self.reports = []
        self.armed = []
        self.finished_calls = 0
        self.logs = []
        self.saturate = False
        self.stepper = Stepper(self.config, LIMITS, self.apply, lambda: GRAVITY.copy(),
                               self.publish_state, self.publish_diagnostics, self.armed.append,
                               on_finish=self.on_finish,
                               log=lambda level, text, throttle=None: self.logs.append(
                                   (level, text)),
                               clock=self.clock)

    def apply(self, torque):
        """Record the torque held over one period; return the saturation flags."""
        self.applied.append(np.array(torque))
        return np.full(len(torque), self.saturate)

    def publish_state(self):
        """Record the stamp of the published state, ns."""
        self.states.append(self.stepper.time_ns)

    def publish_diagnostics(self):
        """Record the report the node would publish."""
        self.reports.append(self.stepper.diagnostics())

    def on_finish(self):
        """Count the end of stepping."""
        self.finished_calls += 1

    def answer(self, torque, stamp_ns=None):
        """Send a valid command stamped ``stamp_ns`` (default: the awaited stamp)."""
        stamp = self.stepper.awaiting_ns if stamp_ns is None else stamp_ns
        self.stepper.on_command(np.array(torque, dtype=float), None, stamp)


def test_command_parser_maps_efforts_by_name():
    """Efforts are taken by joint name, in any order, into URDF order."""
    parser = CommandParser(JOINTS)
    torque, reason = parser.parse(list(reversed(JOINTS)), [4.0, 3.0, 2.0, 1.0])
    assert reason is None
    assert torque.tolist() == [1.0, 2.0, 3.0, 4.0]
    torque, reason = parser.parse(JOINTS, [1.0, 2.0, 3.0, 4.0])
    assert reason is None and torque.tolist() == [1.0, 2.0, 3.0, 4.0]


@pytest.mark.parametrize('names, efforts, phrase', [
    (['joint1', 'joint2', 'joint3', 'jointX'], [0.0] * 4, 'unknown joint'),
    (JOINTS, [0.0, math.nan, 0.0, 0.0], 'non-finite'),
    (JOINTS, [0.0, math.inf, 0.0, 0.0], 'non-finite'),
    (JOINTS, [0.0] * 3, 'expected one effort per name'),
    (JOINTS[:3], [0.0] * 3, 'partial'),
    (['joint1', 'joint1', 'joint2', 'joint3'], [0.0] * 4, 'twice'),
])
def test_command_parser_rejects_bad_commands(names, efforts, phrase):
    """Unknown names, non-finite efforts, length mismatches and partial commands are rejected."""
    torque, reason = CommandParser(JOINTS).parse(names, efforts)
    assert torque is None and phrase in reason


@pytest.mark.parametrize('delay', [0, 1, 3])
def test_delay_queue_shifts_answers_by_d_cycles(delay):
    """The answer to state k acts in period k + d; the first answer fills the first d periods."""
    queue = DelayQueue(delay)
    acting = [queue.push(k) for k in range(8)]
    assert acting == [0] * delay + list(range(8 - delay))


def test_lockstep_holds_the_answer_of_each_state_and_ignores_other_stamps():
    """State k is published, the command stamped t_k is held for one period; others are stale."""
    h = Harness()
    h.stepper.start()
    assert h.states == [0] and h.stepper.awaiting_ns == 0 and h.armed == [True]
    h.answer([1.0, 0.0, 0.0, 0.0], stamp_ns=PERIOD_NS)  # a stamp not awaited: stale
    assert h.applied == [] and h.stepper.counts['stale_commands'] == 1
    h.answer([1.0, 2.0, 3.0, 4.0])
    h.answer([4.0, 3.0, 2.0, 1.0])
    assert h.states == [0, PERIOD_NS, 2 * PERIOD_NS]
    np.testing.assert_array_equal(h.applied, [[1.0, 2.0, 3.0, 4.0], [4.0, 3.0, 2.0, 1.0]])
    assert h.stepper.counts['commands_applied'] == 2
    assert h.stepper.awaiting_ns == 2 * PERIOD_NS


@pytest.mark.parametrize('policy, expected', [
    ('gravity', GRAVITY), ('zero', np.zeros(4)), ('hold', np.array([1.0, 1.0, 1.0, 1.0]))])
def test_missing_command_applies_the_policy_after_the_deadline(policy, expected):
    """No answer within lockstep_timeout_s: the policy torque is held, counted; not before."""
    h = Harness(missing_command_policy=policy, lockstep_timeout_s=0.5)
    h.stepper.start()
    h.answer([1.0, 1.0, 1.0, 1.0])
    h.clock.now_s += 0.4
    h.stepper.on_timeout()  # before the deadline: nothing
    assert len(h.applied) == 1
    h.clock.now_s += 0.2
    h.stepper.on_timeout()
    np.testing.assert_array_equal(h.applied[-1], expected)
    assert h.stepper.counts['missing_commands'] == 1 and h.stepper.counts['policy_steps'] == 1
    assert h.stepper.step == 2


def test_a_rejected_awaited_answer_goes_to_the_policy():
    """An unusable answer to the awaited state counts as rejected and the policy is held."""
    h = Harness()
    h.stepper.start()
    h.stepper.on_command(None, 'non-finite effort', 0)
    np.testing.assert_array_equal(h.applied, [GRAVITY])
    counts = h.stepper.counts
    assert counts['rejected_commands'] == 1 and counts['policy_steps'] == 1
    assert h.stepper.last_rejection == 'non-finite effort'


def test_efforts_beyond_the_limits_are_clamped_and_flagged():
    """A torque beyond the effort limits is clipped to them, counted and flagged per joint."""
    h = Harness()
    h.stepper.start()
    h.answer([20.0, -1.0, -9.0, 0.0])
    np.testing.assert_array_equal(h.applied[0], [10.0, -1.0, -5.0, 0.0])
    assert h.stepper.counts['effort_limited_steps'] == 1
    values = dict(h.stepper.diagnostics()[2])
    assert values['effort_limited_step_flags'] == '0:1010'


def test_computation_delay_holds_each_answer_d_periods_later():
    """With computation_delay_cycles d the arm gets the answer to state k in period k + d."""
    h = Harness(computation_delay_cycles=2)
    h.stepper.start()
    for k in range(5):
        h.answer([float(k)] * 4)
    assert [a[0] for a in h.applied] == [0.0, 0.0, 0.0, 1.0, 2.0]


def test_lockstep_run_ends_with_the_answer_to_its_last_state():
    """At duration_s the last state is published, its answer awaited, then stepping finishes."""
    h = Harness(duration_s=0.003)
    h.stepper.start()
    for _ in range(3):
        h.answer([0.0] * 4)
    assert h.states[-1] == 3 * PERIOD_NS and not h.stepper.finished
    h.answer([0.0] * 4)
    assert h.stepper.finished and h.finished_calls == 1
    assert len(h.applied) == 3
    level, message, _ = h.reports[-1]
    assert (level, message) == ('OK', 'finished')
    h.answer([0.0] * 4, stamp_ns=3 * PERIOD_NS)  # after the end: stale
    assert h.stepper.counts['stale_commands'] == 1


def test_realtime_watchdog_trips_to_gravity_and_clears_on_a_command():
    """Real time: no valid command for watchdog_timeout_s holds gravity, reports ERROR; clears."""
    h = Harness(lockstep=False, watchdog_timeout_s=0.1)
    h.stepper.start()
    h.clock.now_s += 0.001
    h.stepper.on_command(np.ones(4), None, 0)
    h.stepper.on_tick()
    np.testing.assert_array_equal(h.applied[-1], np.ones(4))
    h.clock.now_s += 0.2
    h.stepper.on_tick()
    np.testing.assert_array_equal(h.applied[-1], GRAVITY)
    assert h.stepper.watchdog_tripped and h.stepper.counts['watchdog_trips'] == 1
    assert h.reports[-1][0] == 'ERROR'
    assert h.stepper.counts['missed_cycles'] > 0
    h.stepper.on_command(2 * np.ones(4), None, h.stepper.time_ns)
    assert not h.stepper.watchdog_tripped
    h.stepper.on_tick()
    np.testing.assert_array_equal(h.applied[-1], 2 * np.ones(4))


def test_realtime_late_and_stale_commands_are_counted():
    """Real time: a command older than the held one or from the future is stale; old is late."""
    h = Harness(lockstep=False)
    h.stepper.start()
    for _ in range(3):
        h.stepper.on_tick()
    h.stepper.on_command(np.ones(4), None, h.stepper.time_ns + PERIOD_NS)  # future: stale
    h.stepper.on_command(np.ones(4), None, PERIOD_NS)  # two periods old: late, held
    h.stepper.on_command(np.ones(4), None, 0)  # older than the held command: stale
    counts = h.stepper.counts
    assert counts['stale_commands'] == 2 and counts['late_commands'] == 1


def test_amplifier_saturation_is_counted_and_flagged():
    """A period the amplifier saturates in is counted and its per-joint flags reported."""
    h = Harness()
    h.stepper.start()
    h.saturate = True
    h.answer([0.0] * 4)
    assert h.stepper.counts['saturated_steps'] == 1
    assert dict(h.stepper.diagnostics()[2])['amplifier_saturated_steps'] == '0:1111'
