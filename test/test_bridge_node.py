"""Tests of sim_bridge.bridge_node: the bridge in a subprocess, a servo stand-in in-process.

Each end-to-end test runs ``python -m sim_bridge.bridge_node`` on its own
``ROS_DOMAIN_ID`` (``DOMAINS``) with localhost discovery; the test node lives in
a private rclpy context of the test process and answers each state with the
gravity torque of :class:`takegaki_control.RobotModel` (which holds the arm
still), stamped with the state's stamp. Every wait has a timeout; no test
asserts a wall-clock duration. The stamp and URDF checks at the
top need no ROS graph.
"""

import contextlib
import math
import os
import signal
import threading
import time

from conftest import call_until_answered, domain_range
from node_processes import finish as finish_node, ros_node, start_node
import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
diagnostic_msgs = pytest.importorskip('diagnostic_msgs.msg')
WrenchStamped = pytest.importorskip('geometry_msgs.msg').WrenchStamped

from rcl_interfaces.msg import Parameter as ParameterMessage  # noqa: E402
from rcl_interfaces.msg import ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from sim_bridge.bridge_config import BridgeConfig  # noqa: E402
from takegaki_control import RobotModel  # noqa: E402
from takegaki_control.errors import ModelError  # noqa: E402
from takegaki_control.ros.wire import stamp_ns, stamp_parts  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SI_URDF = os.path.join(REPO, 'config', 'urdf', 'si_4dof.urdf')
JOINTS = ['joint1', 'joint2', 'joint3', 'joint4']
Q0 = [0.3, 0.4, -0.5, 0.6]
PERIOD_NS = 1_000_000
RESOLUTION_RAD = math.pi / 2048
START_TIMEOUT_S = 20.0
RUN_TIMEOUT_S = 30.0
EXIT_TIMEOUT_S = 20.0
#: This file's ROS_DOMAIN_IDs (conftest.TEST_DOMAINS).
DOMAINS = domain_range(__file__)
QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
ERROR = diagnostic_msgs.DiagnosticStatus.ERROR


# -- without ROS ---------------------------------------------------------------------------

with open(SI_URDF, encoding='utf-8') as _stream:
    SI_TEXT = _stream.read()
#: URDFs PyBullet crashes on or mis-integrates, and the element the bridge must name.
BAD_URDFS = {
    'two_roots': (SI_TEXT.replace('</robot>', '<link name="orphan"/></robot>'),
                  'urdf_path.link[orphan]'),
    'nan_mass': (SI_TEXT.replace('<mass value="2.0"/>', '<mass value="nan"/>'),
                 'urdf_path.link[link2].inertial.mass.value'),
    'no_effort_limit': (SI_TEXT.replace('<limit effort="200.0" velocity="10.0"/>', '', 1),
                        'urdf_path.joint[joint1].limit.effort'),
}


def write_bad_urdfs(directory):
    """Write each of BAD_URDFS to ``directory``/<name>.urdf; return {name: path}."""
    paths = {}
    for name, (text, _) in BAD_URDFS.items():
        paths[name] = os.path.join(str(directory), f'{name}.urdf')
        with open(paths[name], 'w', encoding='utf-8') as stream:
            stream.write(text)
    return paths


@pytest.mark.parametrize('name', list(BAD_URDFS))
def test_build_arm_refuses_a_bad_urdf_naming_the_element(tmp_path, name):
    """Two roots, a NaN mass or a joint without an effort limit: ModelError naming the element.

    Without the check PyBullet segfaults on the first and integrates NaN from
    the first step with the second; the third leaves commands unbounded.
    """
    path = write_bad_urdfs(tmp_path)[name]
    config = BridgeConfig.from_parameters({'urdf_path': path})
    with pytest.raises(ModelError) as caught:
        config.build_arm()
    assert caught.value.field == BAD_URDFS[name][1]
    text_config = BridgeConfig.from_parameters({'robot_description': BAD_URDFS[name][0]})
    with pytest.raises(ModelError) as caught:
        text_config.build_arm()
    assert caught.value.field == BAD_URDFS[name][1].replace('urdf_path', 'robot_description')


# -- end to end ----------------------------------------------------------------------------

def start_bridge(tmp_path, domain_id, *params):
    """Start ``python -m sim_bridge.bridge_node`` with ``-p`` overrides."""
    return start_node('sim_bridge.bridge_node', tmp_path, domain_id, *params)


def finish(process):
    """Wait for the node to exit; return (exit code, its stderr)."""
    return finish_node(process, EXIT_TIMEOUT_S)


class ServoStandIn:
    """Records the bridge's topics and answers each state with gravity compensation.

    Args:
        node: The rclpy node to use.
        answer: If False, never publish a command (the publisher still exists).
        tamper: Optional ``tamper(k, state, command)`` returning the list of
            messages to publish for state k instead of the gravity command.
    """

    def __init__(self, node, answer=True, tamper=None):
        self.node = node
        self.answer = answer
        self.tamper = tamper
        self.model = RobotModel.from_urdf(SI_URDF)
        self.states, self.clocks, self.cranks, self.diagnostics = [], [], [], []
        self.publisher = node.create_publisher(JointState, '/joint_commands', QOS)
        node.create_subscription(JointState, '/joint_states', self._on_state, QOS)
        node.create_subscription(JointState, '/crank/joint_states', self.cranks.append, QOS)
        self.grip_wrenches = []
        node.create_subscription(WrenchStamped, '/crank/grip_wrench', self.grip_wrenches.append,
                                 QOS)
        node.create_subscription(Clock, '/clock', lambda m: self.clocks.append(
            stamp_ns(m.clock)), QOS)
        node.create_subscription(diagnostic_msgs.DiagnosticArray, '/diagnostics',
                                 self.diagnostics.append, QOS)

    def gravity_command(self, message):
        """The gravity torque at the message's positions, by name in reversed order, its stamp."""
        index = {name: i for i, name in enumerate(message.name)}
        q = np.array([message.position[index[name]] for name in self.model.joint_names])
        torque = self.model.gravity(q)
        names = list(reversed(self.model.joint_names))
        command = JointState(name=names, effort=[float(torque[self.model.joint_names.index(n)])
                                                 for n in names])
        command.header.stamp = message.header.stamp
        return command

    def _on_state(self, message):
        self.states.append(message)
        if not self.answer:
            return
        deadline = time.monotonic() + START_TIMEOUT_S
        while self.publisher.get_subscription_count() < 1:
            assert time.monotonic() < deadline, 'bridge never subscribed to /joint_commands'
            time.sleep(0.005)
        k = stamp_ns(message.header.stamp) // PERIOD_NS
        commands = [self.gravity_command(message)]
        if self.tamper is not None:
            commands = self.tamper(k, message, commands[0])
        for command in commands:
            self.publisher.publish(command)

    def positions(self):
        """Published positions, one list per state."""
        return [list(m.position) for m in self.states]

    def last_values(self):
        """Key/values of the last diagnostics report."""
        status = self.diagnostics[-1].status[0]
        return {kv.key: kv.value for kv in status.values}


def spin_until(executor, condition, process, timeout_s, what):
    """Spin until ``condition()``; fail if the bridge exits first or the timeout passes."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if process.poll() is not None:
            raise AssertionError(f'bridge exited ({process.returncode}) before {what}: '
                                 f'{finish(process)[1]}')
        assert time.monotonic() < deadline, f'timed out waiting for {what}'
        executor.spin_once(timeout_sec=0.02)


def run_many(tmp_path, runs):
    """Run bridges with a finite ``duration_s`` side by side to their ends.

    Args:
        tmp_path: Directory for the bridges' stderr.
        runs: List of (domain id, parameters, stand-in keyword arguments).

    Returns:
        list: (stand-in, exit code, stderr) per run.
    """
    processes = [start_bridge(tmp_path, domain_id, *params) for domain_id, params, _ in runs]
    results = []
    stop = threading.Event()
    try:
        with contextlib.ExitStack() as stack:
            nodes = [stack.enter_context(ros_node(domain_id)) for domain_id, _, _ in runs]
            servos = [ServoStandIn(node, **kwargs) for (node, _), (_, _, kwargs)
                      in zip(nodes, runs)]
            threads = [threading.Thread(target=spin_while, args=(executor, stop), daemon=True)
                       for _, executor in nodes]
            for thread in threads:
                thread.start()
            stack.callback(join_all, threads, stop)
            deadline = time.monotonic() + RUN_TIMEOUT_S
            while any(process.poll() is None for process in processes):
                assert time.monotonic() < deadline, 'a bridge did not finish its duration'
                time.sleep(0.02)
            idle_until = time.monotonic() + 0.3
            counts = None
            while time.monotonic() < idle_until:  # let the spinners take what is still queued
                time.sleep(0.02)
                now = [(len(s.states), len(s.clocks), len(s.diagnostics)) for s in servos]
                if now != counts:
                    counts, idle_until = now, time.monotonic() + 0.3
    finally:
        for process in processes:
            results.append(finish(process))
    return [(servo, code, stderr) for servo, (code, stderr) in zip(servos, results)]


def spin_while(executor, stop):
    """Spin ``executor`` until ``stop`` is set (a spinner thread)."""
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.02)


def join_all(threads, stop):
    """Stop and join the spinner threads."""
    stop.set()
    for thread in threads:
        thread.join(timeout=EXIT_TIMEOUT_S)


def run_to_end(tmp_path, domain_id, params, **kwargs):
    """Run one bridge with a finite ``duration_s`` to its end; return (stand-in, code, stderr)."""
    return run_many(tmp_path, [(domain_id, params, kwargs)])[0]


def lockstep_params(duration_s, *extra):
    """Parameters of a lock-stepped S.I run from Q0."""
    return ['initial_positions:=' + str(Q0), f'duration_s:={duration_s}',
            'lockstep:=true', *extra]


STALE_STEP = 50
TRUNCATED_STEP = 55
REJECTED_STEP = 60


def tamper_stale_and_rejected(k, message, command):
    """At STALE_STEP a huge command stamped for step k - 1 first; at REJECTED_STEP only junk.

    At TRUNCATED_STEP, first the command's serialization cut inside its efforts (raw bytes).
    """
    if k == TRUNCATED_STEP:
        data = serialize_message(command)
        return [data[:len(data) - 16], command]
    if k == STALE_STEP:
        stale = JointState(name=list(command.name), effort=[100.0] * len(command.name))
        stale.header.stamp.sec, stale.header.stamp.nanosec = stamp_parts((k - 1) * PERIOD_NS)
        return [stale, command]
    if k == REJECTED_STEP:
        junk = JointState(name=['no_such_joint'] + list(command.name[1:]),
                          effort=list(command.effort))
        junk.header.stamp = command.header.stamp
        return [junk]
    return [command]


@pytest.fixture(scope='module')
def held_runs(tmp_path_factory):
    """Two identical 200-step lock-step runs, ideal devices, gravity-compensating servo."""
    tmp_path = tmp_path_factory.mktemp('held')
    params = lockstep_params(0.2, 'lockstep_timeout_s:=10.0', 'diagnostics_period_s:=0.01')
    return run_many(tmp_path, [(domain, params, {'tamper': tamper_stale_and_rejected})
                               for domain in (DOMAINS[0], DOMAINS[1])])


def test_lockstep_holds_the_arm_still(held_runs):
    """Lock-step with gravity compensation: the arm drifts < 1e-6 rad over 200 steps, exit 0."""
    servo, code, stderr = held_runs[0]
    assert code == 0, stderr
    positions = np.array(servo.positions())
    assert len(positions) >= 200
    assert np.max(np.abs(positions - np.array(Q0))) < 1e-6
    values = servo.last_values()
    assert values['missing_commands'] == '0'
    assert int(values['commands_applied']) == 199  # 200 periods, one answered by junk
    assert servo.grip_wrenches == []  # no crank, no grip force topic


def test_lockstep_is_deterministic(held_runs):
    """Two lock-step runs publish bit-identical positions (ideal potentiometers)."""
    first, second = held_runs[0][0], held_runs[1][0]
    count = min(len(first.states), len(second.states))
    assert count >= 200
    assert first.positions()[:count] == second.positions()[:count]


def test_clock_advances_by_exactly_one_period_per_step(held_runs):
    """/clock and state stamps are k·P exactly, consecutive from 0."""
    servo = held_runs[0][0]
    assert servo.clocks[:200] == [k * PERIOD_NS for k in range(200)]
    stamps = [stamp_ns(m.header.stamp) for m in servo.states]
    assert stamps[:200] == [k * PERIOD_NS for k in range(200)]
    assert list(servo.states[0].name) == JOINTS
    assert list(servo.states[0].velocity) == []  # publish_velocity defaults to false


def test_stale_command_is_counted_and_not_applied(held_runs):
    """A command stamped for the previous step is counted stale and never reaches the arm."""
    servo = held_runs[0][0]
    positions = np.array(servo.positions())
    assert np.max(np.abs(positions[STALE_STEP:] - np.array(Q0))) < 1e-6  # 100 N·m not applied
    assert servo.last_values()['stale_commands'] == '1'


def test_diagnostics_status_is_named_node_colon_task(held_runs):
    """Every /diagnostics status is 'bridge: simulation' (diagnostic_updater's convention)."""
    servo = held_runs[0][0]
    names = {status.name for message in servo.diagnostics for status in message.status}
    assert names == {'bridge: simulation'}


def test_rejected_command_is_counted_and_the_policy_applied(held_runs):
    """A command naming an unknown joint is rejected, counted; the policy (gravity) holds."""
    servo = held_runs[0][0]
    values = servo.last_values()
    assert values['rejected_commands'] == '2'  # and the truncated one of TRUNCATED_STEP
    assert values['policy_steps'] == '1'
    assert 'no_such_joint' in values['last_rejection']
    positions = np.array(servo.positions())
    assert np.max(np.abs(positions[REJECTED_STEP:] - np.array(Q0))) < 1e-6


def test_a_truncated_serialized_command_is_rejected_and_the_next_applied(held_runs):
    """Bytes that are no JointState are a rejected command (counted, the reason), no crash.

    They answer no state: the valid command that follows them is applied (no policy step).
    """
    servo = held_runs[0][0]
    reports = [{kv.key: kv.value for kv in message.status[0].values}
               for message in servo.diagnostics]
    [values] = [r for r in reports if r['step'] == str(REJECTED_STEP)]  # before the junk came
    assert values['rejected_commands'] == '1' and values['policy_steps'] == '0'
    assert values['stale_commands'] == '1'
    assert 'joint_commands: not a serialized sensor_msgs/JointState' in values['last_rejection']
    assert int(values['commands_applied']) == REJECTED_STEP


def test_potentiometer_quantisation_and_crank_topic(tmp_path):
    """π/2048 potentiometers give readings on that grid; the crank publishes joint `crank`.

    With the crank the bridge also publishes its grip force on /crank/grip_wrench, stamped
    as the states (without a crank it publishes none).
    """
    devices = ('devices:="{potentiometer: {resolution_rad: %r}, '
               'crank_potentiometer: {resolution_rad: %r}}"' % (RESOLUTION_RAD, RESOLUTION_RAD))
    servo, code, stderr = run_to_end(tmp_path, DOMAINS[2], lockstep_params(
        0.02, devices, 'crank_enabled:=true', 'publish_velocity:=true'))
    assert code == 0, stderr
    assert len(servo.states) >= 20
    positions = np.array(servo.positions())
    steps = positions / RESOLUTION_RAD
    assert np.max(np.abs(steps - np.round(steps))) < 1e-9
    assert not np.array_equal(positions[0], np.array(Q0))
    assert np.max(np.abs(positions[0] - np.array(Q0))) <= RESOLUTION_RAD / 2
    assert all(len(m.velocity) == len(JOINTS) for m in servo.states)
    assert len(servo.cranks) >= 20
    crank = servo.cranks[0]
    assert list(crank.name) == ['crank'] and len(crank.velocity) == 1
    crank_steps = np.array([m.position[0] for m in servo.cranks]) / RESOLUTION_RAD
    assert np.max(np.abs(crank_steps - np.round(crank_steps))) < 1e-9
    state_stamps = {stamp_ns(m.header.stamp) for m in servo.states}
    assert {stamp_ns(m.header.stamp) for m in servo.cranks} <= state_stamps
    # the grip force, stamped as the crank reading of its step, world frame, no moments
    wrenches = {stamp_ns(m.header.stamp): m for m in servo.grip_wrenches}
    assert len(wrenches) >= 20 and set(wrenches) <= state_stamps
    assert {m.header.frame_id for m in wrenches.values()} == {'world'}
    force = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z]
                      for m in wrenches.values()])
    assert np.all(np.isfinite(force)) and np.max(np.abs(force)) > 0.0
    assert all(m.wrench.torque.x == m.wrench.torque.y == m.wrench.torque.z == 0.0
               for m in wrenches.values())


@pytest.fixture(scope='module')
def side_runs(tmp_path_factory):
    """Side by side: lock-step without commands ('gravity', 'zero'); real time with a servo.

    The 'zero' run uses the SingleThreadedExecutor, the others the EventsExecutor.
    """
    tmp_path = tmp_path_factory.mktemp('side')
    missing = [(domain_id, lockstep_params(
        0.005, 'lockstep_timeout_s:=0.05', f'missing_command_policy:={policy}',
        'diagnostics_period_s:=1.0', f'executor:={executor}'), {'answer': False})
        for domain_id, policy, executor in ((DOMAINS[3], 'gravity', 'events'),
                                            (DOMAINS[4], 'zero', 'single'))]
    realtime = (DOMAINS[12], ['initial_positions:=' + str(Q0), 'duration_s:=0.3',
                              'lockstep:=false', 'watchdog_timeout_s:=1.0'], {})
    results = run_many(tmp_path, missing + [realtime])
    return {'gravity': results[0], 'zero': results[1], 'realtime': results[2]}


@pytest.mark.parametrize('policy', ['gravity', 'zero'])
def test_missing_command_applies_the_policy_and_is_counted(side_runs, policy):
    """No command within lockstep_timeout_s: the policy acts and each miss is counted."""
    servo, code, stderr = side_runs[policy]
    assert code == 0, stderr
    values = servo.last_values()
    assert values['missing_commands'] == '5' and values['policy_steps'] == '5'
    assert values['commands_applied'] == '0'
    drift = np.max(np.abs(np.array(servo.positions()[-1]) - np.array(Q0)))
    if policy == 'gravity':
        assert drift < 1e-9  # gravity hold at rest: the safe state
    else:
        assert drift > 1e-6  # zero torque: the arm falls


def test_realtime_holds_the_latest_command(side_runs):
    """Real time with a gravity-compensating servo: its commands are applied, the arm holds."""
    servo, code, stderr = side_runs['realtime']
    assert code == 0, stderr
    values = servo.last_values()
    assert values['mode'] == 'realtime' and int(values['commands_applied']) > 0
    assert 'sim_lag_s' in values
    stamps = [stamp_ns(m.header.stamp) for m in servo.states]
    assert stamps == sorted(set(stamps)) and stamps[-1] == 300 * PERIOD_NS
    positions = np.array(servo.positions())
    assert np.max(np.abs(positions - np.array(Q0))) < 1e-6


def start_realtime(tmp_path, domain_id, *extra):
    """A real-time bridge that does not wait for a servo."""
    return start_bridge(tmp_path, domain_id, 'initial_positions:=' + str(Q0),
                        'lockstep:=false', 'wait_for_servo:=false', *extra)


def test_realtime_watchdog_reports_error_and_holds_the_arm(tmp_path):
    """Real time without commands: the watchdog trips, /diagnostics says ERROR, gravity holds."""
    process = start_realtime(tmp_path, DOMAINS[5], 'watchdog_timeout_s:=0.05')
    try:
        with ros_node(DOMAINS[5]) as (node, executor):
            servo = ServoStandIn(node, answer=False)
            spin_until(executor, lambda: any(
                d.status[0].level == ERROR for d in servo.diagnostics),
                process, START_TIMEOUT_S, 'a watchdog ERROR')
            spin_until(executor, lambda: len(servo.states) > 0, process, START_TIMEOUT_S,
                       'a state')
            error = next(d for d in servo.diagnostics if d.status[0].level == ERROR)
            values = {kv.key: kv.value for kv in error.status[0].values}
            assert values['watchdog'] == 'tripped' and values['watchdog_trips'] == '1'
            drift = np.max(np.abs(np.array(servo.positions()[-1]) - np.array(Q0)))
            assert drift < 1e-9
    finally:
        process.send_signal(signal.SIGTERM)
        code, stderr = finish(process)
    assert code == 0, stderr


SIGNALS = {'SIGINT': (DOMAINS[6], signal.SIGINT), 'SIGTERM': (DOMAINS[7], signal.SIGTERM)}


@pytest.fixture(scope='module')
def signalled(tmp_path_factory):
    """Two stepping real-time bridges, one stopped by SIGINT, one by SIGTERM."""
    tmp_path = tmp_path_factory.mktemp('signals')
    processes = {name: start_realtime(tmp_path, domain_id)
                 for name, (domain_id, _) in SIGNALS.items()}
    try:
        for name, (domain_id, _) in SIGNALS.items():
            with ros_node(domain_id) as (node, executor):
                servo = ServoStandIn(node, answer=False)
                spin_until(executor, lambda: len(servo.clocks) >= 10, processes[name],
                           START_TIMEOUT_S, 'the bridge to step')
    finally:
        for name, (_, signum) in SIGNALS.items():
            processes[name].send_signal(signum)
        results = {name: finish(process) for name, process in processes.items()}
    return results


@pytest.mark.parametrize('name', list(SIGNALS))
def test_signal_stops_cleanly(signalled, name):
    """SIGINT or SIGTERM while stepping: exit status 0 and no traceback."""
    code, stderr = signalled[name]
    assert code == 0, stderr
    assert 'Traceback' not in stderr


BAD_URDF_DIR = '<directory of write_bad_urdfs>'
BAD_PARAMETERS = [
    (DOMAINS[8], 'period_s:=-0.001', 'period_s'),
    (DOMAINS[9], 'missing_command_policy:=explode', 'missing_command_policy'),
    (DOMAINS[10], 'devices:="{potentiometer: {resolution_rad: -1.0}}"',
     'devices.potentiometer.resolution_rad'),
    (DOMAINS[11], 'initial_positions:=[0.0, 1.0]', 'initial_positions'),
    (DOMAINS[13], 'use_sim_time:=true', 'use_sim_time'),
    (DOMAINS[14], f'urdf_path:={BAD_URDF_DIR}/two_roots.urdf', BAD_URDFS['two_roots'][1]),
    (DOMAINS[15], f'urdf_path:={BAD_URDF_DIR}/nan_mass.urdf', BAD_URDFS['nan_mass'][1]),
    (DOMAINS[16], f'urdf_path:={BAD_URDF_DIR}/no_effort_limit.urdf',
     BAD_URDFS['no_effort_limit'][1]),
]


@pytest.fixture(scope='module')
def bad_parameter_runs(tmp_path_factory):
    """Bridges started as many at once as there are CPUs, each with one invalid parameter.

    Eight interpreters importing PyBullet and rclpy at once on two cores took
    longer than EXIT_TIMEOUT_S on a loaded machine; in waves each has its own.
    """
    tmp_path = tmp_path_factory.mktemp('bad')
    write_bad_urdfs(tmp_path)
    wave = max(1, os.cpu_count() or 1)
    results = []
    for first in range(0, len(BAD_PARAMETERS), wave):
        processes = [start_bridge(tmp_path, domain_id, param.replace(BAD_URDF_DIR, str(tmp_path)))
                     for domain_id, param, _ in BAD_PARAMETERS[first:first + wave]]
        results += [finish(process) for process in processes]
    return results


@pytest.mark.parametrize('index', range(len(BAD_PARAMETERS)),
                         ids=[name for _, _, name in BAD_PARAMETERS])
def test_bad_parameter_exits_2_naming_it(bad_parameter_runs, index):
    """An invalid parameter: exit status 2, the parameter's name in stderr, no traceback."""
    code, stderr = bad_parameter_runs[index]
    assert code == 2, stderr
    assert BAD_PARAMETERS[index][2] in stderr
    assert 'Traceback' not in stderr


def test_use_sim_time_set_mid_run_is_refused(tmp_path):
    """Setting use_sim_time on a running bridge fails with a reason; the bridge goes on.

    The bridge is the source of /clock: on sim time its own clock would stop.
    """
    process = start_bridge(tmp_path, DOMAINS[17], 'initial_positions:=' + str(Q0))
    try:
        with ros_node(DOMAINS[17]) as (node, executor):
            client = node.create_client(SetParameters, '/bridge/set_parameters')
            spin_until(executor, client.service_is_ready, process, START_TIMEOUT_S,
                       'the parameter service')
            value = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=True)
            request = SetParameters.Request(parameters=[
                ParameterMessage(name='use_sim_time', value=value)])

            def bridge_runs():
                if process.poll() is not None:
                    raise AssertionError(f'bridge exited ({process.returncode}) before the '
                                         f'answer: {finish(process)[1]}')
            response = call_until_answered(executor, client, request, START_TIMEOUT_S,
                                           check=bridge_runs)
            assert response is not None, 'timed out waiting for the answer'
            result = response.results[0]
            assert not result.successful
            assert 'read-only' in result.reason and 'use_sim_time' in result.reason
            assert process.poll() is None
    finally:
        process.send_signal(signal.SIGTERM)
        code, stderr = finish(process)
    assert code == 0, stderr


LIMIT_NM = 200.0  # every joint of si_4dof.urdf
KICK_STEP, JUNK_STEP, PULL_STEP = 20, 30, 40


def tamper_efforts(huge):
    """At KICK_STEP joint2 gets +E, at JUNK_STEP joint3 NaN, at PULL_STEP joint1 −E.

    E is 1e300 (``huge``) or exactly the URDF limit, 200 N·m.
    """
    effort = 1e300 if huge else LIMIT_NM

    def tamper(k, message, command):
        changes = {KICK_STEP: ('joint2', effort), JUNK_STEP: ('joint3', math.nan),
                   PULL_STEP: ('joint1', -1e3 if huge else -LIMIT_NM)}
        if k in changes:
            name, value = changes[k]
            efforts = list(command.effort)
            efforts[list(command.name).index(name)] = value
            command.effort = efforts
        return [command]

    return tamper


@pytest.fixture(scope='module')
def effort_runs(tmp_path_factory):
    """Side by side, lock-step: efforts beyond the limit, at it; a saturating amplifier."""
    tmp_path = tmp_path_factory.mktemp('efforts')
    params = lockstep_params(0.06, 'lockstep_timeout_s:=10.0', 'diagnostics_period_s:=0.01')
    amplifier = ('devices:="{amplifier: {torque_constant_nm_per_a: 1.0, '
                 'current_limit_a: [50.0, 5.0, 50.0, 50.0]}}"')
    results = run_many(tmp_path, [(DOMAINS[18], params, {'tamper': tamper_efforts(True)}),
                                  (DOMAINS[19], params, {'tamper': tamper_efforts(False)}),
                                  (DOMAINS[20], params + [amplifier], {})])
    return dict(zip(('huge', 'limit', 'amplifier'), results))


def flag_entries(servo, key):
    """Every ``step:flags`` entry of ``key`` over all diagnostics reports, as {step: flags}."""
    entries = {}
    for report in servo.diagnostics:
        for kv in report.status[0].values:
            if kv.key == key:
                for entry in kv.value.split():
                    step, _, flags = entry.partition(':')
                    entries[int(step)] = flags
    return entries


def test_efforts_beyond_the_urdf_limit_are_clamped_to_it_and_counted(effort_runs):
    """1e300 and -1e3 N·m act exactly as ±200 N·m (bit-identical states), counted per step.

    The ideal amplifier has no limit: without the clamp 1e300 N·m reaches the
    physics. Commands at the limit are not counted; WARN names the counter.
    """
    huge, code, stderr = effort_runs['huge']
    assert code == 0, stderr
    at_limit, code, stderr = effort_runs['limit']
    assert code == 0, stderr
    count = min(len(huge.states), len(at_limit.states))
    assert count >= 60
    assert huge.positions()[:count] == at_limit.positions()[:count]
    assert np.all(np.isfinite(huge.positions()))
    assert abs(huge.positions()[KICK_STEP + 5][1] - Q0[1]) > 1e-3  # the kick acted
    values = huge.last_values()
    assert values['effort_limited_steps'] == '2'
    assert flag_entries(huge, 'effort_limited_step_flags') == {KICK_STEP: '0100',
                                                               PULL_STEP: '1000'}
    assert any('effort_limited_steps' in d.status[0].message for d in huge.diagnostics)
    assert at_limit.last_values()['effort_limited_steps'] == '0'
    assert flag_entries(at_limit, 'effort_limited_step_flags') == {}


def test_a_non_finite_effort_goes_to_the_missing_command_policy_and_is_counted(effort_runs):
    """A NaN effort answering a state is rejected (reason kept) and the policy acts, counted."""
    for name in ('huge', 'limit'):
        servo, _, _ = effort_runs[name]
        values = servo.last_values()
        assert values['rejected_commands'] == '1'
        assert 'non-finite' in values['last_rejection']
        assert values['policy_steps'] == '1' and values['missing_commands'] == '0'
        assert int(values['commands_applied']) == 59


def test_amplifier_saturation_is_counted_and_flagged_like_the_effort_limit(effort_runs):
    """A 5 A limit on joint 2 under a 7.9 N·m gravity command: every period flagged, counted."""
    servo, code, stderr = effort_runs['amplifier']
    assert code == 0, stderr
    values = servo.last_values()
    flags = flag_entries(servo, 'amplifier_saturated_steps')
    assert int(values['saturated_steps']) == len(flags) >= 59
    assert set(flags.values()) == {'0100'}
    assert values['effort_limited_steps'] == '0'
