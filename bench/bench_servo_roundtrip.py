"""Benchmark: the servo node's state-to-command round trip against a bare echo, same run.

A driver in this process publishes ``/joint_states`` (S.I joints
joint1..joint4, position and velocity, increasing ``header.stamp``) and
times, on the wall clock (``time.perf_counter_ns``, stored per stamp), the
``/joint_commands`` answer with the same stamp. The peers run one after the
other, each in its own process:

(a) ``bench/echo_node.py``: a bare rclpy echo (zero efforts) with the servo
    node's real-time QoS and executor loop;
(b) the servo node (``python -m takegaki_control.ros.servo_node``) with
    ``config/params/cacs_si.yaml`` (Ca.C.S., a step to a valid target: the
    full law (3-19) every cycle) and ``lockstep:=false``;
(c) lock-step throughput: the next state is sent only once the answer to
    the previous one arrived (RELIABLE), for the echo and the servo with
    ``lockstep:=true``; cycles per second, and times real time at --rate-hz.

(d) ``--publish-options``: the cost of one publish of the servo's 4-joint
    command from rclpy in this process, per option: the typed message (what
    rclpy converts to C and serializes), its pre-serialized bytes
    (:class:`~takegaki_control.ros.serialized_message.SerializedMessage`, as
    the servo and the bridge publish), ``serialize_message`` + bytes, and the
    ``get_subscription_count`` the servo's message budget asks each cycle;
    each with no reader and with one reader (a second context, ROS domain 98).
    Wall and CPU time per call, medians of --repeat.

In (a) and (b) states go out at --rate-hz for --seconds after a warm-up,
with the real-time settings of ``takegaki run --realtime`` unless
``--realtime-priority 0``: the driver (in the bridge's place) and the peer
run every thread under SCHED_FIFO at that priority (default 50), pinned to
the bridge's and the servo's CPU, and idle CPUs poll (``cpu_dma_latency``
0) while they run; lock-step runs get none of it.
Prints the p50/p99/max round trip, the servo/echo ratios of p50 and p99, the
fraction of states answered and the servo's own compute time (its
``/diagnostics``), against SPEC 4: servo <= 1.3x the echo's round trip, p99
under 1 ms at 1 kHz on 2 cores, lock-step at least real time.

The driver works in executor callbacks only (a steady-clock timer sends,
the answer callback stamps; EventsExecutor by default, as the bridge) with
the garbage collector off while measuring. ``--repeat`` runs (a)-(c) again
and prints the medians. Every DDS process runs with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``; the echo runs use
``ROS_DOMAIN_ID`` 99, the servo runs 100 (sequentially).

Run: ``.venv/bin/python bench/bench_servo_roundtrip.py [--seconds 10] [--rate-hz 1000]
[--repeat 3]`` or ``... --publish-options [--repeat 3]``
"""

import argparse
import contextlib
import gc
import math
import os
import shlex
import signal
import subprocess
import sys
import tempfile
import time

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402
from proc_stats import process_cpu_s  # noqa: E402
import rclpy  # noqa: E402
from rclpy.clock import Clock, ClockType  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402
from rclpy.task import Future  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
# The servo's own profiles: the driver offers and reads what the servo node does.
from takegaki_control.ros.node_runtime import LATEST_QOS, RELIABLE_QOS  # noqa: E402
from takegaki_control.ros.realtime_process import (MAX_REALTIME_PRIORITY,  # noqa: E402
                                                   REALTIME_CPU_LATENCY_US,
                                                   REALTIME_PRIORITY, request_cpu_latency,
                                                   use_cpu_affinity, use_realtime_priority)
from takegaki_control.runners.ros_parameters import realtime_cpu_affinity  # noqa: E402

JOINT_NAMES = ['joint1', 'joint2', 'joint3', 'joint4']
#: The bridge's initial S.I positions (rad) of config/params/cacs_si.yaml.
START_POSITIONS = (0.0, -0.3, 1.2, 1.57)
#: A slow sway of the state (rad, Hz) so every cycle computes on a new position.
SWAY_RAD, SWAY_HZ = 0.01, 0.5
#: First stamp (s); stamps are FIRST_STAMP_S + k / rate.
FIRST_STAMP_S = 1.0
ECHO_DOMAIN_ID, SERVO_DOMAIN_ID = 99, 100
#: Real time: the CPUs of the driver (in the bridge's place) and the peer, as a run pins them.
CPUS = realtime_cpu_affinity()
PUBLISH_DOMAIN_ID = 98

PROBE_PERIOD_S = 0.05
STOP_TIMEOUT_S = 5.0
LOCKSTEP_RESEND_S = 0.5
#: Time to collect the last answers after the last state (s).
DRAIN_S = 0.2


class CpuMeter:
    """CPU time of this process and of a peer over a window, as fractions of one core."""

    def __init__(self, pid):
        self.pid = pid
        self.start = None
        self.result = (math.nan, math.nan)

    def begin(self):
        """Start the window."""
        self.start = (time.perf_counter(), time.process_time(), process_cpu_s(self.pid))

    def end(self):
        """End the window; ``result`` = (driver, peer) CPU in cores."""
        if self.start is None:
            return
        wall = time.perf_counter() - self.start[0]
        self.result = ((time.process_time() - self.start[1]) / wall,
                       (process_cpu_s(self.pid) - self.start[2]) / wall)


class Peer:
    """A peer process in its own session; stopped by SIGTERM, killed if it lingers.

    Args:
        label: Name printed in the report.
        command: argv of the peer.
        domain_id: Its ``ROS_DOMAIN_ID``.
    """

    def __init__(self, label, command, domain_id):
        self.label = label
        self.command = command
        self.domain_id = domain_id
        self.process = None
        self.log = None

    def display_command(self):
        """str: The command as a shell line, with its environment."""
        return (f'ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID={self.domain_id} '
                f'PYTHONPATH={shlex.quote(ROOT)} ' + shlex.join(self.command))

    def start(self):
        """Start the process, its output to a temporary log."""
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                   ROS_DOMAIN_ID=str(self.domain_id),
                   PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
        self.log = tempfile.TemporaryFile(prefix='bench_peer_')
        self.process = subprocess.Popen(self.command, cwd=ROOT, env=env, stdout=self.log,
                                        stderr=subprocess.STDOUT, start_new_session=True)

    def alive(self):
        """bool: The process is running."""
        return self.process is not None and self.process.poll() is None

    def output_tail(self, lines=15):
        """str: The last lines of the peer's output."""
        if self.log is None:
            return ''
        self.log.seek(0)
        return '\n'.join(self.log.read().decode(errors='replace').splitlines()[-lines:])

    def stop(self):
        """SIGTERM, then SIGKILL after STOP_TIMEOUT_S; return the exit status."""
        if self.process is None:
            return None
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=STOP_TIMEOUT_S)
        return self.process.returncode

    def close(self):
        """Stop the process and drop its log."""
        self.stop()
        if self.log is not None:
            self.log.close()
            self.log = None


class Driver:
    """The benchmark's ROS side: one node in a private context on ``domain_id``.

    Everything runs in executor callbacks (a steady-clock timer publishes, the
    command callback stamps the arrival), so with the EventsExecutor the
    driver adds no Python polling to a round trip.

    Args:
        domain_id: ROS domain of this run.
        rate_hz: State rate (Hz); stamps advance by 1 / rate_hz.
        executor: ``events`` (rclpy's EventsExecutor, as the bridge) or ``single``.
        lockstep: Reliable state writer (lock-step) rather than best effort.
        diagnostics: Also read the peer's ``/diagnostics`` (the servo's compute time).
    """

    def __init__(self, domain_id, rate_hz, executor='events', lockstep=False,
                 diagnostics=False):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('bench_driver', context=self.context)
        self.executor = make_executor(executor, self.context)
        self.executor.add_node(self.node)
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.period_ns = round(1e9 / rate_hz)
        self.first_stamp_ns = round(FIRST_STAMP_S * 1e9)
        self.publisher = self.node.create_publisher(
            JointState, 'joint_states', RELIABLE_QOS if lockstep else LATEST_QOS)
        self.node.create_subscription(JointState, 'joint_commands', self._on_command,
                                      RELIABLE_QOS)
        self.compute_windows = []
        self.record_diagnostics = False
        if diagnostics:
            from diagnostic_msgs.msg import DiagnosticArray
            self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                          RELIABLE_QOS)
        self.state = JointState()
        self.state.name = list(JOINT_NAMES)
        self.next_index = 0
        self.first_recorded = 0
        self.sent_ns = []
        self.received_ns = []
        self.on_answer = None

    def close(self):
        """Destroy the node and shut the context down."""
        self.executor.shutdown(timeout_sec=0.0)
        self.node.destroy_node()
        self.context.try_shutdown()

    def publish_next(self):
        """Publish the state of the next index; return the index."""
        index = self.next_index
        self.next_index += 1
        stamp_ns = self.first_stamp_ns + index * self.period_ns
        phase = 2.0 * math.pi * SWAY_HZ * stamp_ns * 1e-9
        sway = SWAY_RAD * math.sin(phase)
        sway_rate = SWAY_RAD * 2.0 * math.pi * SWAY_HZ * math.cos(phase)
        state = self.state
        state.header.stamp.sec = stamp_ns // 1_000_000_000
        state.header.stamp.nanosec = stamp_ns % 1_000_000_000
        state.position = [q + sway for q in START_POSITIONS]
        state.velocity = [sway_rate] * len(START_POSITIONS)
        position = index - self.first_recorded
        if 0 <= position < len(self.sent_ns):
            self.sent_ns[position] = time.perf_counter_ns()
        self.publisher.publish(state)
        return index

    def record(self, first_index, count):
        """Record send and answer times of indices first_index .. first_index + count - 1."""
        self.first_recorded = first_index
        self.sent_ns = [0] * count
        self.received_ns = [0] * count

    def _on_command(self, msg):
        now_ns = time.perf_counter_ns()
        stamp = msg.header.stamp
        index = (stamp.sec * 1_000_000_000 + stamp.nanosec
                 - self.first_stamp_ns) // self.period_ns
        position = index - self.first_recorded
        if 0 <= position < len(self.received_ns) and not self.received_ns[position]:
            self.received_ns[position] = now_ns
        if self.on_answer is not None:
            self.on_answer(index, now_ns)

    def _on_diagnostics(self, msg):
        if not self.record_diagnostics:
            return
        for status in msg.status:
            values = {item.key: item.value for item in status.values}
            if 'cycle_compute_time_mean_ms' in values:
                self.compute_windows.append((int(values['cycles']),
                                             float(values['cycle_compute_time_mean_ms']),
                                             float(values['cycle_compute_time_max_ms'])))

    def spin_until(self, future, timeout_s, peer=None):
        """Spin until ``future`` is done or timeout_s passed; raise if ``peer`` exits."""
        deadline = time.monotonic() + timeout_s
        while not future.done() and (remaining := deadline - time.monotonic()) > 0:
            self.executor.spin_until_future_complete(future, timeout_sec=min(remaining, 0.5))
            if peer is not None and not peer.alive():
                raise RuntimeError(f'{peer.label} exited ({peer.process.returncode}):\n'
                                   f'{peer.output_tail()}')
        return future.done()

    def wait_first_answer(self, peer, timeout_s):
        """Probe every PROBE_PERIOD_S until the peer answers; raise on timeout or its exit."""
        answered = Future()
        self.on_answer = lambda index, now_ns: answered.done() or answered.set_result(index)
        timer = self.node.create_timer(PROBE_PERIOD_S, self.publish_next, clock=self.steady)
        try:
            if not self.spin_until(answered, timeout_s, peer):
                raise RuntimeError(f'{peer.label}: no answer within {timeout_s:g} s:\n'
                                   f'{peer.output_tail()}')
        finally:
            self.on_answer = None
            self.node.destroy_timer(timer)

    def stream(self, peer, warmup_s, seconds):
        """Publish at the rate (steady timer) for warmup_s + seconds; record the last ``seconds``.

        Returns:
            dict: ``rtt_ms`` (answered round trips), ``answered`` (fraction),
            ``cpu`` (driver, peer CPU in cores over the measured window),
            ``late_sends`` (gaps of more than two periods between sends),
            ``send_rate_hz`` (achieved).
        """
        warmup = round(warmup_s * 1e9 / self.period_ns)
        count = round(seconds * 1e9 / self.period_ns)
        self.record(self.next_index + warmup, count)
        remaining = [warmup + count]
        done = Future()
        cpu = CpuMeter(peer.process.pid)

        def tick():
            if remaining[0] <= 0:
                return
            if remaining[0] == count:
                self.record_diagnostics = True
                cpu.begin()
            self.publish_next()
            remaining[0] -= 1
            if remaining[0] == 0:
                cpu.end()
                done.set_result(True)

        gc.collect()
        gc.disable()
        timer = self.node.create_timer(self.period_ns * 1e-9, tick, clock=self.steady)
        try:
            self.spin_until(done, 2.0 * (warmup_s + seconds) + 10.0, peer)
            self.record_diagnostics = False
            self.spin_until(Future(), DRAIN_S)
        finally:
            gc.enable()
            self.node.destroy_timer(timer)
        sent = np.array(self.sent_ns, dtype=np.int64)
        received = np.array(self.received_ns, dtype=np.int64)
        answered = received > 0
        sent_times = sent[sent > 0]
        intervals = np.diff(sent_times)
        span_s = (sent_times[-1] - sent_times[0]) * 1e-9 if len(sent_times) > 1 else math.nan
        return {'cpu': cpu.result, 'send_rate_hz': (len(sent_times) - 1) / span_s,
                'rtt_ms': (received[answered] - sent[answered]) * 1e-6,
                'answered': answered.mean(),
                'late_sends': int((intervals > 2 * self.period_ns).sum())}

    def lockstep(self, peer, warmup_s, seconds):
        """Send each next state when the answer arrives; cycles/s over the last ``seconds``.

        Returns:
            dict: ``cycles_per_s``, ``rtt_ms`` (answered round trips), ``cpu`` (driver,
            peer CPU in cores over the measured window), ``resends``
            (no answer within LOCKSTEP_RESEND_S: the next state was sent anyway).
        """
        outstanding = {'index': None, 'sent_ns': 0, 'resends': 0}
        measure_ns = time.perf_counter_ns() + round(warmup_s * 1e9)
        end_ns = measure_ns + round(seconds * 1e9)
        rtt_ns = []
        done = Future()
        cpu = CpuMeter(peer.process.pid)

        def send():
            outstanding['sent_ns'] = time.perf_counter_ns()
            outstanding['index'] = self.publish_next()

        def on_answer(index, now_ns):
            if index != outstanding['index'] or done.done():
                return
            if now_ns >= end_ns:
                cpu.end()
                done.set_result(True)
                return
            if now_ns >= measure_ns:
                if cpu.start is None:
                    cpu.begin()
                rtt_ns.append(now_ns - outstanding['sent_ns'])
            send()

        def check():
            now_ns = time.perf_counter_ns()
            self.record_diagnostics = measure_ns <= now_ns < end_ns
            if now_ns >= end_ns + LOCKSTEP_RESEND_S * 1e9 and not done.done():
                done.set_result(False)
            elif now_ns - outstanding['sent_ns'] > LOCKSTEP_RESEND_S * 1e9:
                outstanding['resends'] += 1
                send()

        self.on_answer = on_answer
        gc.collect()
        gc.disable()
        timer = self.node.create_timer(0.05, check, clock=self.steady)
        try:
            send()
            self.spin_until(done, warmup_s + seconds + 10.0, peer)
            self.record_diagnostics = False
        finally:
            gc.enable()
            self.on_answer = None
            self.node.destroy_timer(timer)
        return {'cpu': cpu.result, 'cycles_per_s': len(rtt_ns) / seconds,
                'rtt_ms': np.array(rtt_ns) * 1e-6,
                'resends': outstanding['resends']}


def publish_options(count, repeat):
    """(d): wall and CPU time per publish option, us: ``{(reader, option): (wall, cpu)}``."""
    from rclpy.serialization import serialize_message
    from takegaki_control.ros.node_runtime import LOCKSTEP_QOS
    from takegaki_control.ros.serialized_message import SerializedMessage
    contexts = []
    for name in ('bench_publisher', 'bench_reader'):
        context = Context()
        rclpy.init(context=context, domain_id=PUBLISH_DOMAIN_ID,
                   signal_handler_options=SignalHandlerOptions.NO)
        contexts.append((context, rclpy.create_node(name, context=context)))
    (_, node), (_, reader_node) = contexts
    message = JointState(name=list(JOINT_NAMES), effort=[0.0] * len(JOINT_NAMES))
    serialized = SerializedMessage(message, ('effort',))
    torque = np.array([0.1, -2.0, 3.5, 0.25])
    results = {}
    try:
        for reader in (False, True):
            publisher = node.create_publisher(JointState, f'options_{int(reader)}', LOCKSTEP_QOS)
            if reader:
                reader_node.create_subscription(JointState, f'options_{int(reader)}',
                                                lambda message: None, RELIABLE_QOS)
                deadline = time.monotonic() + 10.0
                while publisher.get_subscription_count() < 1 and time.monotonic() < deadline:
                    time.sleep(0.05)

            def typed():
                message.header.stamp.nanosec = 1
                message.effort = torque.tolist()
                publisher.publish(message)

            def pre_serialized():
                serialized.set_stamp(0, 1)
                serialized.views['effort'][:] = torque
                publisher.publish(serialized.data())

            def serialize_then_bytes():
                message.header.stamp.nanosec = 1
                message.effort = torque.tolist()
                publisher.publish(serialize_message(message))

            options = (('typed message', typed), ('pre-serialized bytes', pre_serialized),
                       ('serialize_message + bytes', serialize_then_bytes),
                       ('get_subscription_count', publisher.get_subscription_count))
            for label, call in options:
                samples = []
                for _ in range(repeat):
                    for _ in range(200):
                        call()
                    gc.disable()
                    wall, cpu = time.perf_counter_ns(), time.process_time_ns()
                    for _ in range(count):
                        call()
                    samples.append(((time.perf_counter_ns() - wall) / count * 1e-3,
                                    (time.process_time_ns() - cpu) / count * 1e-3))
                    gc.enable()
                results[(reader, label)] = tuple(np.median(np.array(samples), axis=0))
    finally:
        for context, each in contexts:
            each.destroy_node()
            context.try_shutdown()
    return results


def report_publish_options(results, count):
    """Print (d)."""
    print(f'publish options (4-joint JointState command, keep-all reliable writer, '
          f'{count} calls each, us per call):')
    for (reader, label), (wall_us, cpu_us) in results.items():
        print(f'  {"one reader" if reader else "no reader ":<10}  {label:<26} '
              f'wall {wall_us:7.1f}  cpu {cpu_us:7.1f}')


def make_executor(kind, context):
    """``events``: rclpy's EventsExecutor (SingleThreadedExecutor where missing); ``single``."""
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            return SingleThreadedExecutor(context=context)
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def echo_peer(lockstep, realtime_priority=0):
    """The bare echo peer (``realtime_priority`` and CPU as the servo's)."""
    command = [sys.executable, os.path.join('bench', 'echo_node.py')]
    if lockstep:
        command.append('--lockstep')
    if realtime_priority:
        command += ['--realtime-priority', str(realtime_priority)]
        if 'servo' in CPUS:
            command += ['--cpu-affinity', *map(str, CPUS['servo'])]
    return Peer('echo', command, ECHO_DOMAIN_ID)


def servo_peer(lockstep, params_file, extra, realtime_priority=0):
    """The servo node peer; with a priority also idle CPUs polling and its CPU, as in a run."""
    command = [sys.executable, '-m', 'takegaki_control.ros.servo_node', '--ros-args',
               '--params-file', params_file, '-p', f'lockstep:={str(lockstep).lower()}']
    if realtime_priority:
        command += ['-p', f'realtime_priority:={realtime_priority}',
                    '-p', f'cpu_dma_latency_us:={REALTIME_CPU_LATENCY_US}']
        if 'servo' in CPUS:
            command += ['-p', f'cpu_affinity:={CPUS["servo"]}']
    for item in extra:
        command += ['-p', item]
    return Peer('servo', command, SERVO_DOMAIN_ID)


@contextlib.contextmanager
def driver_realtime_settings(priority):
    """While in the block, this process runs as a real-time run's bridge.

    Every thread under SCHED_FIFO at ``priority``, on the bridge's CPU, and
    idle CPUs polling (``cpu_dma_latency`` 0); on leaving, every thread goes
    back to the default scheduler and any CPU, and the request ends.
    ``priority`` 0 changes nothing.
    """
    if not priority:
        yield
        return
    allowed = os.sched_getaffinity(0)
    reasons = [use_cpu_affinity(CPUS.get('bridge', [])), use_realtime_priority(priority)]
    fd, latency_reason = request_cpu_latency(REALTIME_CPU_LATENCY_US)
    for reason in reasons + [latency_reason]:
        if reason:
            print(f'  warning: driver: {reason}')
    try:
        yield
    finally:
        if fd is not None:
            os.close(fd)
        for thread_id in map(int, os.listdir('/proc/self/task')):
            with contextlib.suppress(OSError):
                os.sched_setscheduler(thread_id, os.SCHED_OTHER, os.sched_param(0))
            with contextlib.suppress(OSError):
                os.sched_setaffinity(thread_id, allowed)


def run_peer(peer, arguments, lockstep):
    """Start the peer, drive it, stop it; return the measurement dict."""
    print(f'# {peer.label}{" lock-step" if lockstep else ""}: {peer.display_command()}',
          flush=True)
    driver = Driver(peer.domain_id, arguments.rate_hz, executor=arguments.driver_executor,
                    lockstep=lockstep, diagnostics=peer.label == 'servo')
    try:
        peer.start()  # before the driver's settings: the peer takes its own
        with driver_realtime_settings(0 if lockstep else arguments.realtime_priority):
            driver.wait_first_answer(peer, arguments.startup_timeout_s)
            if lockstep:
                result = driver.lockstep(peer, arguments.warmup_s, arguments.seconds)
            else:
                result = driver.stream(peer, arguments.warmup_s, arguments.seconds)
        result['compute'] = list(driver.compute_windows)
        result['exit'] = peer.stop()
        if not peer.process.returncode == 0:
            print(f'  warning: {peer.label} exited with {peer.process.returncode}:\n'
                  f'{peer.output_tail()}')
        return result
    finally:
        peer.close()
        driver.close()


def percentiles(rtt_ms):
    """(p50, p99, max) in ms, NaN when empty."""
    if not len(rtt_ms):
        return math.nan, math.nan, math.nan
    p50, p99 = np.percentile(rtt_ms, [50.0, 99.0])
    return p50, p99, float(np.max(rtt_ms))


def compute_summary(windows):
    """Cycle-weighted mean and overall max of the servo's compute time (ms), or None."""
    windows = [w for w in windows if w[0] > 0]
    if not windows:
        return None
    cycles = sum(w[0] for w in windows)
    return sum(w[0] * w[1] for w in windows) / cycles, max(w[2] for w in windows)


def cpu_text(result):
    """The CPU use (and the servo's callback time) of one run, as text."""
    text = f'CPU: driver {result["cpu"][0]:.2f}, peer {result["cpu"][1]:.2f} cores'
    compute = compute_summary(result['compute'])
    if compute is not None:
        text += (f'; servo callback (its /diagnostics) mean {compute[0]:.3f} ms, '
                 f'max {compute[1]:.3f} ms')
    return text


def report_realtime(label, result):
    """Print one real-time peer's line; return (p50, p99)."""
    p50, p99, worst = percentiles(result['rtt_ms'])
    line = (f'  {label:<6} round trip p50 {p50:6.3f} ms  p99 {p99:6.3f} ms  max {worst:7.3f} ms'
            f'  answered {result["answered"] * 100:6.2f} %'
            f'  sent at {result["send_rate_hz"]:.0f} Hz'
            f' (gaps > 2 periods: {result["late_sends"]})')
    print(line)
    print('         ' + cpu_text(result))
    return p50, p99


def main(args=None):
    """Run (a), (b), (c) ``--repeat`` times and print the report; return 0 (1 on a failure)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0,
                        help='measured duration of each run (s)')
    parser.add_argument('--rate-hz', type=float, default=1000.0,
                        help='state rate, and the real-time reference of lock-step (Hz)')
    parser.add_argument('--warmup-s', type=float, default=1.0,
                        help='states sent before measuring (s)')
    parser.add_argument('--startup-timeout-s', type=float, default=60.0,
                        help='longest wait for a peer to answer its first state (s)')
    parser.add_argument('--servo-params', default='config/params/cacs_si.yaml',
                        help='params file of the servo node (relative to the repository)')
    parser.add_argument('--servo-param', action='append', default=[], metavar='NAME:=VALUE',
                        help='extra servo parameter (repeatable)')
    parser.add_argument('--driver-executor', choices=('events', 'single'), default='events',
                        help="the driver's executor (the bridge's default is events)")
    parser.add_argument('--repeat', type=int, default=1,
                        help='repeat (a), (b), (c) this often; also print the medians')
    parser.add_argument('--realtime-priority', type=int, default=REALTIME_PRIORITY,
                        help='(a), (b): SCHED_FIFO priority of the driver and the peer, with '
                        'idle CPUs polling, as a real-time takegaki run (default '
                        f'{REALTIME_PRIORITY}; 0 = the default scheduler)')
    parser.add_argument('--skip-lockstep', action='store_true', help='only (a) and (b)')
    parser.add_argument('--publish-options', action='store_true',
                        help='only (d): the cost of each way to publish the command')
    parser.add_argument('--publish-count', type=int, default=5000,
                        help='(d): calls per option and repeat')
    arguments = parser.parse_args(args)
    if not (arguments.seconds > 0 and arguments.rate_hz > 0 and arguments.repeat > 0):
        parser.error('--seconds, --rate-hz and --repeat must be positive')
    if not 0 <= arguments.realtime_priority <= MAX_REALTIME_PRIORITY:
        parser.error(f'--realtime-priority must be 0-{MAX_REALTIME_PRIORITY}')

    print(f'bench_servo_roundtrip: {arguments.seconds:g} s at {arguments.rate_hz:g} Hz per run,'
          f' warm-up {arguments.warmup_s:g} s, {arguments.repeat} repeat(s), '
          f'realtime_priority {arguments.realtime_priority}, '
          f'{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}')
    print('command: ' + shlex.join([sys.executable] + sys.argv))
    if arguments.publish_options:
        report_publish_options(publish_options(arguments.publish_count, arguments.repeat),
                               arguments.publish_count)
        return 0
    summary = []
    for repeat in range(arguments.repeat):
        if arguments.repeat > 1:
            print(f'== repeat {repeat + 1}/{arguments.repeat}')
        try:
            results = measure(arguments)
        except RuntimeError as error:
            print(f'failed: {error}')
            return 1
        summary.append(report(arguments, *results))
    if arguments.repeat > 1:
        print(f'median of {arguments.repeat} repeats (each value on its own):')
        report_goals(*np.median(np.array(summary, dtype=np.float64), axis=0))
    print(f'load average at the end {os.getloadavg()[0]:.2f}')
    return 0


def measure(arguments):
    """One repeat: (a) echo, (b) servo, then (c) lock-step echo and servo, in that order."""
    priority = arguments.realtime_priority
    echo = run_peer(echo_peer(False, priority), arguments, False)
    servo = run_peer(servo_peer(False, arguments.servo_params, arguments.servo_param, priority),
                     arguments, False)
    lockstep = {}
    if not arguments.skip_lockstep:
        lockstep['echo'] = run_peer(echo_peer(True), arguments, True)
        lockstep['servo'] = run_peer(
            servo_peer(True, arguments.servo_params, arguments.servo_param), arguments, True)
    return echo, servo, lockstep


def report(arguments, echo, servo, lockstep):
    """Print one repeat; return (p50 ratio, p99 ratio, servo p99 ms, lock-step x real time)."""
    print(f'real time, {arguments.rate_hz:g} Hz, state -> /joint_commands round trip:')
    echo_p50, echo_p99 = report_realtime('echo', echo)
    servo_p50, servo_p99 = report_realtime('servo', servo)
    factor = math.nan
    if lockstep:
        print('lock-step (next state on the answer, reliable):')
        for label, result in lockstep.items():
            p50, p99, worst = percentiles(result['rtt_ms'])
            print(f'  {label:<6} {result["cycles_per_s"]:7.0f} cycles/s = '
                  f'{result["cycles_per_s"] / arguments.rate_hz:5.2f}x real time at '
                  f'{arguments.rate_hz:g} Hz  (round trip p50 {p50:.3f} ms, p99 {p99:.3f} ms,'
                  f' resends {result["resends"]})')
            print('         ' + cpu_text(result))
        factor = lockstep['servo']['cycles_per_s'] / arguments.rate_hz
        print(f'  servo / echo throughput: '
              f'{lockstep["servo"]["cycles_per_s"] / lockstep["echo"]["cycles_per_s"]:.2f}')
    ratios = (servo_p50 / echo_p50, servo_p99 / echo_p99, servo_p99, factor)
    report_goals(*ratios)
    return ratios


def report_goals(ratio_p50, ratio_p99, servo_p99_ms, lockstep_factor):
    """Print the SPEC 4 goals against the measured values."""
    def verdict(met):
        return 'met' if met else 'NOT met'
    print(f'  goal servo/echo <= 1.30: p50 {ratio_p50:.2f}x, p99 {ratio_p99:.2f}x '
          f'({verdict(max(ratio_p50, ratio_p99) <= 1.3)})')
    print(f'  goal servo p99 < 1 ms: {servo_p99_ms:.3f} ms ({verdict(servo_p99_ms < 1.0)})')
    if not math.isnan(lockstep_factor):
        print(f'  goal lock-step >= 1x real time: {lockstep_factor:.2f}x '
              f'({verdict(lockstep_factor >= 1.0)})')


if __name__ == '__main__':
    sys.exit(main())
