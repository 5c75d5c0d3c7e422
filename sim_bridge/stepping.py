"""The bridge's stepping, ROS-free: lock-step and real-time scheduling of the emulated arm.

:class:`Stepper` is the state machine behind the bridge node (SPEC §3.3):
the state published, the command awaited and its deadline, the
missing-command policy, the real-time watchdog, the effort clamp and the
computation-delay queue (:class:`DelayQueue`, which the in-process runner
uses too), with the counters and the content of the ``/diagnostics`` report.
It reaches the world only through the callbacks it is built with (hold a
torque over one period, publish the state, publish diagnostics, arm the
lock-step timeout, log), so it runs the same under ROS and in a test.
:class:`CommandParser` turns a ``/joint_commands`` message's names and
efforts into a torque in URDF joint order, or a reason to reject it.

Lock-step: state k is published at t_k = k·P and the command stamped exactly
t_k is awaited; it (or, when none comes within ``lockstep_timeout_s`` of wall
time or it is unusable, the ``missing_command_policy`` torque) is held over
one period, then state k + 1 is published. Real time: every tick holds the
latest valid command for one period; none for ``watchdog_timeout_s`` gives
the safe state (gravity hold).
"""

from collections import deque
import math
import time

import numpy as np
from takegaki_control.validation import NANOSECONDS_PER_SECOND

#: The counters of :attr:`Stepper.counts`, as ``/diagnostics`` reports them.
COUNT_NAMES = ('commands_applied', 'missing_commands', 'stale_commands', 'rejected_commands',
               'late_commands', 'watchdog_trips', 'missed_cycles', 'effort_limited_steps',
               'saturated_steps', 'policy_steps', 'safe_state_steps')
#: Counters whose increase is normal operation, not a WARN.
_QUIET_COUNTS = ('commands_applied', 'saturated_steps')
#: How many publish times are kept to match answers against (lock-step latency).
PUBLISH_TIMES_KEPT = 64


class CommandParser:
    """Turns ``/joint_commands`` messages into torques in URDF joint order.

    Args:
        joint_names: The arm's joints in URDF order.
    """

    def __init__(self, joint_names):
        self._joint_names = tuple(joint_names)
        self._index = {name: i for i, name in enumerate(joint_names)}
        self._cached_names = None
        self._cached_order = None

    def parse(self, names, efforts):
        """Map efforts by joint name into URDF order.

        Args:
            names: Joint names of the message.
            efforts: Efforts of the message, N·m (or N), one per name.

        Returns:
            tuple: (torque, None) with the torque vector, or (None, reason) if
            the command is rejected: lengths differ, a joint is unknown,
            repeated or missing, or an effort is not finite.
        """
        names = list(names)
        if len(efforts) != len(names):
            return None, (f'{len(names)} names but {len(efforts)} efforts; '
                          'expected one effort per name')
        if names != self._cached_names:
            order = []
            for name in names:
                index = self._index.get(name)
                if index is None:
                    return None, (f'unknown joint {name!r}; expected '
                                  f'{list(self._joint_names)}')
                order.append(index)
            if len(set(order)) != len(order):
                return None, f'a joint is named twice in {names}'
            if len(order) != len(self._joint_names):
                missing = [n for n in self._joint_names if n not in names]
                return None, f'partial command: no effort for {missing}'
            self._cached_names = names
            self._cached_order = np.array(order)
        values = np.asarray(efforts, dtype=np.float64)
        if not np.all(np.isfinite(values)):
            return None, f'non-finite effort {values.tolist()}'
        torque = np.empty(len(values))
        torque[self._cached_order] = values
        return torque, None


class DelayQueue:
    """Computation delay of d cycles: the answer to state k acts over [t_(k+d), t_(k+d) + P).

    Until the first answer has waited d cycles, the first answer acts (as if
    the servo had been holding it).

    Args:
        delay_cycles: d, whole cycles ≥ 0 (0: the answer acts at once).
    """

    def __init__(self, delay_cycles):
        self._delay_cycles = delay_cycles
        self._pending = deque()

    def push(self, command):
        """Queue the answer to the current state; return the command that acts now."""
        pending = self._pending
        pending.append(command)
        return pending.popleft() if len(pending) > self._delay_cycles else pending[0]


def _flags(step, flags):
    return f"{step}:{''.join('1' if flag else '0' for flag in flags)}"


def _ignore_log(level, text, throttle=None):
    pass


class Stepper:
    """The bridge's stepping state machine (see the module docstring).

    Args:
        config: The stepping parameters: an object with ``period_s``,
            ``period_ns``, ``lockstep``, ``lockstep_timeout_s``,
            ``missing_command_policy``, ``watchdog_timeout_s``,
            ``computation_delay_cycles``, ``duration_s``, ``duration_ns`` and
            ``diagnostics_period_s`` (a :class:`~sim_bridge.bridge_config.BridgeConfig`).
        effort_limits: Per-joint effort limits, N·m (or N): every torque is clamped to them.
        apply: ``apply(torque)`` holds ``torque`` (URDF order) over one period and
            returns the amplifier's per-joint saturation flags.
        gravity_torque: ``gravity_torque()``, the torque holding the arm still, N·m.
        publish_state: Publishes the state of the current step (``step``, ``time_ns``).
        publish_diagnostics: Publishes a report (:meth:`diagnostics`).
        arm_timeout: ``arm_timeout(armed)``: True starts the lock-step timeout
            timer afresh (then :meth:`on_timeout` is due ``lockstep_timeout_s``
            later), False stops it.
        on_finish: Called once stepping ends (before the last report).
        log: ``log(level, text, throttle=None)`` with level ``'info'``,
            ``'warning'`` or ``'error'``; lines with the same ``throttle`` key
            (``'rejected'``, ``'missing'``) come at most once a second.
        clock: Monotonic wall clock, s (``time.monotonic``; a test's fake clock).
    """

    def __init__(self, config, effort_limits, apply, gravity_torque, publish_state,
                 publish_diagnostics, arm_timeout, on_finish=None, log=None,
                 clock=time.monotonic):
        self.config = config
        self._effort_limits = np.asarray(effort_limits, dtype=np.float64)
        self._apply = apply
        self._gravity_torque = gravity_torque
        self._publish_state = publish_state
        self._publish_diagnostics = publish_diagnostics
        self._arm_timeout = arm_timeout
        self._on_finish = on_finish or (lambda: None)
        self._log = log or _ignore_log
        self._clock = clock
        self._diagnostics_every = max(1, round(config.diagnostics_period_s / config.period_s))
        self.step = 0
        self.started = False
        self.finished = False
        self.awaiting_ns = None
        self._final_answer_awaited = False
        self._deadline_s = math.inf
        self._delay = DelayQueue(config.computation_delay_cycles)
        self._last_answer = None
        self._held = None
        self._held_stamp_ns = -1
        self._last_command_s = None
        self.watchdog_tripped = False
        self._publish_s = {}
        self._publish_order = deque()
        self._latencies_s = []
        self.counts = dict.fromkeys(COUNT_NAMES, 0)
        self._reported_counts = dict(self.counts)
        self.last_rejection = ''
        self.start_s = None
        self._last_tick_s = None
        self._amplifier_saturated = []
        self._effort_limited = []

    @property
    def time_ns(self):
        """int: Sim time of the current step, t_k = k·P, ns."""
        return self.step * self.config.period_ns

    # -- inputs ---------------------------------------------------------------------------

    def start(self):
        """Begin stepping: publish state 0, then await its answer (lock-step) or tick."""
        self.started = True
        self.start_s = self._clock()
        self._last_command_s = self.start_s
        self._publish()
        if self._finish_if_done():
            return
        if self.config.lockstep:
            self._await_command()
        else:
            self._last_tick_s = self._clock()

    def on_command(self, torque, reason, stamp_ns):
        """Take one command: the torque (URDF order) or the reason it was rejected.

        Args:
            torque: From :meth:`CommandParser.parse`, or None when rejected.
            reason: Why it was rejected, or None.
            stamp_ns: The command's stamp, ns (it answers the state of that stamp).
        """
        if reason is not None:
            self.counts['rejected_commands'] += 1
            self.last_rejection = reason
            self._log('warning', f'command rejected: {reason}', 'rejected')
        if not self.started or self.finished:
            if reason is None:
                self.counts['stale_commands'] += 1
            return
        if self.config.lockstep:
            if stamp_ns != self.awaiting_ns:
                if reason is None:
                    self.counts['stale_commands'] += 1
                return
            self._record_latency(stamp_ns)
            if self._final_answer_awaited:
                self._finish()
                return
            if reason is not None:  # the awaited answer is unusable: as if none came
                self.counts['policy_steps'] += 1
                torque = self.policy_torque()
            else:
                self.counts['commands_applied'] += 1
            self._advance(torque)
            return
        if reason is not None:
            return
        now_ns = self.time_ns
        if stamp_ns < self._held_stamp_ns or stamp_ns > now_ns:
            self.counts['stale_commands'] += 1
            return
        if stamp_ns < now_ns - self.config.period_ns:
            self.counts['late_commands'] += 1
        self._record_latency(stamp_ns)
        self._held = torque
        self._held_stamp_ns = stamp_ns
        self._last_command_s = self._clock()
        if self.watchdog_tripped:
            self.watchdog_tripped = False
            self._log('info', 'commands are back: watchdog cleared')

    def on_timeout(self):
        """Lock-step: apply the policy if the awaited command is overdue (else nothing)."""
        if self.awaiting_ns is None or self._clock() < self._deadline_s:
            return
        timeout_s = self.config.lockstep_timeout_s
        if self._final_answer_awaited:  # nothing to integrate: not a missing command
            self._log('warning', f'no answer to the last state within {timeout_s} s')
            self._finish()
            return
        self.counts['missing_commands'] += 1
        self.counts['policy_steps'] += 1
        self._log('warning',
                  f'no command stamped {self.awaiting_ns / NANOSECONDS_PER_SECOND!r} s within '
                  f'{timeout_s} s: applying {self.config.missing_command_policy!r}', 'missing')
        self._advance(self.policy_torque())

    def on_tick(self):
        """Real time: hold the latest valid command (or the safe state) for one period."""
        if self.finished:
            return
        now_s = self._clock()
        gap_s = now_s - self._last_tick_s
        self._last_tick_s = now_s
        missed = int(gap_s / self.config.period_s - 0.5)
        if missed > 0:
            self.counts['missed_cycles'] += missed
        watchdog_s = self.config.watchdog_timeout_s
        if watchdog_s > 0.0 and now_s - self._last_command_s > watchdog_s:
            if not self.watchdog_tripped:
                self.watchdog_tripped = True
                self.counts['watchdog_trips'] += 1
                self._log('error',
                          f'no valid command for {watchdog_s} s: safe state (gravity hold)')
                self._publish_diagnostics()
            torque = None
        else:
            torque = self._held
        if torque is None:
            self.counts['safe_state_steps'] += 1
            torque = self._gravity_torque()
        else:
            self.counts['commands_applied'] += 1
        self._advance(torque)

    def policy_torque(self):
        """The torque ``missing_command_policy`` gives for a state with no usable answer."""
        policy = self.config.missing_command_policy
        if policy == 'hold' and self._last_answer is not None:
            return self._last_answer
        if policy == 'zero':
            return np.zeros(len(self._effort_limits))
        return self._gravity_torque()

    # -- stepping -------------------------------------------------------------------------

    def _publish(self):
        self._publish_state()
        t_ns = self.time_ns
        self._publish_s[t_ns] = self._clock()
        self._publish_order.append(t_ns)
        if len(self._publish_order) > PUBLISH_TIMES_KEPT:
            self._publish_s.pop(self._publish_order.popleft(), None)
        if self.step % self._diagnostics_every == 0:
            self._publish_diagnostics()

    def _record_latency(self, t_ns):
        published_s = self._publish_s.get(t_ns)
        if published_s is not None:
            self._latencies_s.append((t_ns // self.config.period_ns,
                                      self._clock() - published_s))

    def _await_command(self):
        self.awaiting_ns = self.time_ns
        self._deadline_s = self._clock() + self.config.lockstep_timeout_s
        self._arm_timeout(True)

    def _advance(self, torque):
        """Hold the answer to the current state for one period, then publish the next state.

        The lock-step timeout timer keeps running meanwhile (one restart per
        cycle, in :meth:`_await_command`): a callback cannot come in between.
        """
        self.awaiting_ns = None
        limits = self._effort_limits
        limited = np.abs(torque) > limits
        if limited.any():  # the arm's rated effort bounds even an ideal amplifier
            torque = np.clip(torque, -limits, limits)
            self.counts['effort_limited_steps'] += 1
            self._effort_limited.append(_flags(self.step, limited))
        self._last_answer = torque
        saturated = self._apply(self._delay.push(torque))
        if saturated.any():
            self.counts['saturated_steps'] += 1
            self._amplifier_saturated.append(_flags(self.step, saturated))
        self.step += 1
        self._publish()
        if self._finish_if_done():
            return
        if self.config.lockstep:
            self._await_command()

    def _finish_if_done(self):
        if self.config.duration_ns <= 0 or self.time_ns < self.config.duration_ns:
            return False
        if self.config.lockstep:
            # The run ends with the answer to its last state (or that answer's timeout),
            # so the servo's last command is out before the bridge is gone.
            self._final_answer_awaited = True
            self._await_command()
        else:
            self._finish()
        return True

    def _finish(self):
        self._arm_timeout(False)
        self.awaiting_ns = None
        self.finished = True
        self._on_finish()
        self._publish_diagnostics()
        self._log('info', f'duration {self.config.duration_s} s reached after {self.step} '
                          f'steps: {self.counts}')

    # -- diagnostics ----------------------------------------------------------------------

    def diagnostics(self, waiting=False):
        """The content of a ``/diagnostics`` report; starts the next report's window.

        Args:
            waiting: True while stepping waits for its start conditions.

        Returns:
            tuple: (level, message, values): level ``'OK'``, ``'WARN'`` or
            ``'ERROR'``, a one-line message, and a list of (key, value) strings:
            the counters, the latencies (ms) and effort-limit and amplifier
            saturation flags of the window, wall time and (real time) lag, s.
        """
        config = self.config
        counts = self.counts
        values = [('mode', 'lockstep' if config.lockstep else 'realtime'),
                  ('step', str(self.step)),
                  ('sim_time_s', repr(self.time_ns / NANOSECONDS_PER_SECOND))]
        values += [(name, str(count)) for name, count in counts.items()]
        watchdog = 'off' if config.lockstep or config.watchdog_timeout_s == 0.0 \
            else ('tripped' if self.watchdog_tripped else 'ok')
        values.append(('watchdog', watchdog))
        values.append(('last_rejection', self.last_rejection))
        if self._latencies_s:
            latencies = np.array([latency for _, latency in self._latencies_s])
            values += [('latency_p50_ms', f'{1e3 * np.percentile(latencies, 50):.4f}'),
                       ('latency_p99_ms', f'{1e3 * np.percentile(latencies, 99):.4f}'),
                       ('latency_max_ms', f'{1e3 * latencies.max():.4f}'),
                       ('latency_samples_us', ' '.join(
                           f'{step}:{1e6 * latency:.1f}' for step, latency in self._latencies_s))]
            self._latencies_s = []
        if self._effort_limited:
            values.append(('effort_limited_step_flags', ' '.join(self._effort_limited)))
            self._effort_limited = []
        if self._amplifier_saturated:
            values.append(('amplifier_saturated_steps', ' '.join(self._amplifier_saturated)))
            self._amplifier_saturated = []
        if self.start_s is not None:
            wall_s = self._clock() - self.start_s
            values.append(('wall_time_s', f'{wall_s:.6f}'))
            if not config.lockstep:
                lag_s = wall_s - self.time_ns / NANOSECONDS_PER_SECOND
                values.append(('sim_lag_s', f'{lag_s:.6f}'))
        increased = [name for name in counts
                     if counts[name] > self._reported_counts[name]
                     and name not in _QUIET_COUNTS]
        self._reported_counts = dict(counts)
        if waiting:
            level, message = 'WARN', 'waiting for a servo'
        elif self.watchdog_tripped:
            level = 'ERROR'
            message = (f'no valid command for more than {config.watchdog_timeout_s} s: '
                       'safe state (gravity hold)')
        elif self.finished:
            level, message = 'OK', 'finished'
        elif increased:
            level, message = 'WARN', 'increased: ' + ', '.join(increased)
        else:
            level, message = 'OK', 'stepping'
        return level, message, values
