"""The ROS runner end to end: bridge, servo and recorder as processes over loopback DDS.

Three runs, each a module-scoped fixture on its own ``ROS_DOMAIN_ID`` (this
file's ``DOMAINS``, conftest.TEST_DOMAINS) with localhost discovery, are
shared by the tests; others are interrupted, have their recorder paused, or
run two at once on domains the runner picks:

- ``lockstep_run``: fig6_5 shortened to 1 s, through ``run_scenario_ros``;
- ``tuned_run``: fig6_5 for 3 s with a tuner (rclpy, private context)
  between the servo and the bridge that, holding the answer of a planned
  step, sends an invalid then a valid ``W`` through ``AsyncParameterClient``
  and a new target on ``/servo/target``;
- ``realtime_run``: fig6_5 at 500 Hz for 10 s in real time, the nodes
  started as the executables the ament index finds.

Every wait has a timeout; no test asserts a wall-clock duration (the
real-time latency figures are printed and recorded, not asserted).
"""

import collections
import contextlib
import json
import math
import os
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time

from conftest import domain_range, ROOT
from node_processes import ros_node, stop
import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from takegaki_control import cli  # noqa: E402
from takegaki_control.analysis import TimeSeries  # noqa: E402
from takegaki_control.bag import bag_info, read_bag  # noqa: E402
from takegaki_control.errors import ConfigError  # noqa: E402
from takegaki_control.ros.node_runtime import LOCKSTEP_QOS, RELIABLE_QOS  # noqa: E402
from takegaki_control.ros.wire import stamp_ns  # noqa: E402
from takegaki_control.runners import processes, ros_parameters, ros_runner  # noqa: E402
from takegaki_control.runners.bag_replay import (CUSTOM_DATA_SCENARIO,  # noqa: E402
                                                 series_from_bag)
from takegaki_control.runners.domains import DOMAIN_ID_POOL, reserved_domain  # noqa: E402
from takegaki_control.runners.inprocess_runner import run_inprocess  # noqa: E402
from takegaki_control.runners.ros_runner import run_ros, run_scenario_ros  # noqa: E402
from takegaki_control.runners.scenario import Scenario  # noqa: E402
from takegaki_control.task import TaskSpace  # noqa: E402
import yaml  # noqa: E402

pytestmark = pytest.mark.ros

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
FIG6_5 = os.path.join(ROOT, 'config', 'scenarios', 'fig6_5.yaml')
DOMAINS = domain_range(__file__)
(LOCKSTEP_DOMAIN, TUNED_DOMAIN, REALTIME_DOMAIN, INTERRUPT_DOMAIN, PAUSED_DOMAIN,
 IGNORED_SIGINT_DOMAIN, HELD_DOMAIN) = DOMAINS[:7]
WAIT_S = 60.0
OLD_W = [30.0, 30.0, 30.0, 5.0]
NEW_W = [45.0, 40.0, 35.0, 6.0]
BAD_W = [-1.0, 30.0, 30.0, 5.0]
#: Steps k whose answer the tuner holds while it acts, and the target shift (task units).
INVALID_STEP, VALID_STEP, TARGET_STEP = 300, 600, 1000
TARGET_SHIFT = np.array([-0.05, 0.05, 0.03, 0.0])
TUNED_DURATION_S = 3.0
#: Where the tuned run's servo publishes its commands (the tuner forwards them).
TUNER_COMMANDS = '/tuner/joint_commands'


def _scenario_file(tmp_path_factory, name, overrides):
    scenario = Scenario.from_file(FIG6_5).variant(overrides, name=name)
    directory = tmp_path_factory.mktemp(name)
    path = directory / f'{name}.yaml'
    path.write_text(yaml.safe_dump(scenario.raw, sort_keys=False))
    return str(path), directory


@pytest.fixture(scope='module')
def lockstep_run(tmp_path_factory):
    """fig6_5 for 1 s over ROS in lock-step: (scenario, out dir, metrics)."""
    path, directory = _scenario_file(tmp_path_factory, 'fig6_5_short', {'duration_s': 1.0})
    out = str(directory / 'run')
    metrics = run_scenario_ros(path, out, domain_id=LOCKSTEP_DOMAIN)
    return Scenario.from_file(path), out, metrics


def test_lockstep_over_ros_equals_inprocess_sample_by_sample(lockstep_run):
    """Lock-step over ROS = the in-process run: same samples, q within 1e-9 rad, same torques.

    Nothing differs in fact (measured: bit-identical q and torques): the
    states cross DDS as float64, the servo's time t = sec + nanosec 1e-9
    differs from the in-process k P by at most an ulp and the step
    reference and measured velocity do not depend on t, and the bridge's
    ideal EmulatedArm is the in-process runner's plant.
    """
    scenario, out, _ = lockstep_run
    ros = TimeSeries.load(os.path.join(out, 'series.npz'))
    local = run_inprocess(scenario).series
    assert len(ros) == len(local) == scenario.cycles + 1
    np.testing.assert_allclose(ros.t_s, local.t_s, rtol=0.0, atol=1e-12)
    assert np.max(np.abs(ros['q'] - local['q'])) <= 1e-9
    assert np.max(np.abs(ros['torque'] - local['torque'])) <= 1e-9
    np.testing.assert_allclose(ros['y'], local['y'], rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(ros['lyapunov'], local['lyapunov'], rtol=0.0, atol=1e-9)


def test_lockstep_run_records_the_control_path_and_replay_rebuilds_the_rest(lockstep_run):
    """The lock-step bag holds the control path only; bag replay rebuilt the rest.

    One state and one command per cycle, none of the servo's monitoring
    outputs (nobody else listens, so the servo published none); bag replay
    rebuilt them through the core servo, every rebuilt torque equal to its command.
    """
    scenario, out, _ = lockstep_run
    counts = {topic.name: topic.message_count
              for topic in bag_info(os.path.join(out, 'bag')).topics}
    assert counts['/joint_states'] == counts['/joint_commands'] == scenario.cycles + 1
    for topic in ('/servo/task_state', '/servo/reference', '/effort_controller/commands',
                  '/clock'):
        assert topic not in counts, topic
    with open(os.path.join(out, 'metrics.json'), encoding='utf-8') as stream:
        replayed = json.load(stream)['ros']['servo_replay']
    assert replayed == {'cycles': scenario.cycles + 1, 'command_mismatches': 0}


def test_run_leaves_params_logs_scenario_and_metrics(lockstep_run):
    """OUT holds params.yaml (the three nodes' sections), logs, scenario.yaml, metrics, figures."""
    _, out, metrics = lockstep_run
    with open(os.path.join(out, 'params.yaml'), encoding='utf-8') as stream:
        params = yaml.safe_load(stream)
    assert set(params) == {'bridge', 'servo', 'recorder'}
    assert params['servo']['ros__parameters']['use_sim_time'] is True
    recorder = params['recorder']['ros__parameters']
    assert (recorder['use_sim_time'], recorder['log_time']) == (False, 'stamp')  # no /clock
    assert params['bridge']['ros__parameters']['publish_velocity'] is True
    for name in ('bridge', 'servo', 'recorder'):
        assert os.path.isfile(os.path.join(out, 'logs', f'{name}.log'))
    assert os.path.isfile(os.path.join(out, 'scenario.yaml'))
    assert metrics['pass']['passed'] is not None
    assert metrics['runner']['exit_codes'] == {'bridge': 0, 'servo': 0, 'recorder': 0}
    assert metrics['ros']['cycles_without_command'] == 0
    assert metrics['ros']['bridge']['missing_commands'] == 0
    for figure in metrics['figures']:
        assert os.path.isfile(os.path.join(out, figure))


def test_bag_reads_back_with_mcap_and_metadata_is_rosbag2_v9(lockstep_run):
    """Every message decodes with mcap + mcap-ros2-support; counts match metadata.yaml (v9)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    _, out, _ = lockstep_run
    bag = os.path.join(out, 'bag')
    with open(os.path.join(bag, 'metadata.yaml'), encoding='utf-8') as stream:
        document = yaml.safe_load(stream)['rosbag2_bagfile_information']
    assert document['version'] == 9
    assert document['storage_identifier'] == 'mcap'
    for key in ('duration', 'starting_time', 'message_count', 'topics_with_message_count',
                'compression_format', 'compression_mode', 'relative_file_paths', 'files',
                'custom_data', 'ros_distro'):
        assert key in document, key
    expected = {}
    for entry in document['topics_with_message_count']:
        topic = entry['topic_metadata']
        assert set(topic) >= {'name', 'type', 'serialization_format', 'offered_qos_profiles',
                              'type_description_hash'}
        assert topic['serialization_format'] == 'cdr'
        expected[topic['name']] = entry['message_count']
    counts = dict.fromkeys(expected, 0)
    for relative in document['relative_file_paths']:
        with open(os.path.join(bag, relative), 'rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            assert reader.get_header().profile == 'ros2'
            for _, channel, _, decoded in reader.iter_decoded_messages():
                assert decoded is not None
                counts[channel.topic] += 1
    assert counts == expected
    assert sum(counts.values()) == document['message_count']
    for topic in ('/joint_states', '/joint_commands'):
        assert counts[topic] == 1001, topic
    assert document['custom_data'][CUSTOM_DATA_SCENARIO].startswith('name: fig6_5_short')


def test_analyze_reproduces_the_run_metrics(lockstep_run, tmp_path):
    """`takegaki analyze BAG` recomputes metrics.json from the bag alone with the same numbers.

    Everything but the ``runner`` section (process wall times, domain) comes
    from the bag, the scenario included (its custom_data).
    """
    _, out, metrics = lockstep_run
    assert cli.main(['analyze', os.path.join(out, 'bag'), '--out', str(tmp_path)]) in (0, 1)
    with open(tmp_path / 'metrics.json', encoding='utf-8') as stream:
        again = json.load(stream)
    assert set(again) == set(metrics) - {'runner'}
    for key in again:
        assert again[key] == metrics[key], key
    for figure in metrics['figures']:
        assert (tmp_path / figure).is_file()


# -- a tuned run ----------------------------------------------------------------------------

class Tuner(threading.Thread):
    """Between the servo and the bridge: forwards every command, acting first at planned steps.

    The servo's ``joint_commands`` is remapped to ``tuner/joint_commands`` (see
    ``tuned_run``) and this node forwards each command to ``/joint_commands``
    unchanged. The lock-step bridge publishes state k+1 only once the command of
    state k has arrived, so holding command k while acting (a W set, done once the
    servo's parameter service answered; a target, followed by a parameter request
    whose answer comes after the servo took it) makes the action apply from cycle
    k+1 exactly, however slowly any of the processes runs. Runs its own rclpy
    context on the run's domain; results land in attributes.
    """

    def __init__(self, domain_id, target, period_s):
        super().__init__(daemon=True)
        self.domain_id = domain_id
        self.target = [float(v) for v in target]
        self.period_ns = round(period_s * 1e9)
        self.stop = threading.Event()
        self.results = {}
        self.steps = {}
        self.forwarded = 0
        self.initial_w = None
        self.error = None

    def run(self):
        """The thread: forward and tune, keep any error for the test."""
        try:
            with ros_node(self.domain_id, 'tuner') as (node, executor):
                self._tune(node, executor)
        except Exception as error:  # noqa: B902 - reported by the test
            self.error = error

    @staticmethod
    def _wait(executor, future, deadline):
        while not future.done():
            assert time.monotonic() < deadline, 'no answer from the servo parameter services'
            executor.spin_once(timeout_sec=0.01)
        return future.result()

    def _tune(self, node, executor):
        held = collections.deque()
        node.create_subscription(JointState, TUNER_COMMANDS, lambda message: held.append(message),
                                 RELIABLE_QOS)
        forward = node.create_publisher(JointState, '/joint_commands', LOCKSTEP_QOS)
        target_publisher = node.create_publisher(Float64MultiArray, '/servo/target',
                                                 RELIABLE_QOS)
        client = AsyncParameterClient(node, 'servo')
        deadline = time.monotonic() + WAIT_S
        if not client.wait_for_services(timeout_sec=WAIT_S):
            raise AssertionError('the servo parameter services never appeared')
        # The first request can go unanswered (the server's reply writer not yet matched
        # with this client's reader drops the reply): ask again until one is answered.
        while True:
            future = client.get_parameters(['W'])
            retry = min(deadline, time.monotonic() + 1.0)
            while not future.done() and time.monotonic() < retry:
                executor.spin_once(timeout_sec=0.01)
            if future.done():
                break
            assert time.monotonic() < deadline, 'no answer from the servo parameter services'
        self.initial_w = list(future.result().values[0].double_array_value)
        # Servo and recorder hear the target; bridge and recorder the forwarded commands.
        while (target_publisher.get_subscription_count() < 2
               or forward.get_subscription_count() < 2):
            assert time.monotonic() < deadline, 'target or commands never matched'
            executor.spin_once(timeout_sec=0.02)
        # The bridge waits for this subscription before it steps (tuned_run).
        node.create_subscription(JointState, '/joint_states', lambda message: None,
                                 QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
        plan = {INVALID_STEP: 'invalid', VALID_STEP: 'valid', TARGET_STEP: 'target'}
        while not self.stop.is_set():
            executor.spin_once(timeout_sec=0.05)
            while held:
                command = held.popleft()
                step = round(stamp_ns(command.header.stamp) / self.period_ns)
                name = plan.pop(step, None)
                if name is not None:
                    self._act(name, client, target_publisher, executor)
                    self.steps[name] = step
                forward.publish(command)
                self.forwarded += 1

    def _act(self, name, client, target_publisher, executor):
        deadline = time.monotonic() + WAIT_S
        if name == 'target':
            # The servo takes the target before the request that follows it (its executor
            # handles what arrived in order, subscriptions before services), so once the
            # answer is here the target is set.
            target_publisher.publish(Float64MultiArray(data=self.target))
            self._wait(executor, client.get_parameters(['W']), deadline)
            return
        w = BAD_W if name == 'invalid' else NEW_W
        future = client.set_parameters([Parameter('W', value=w)])
        self.results[name] = self._wait(executor, future, deadline).results[0]


@pytest.fixture(scope='module')
def tuned_run(tmp_path_factory):
    """fig6_5 for 3 s in lock-step with gain changes and a new target: (scenario, out, tuner).

    The tuner sits between the servo (its commands remapped to the tuner) and
    the bridge, and the bridge waits for the tuner's /joint_states subscription too.
    """
    scenario = Scenario.from_file(FIG6_5).variant({'duration_s': TUNED_DURATION_S},
                                                  name='fig6_5_tuned')
    y0 = TaskSpace.from_spec(scenario.model, scenario.servo.system).evaluate(
        scenario.model.kinematics(scenario.initial_positions))[0]
    target = y0 + scenario.servo.reference.delta + TARGET_SHIFT
    tuner = Tuner(TUNED_DOMAIN, target, scenario.period_s)
    tuner.start()
    out = str(tmp_path_factory.mktemp('tuned'))
    bridge_parameters, node_command = ros_parameters.bridge_parameters, ros_runner.node_command

    def waiting_for_the_tuner(*args, **kwargs):
        parameters = bridge_parameters(*args, **kwargs)
        parameters['wait_for_subscribers'] += 1  # the tuner's /joint_states
        return parameters

    def commanding_the_tuner(name, *args, **kwargs):
        command = node_command(name, *args, **kwargs)
        if name == 'servo':
            command += ['--ros-args', '-r', f'joint_commands:={TUNER_COMMANDS}', '--']
        return command

    try:
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(ros_parameters, 'bridge_parameters', waiting_for_the_tuner)
            patch.setattr(ros_runner, 'node_command', commanding_the_tuner)
            result = run_ros(scenario, out, domain_id=TUNED_DOMAIN)
    except processes.RosRunError as error:
        raise AssertionError(f'tuner: {tuner.error!r}') from error
    finally:
        tuner.stop.set()
        tuner.join(timeout=WAIT_S)
    assert tuner.error is None, tuner.error
    return scenario, result, tuner


def _tuned_series(tuned_run):
    """The tuned run's series, checked to hold every cycle k at row k (t = k P)."""
    scenario, result, tuner = tuned_run
    series = series_from_bag(result.bag_dir, scenario)
    assert len(series) == scenario.cycles + 1 == tuner.forwarded
    np.testing.assert_allclose(series.t_s, np.arange(len(series)) * scenario.period_s,
                               rtol=0.0, atol=1e-12)
    assert tuner.steps == {'invalid': INVALID_STEP, 'valid': VALID_STEP, 'target': TARGET_STEP}
    return series


def _law_torques(scenario, series, w):
    """Torques of (3-19)/(4-3) with stiffness ``w`` on the recorded samples (no clamping hit)."""
    model = scenario.model
    gains = scenario.servo.gains
    task = TaskSpace.from_spec(model, scenario.servo.system)
    W = np.diag(w)
    torques = []
    for q, q_dot, y_ref, y_ref_dot in zip(series['q'], series['q_dot'], series['y_ref'],
                                          series['y_ref_dot']):
        kinematics = model.kinematics(q)
        y, jacobian = task.evaluate(kinematics)
        force = W @ (y - y_ref) + gains.Q2 @ (jacobian @ q_dot - y_ref_dot)
        torques.append(kinematics.gravity() - jacobian.T @ force - gains.Q1 @ q_dot)
    return np.array(torques)


def _parameter_events(bag_dir):
    events = []
    for _, _, message in read_bag(bag_dir, topics=['/parameter_events']):
        for parameter in message.changed_parameters:
            if message.node == '/servo' and parameter.name == 'W':
                events.append((stamp_ns(message.stamp), list(parameter.value.double_array_value)))
    return events


def test_tuned_run_holds_every_cycle_and_acts_at_the_planned_steps(tuned_run):
    """The tuned run's bag holds every cycle k at t = k P, and the tuner acted at its steps."""
    scenario, result, tuner = tuned_run
    _tuned_series(tuned_run)
    counts = {topic.name: topic.message_count for topic in bag_info(result.bag_dir).topics}
    for topic in ('/joint_states', '/joint_commands'):
        assert counts[topic] == scenario.cycles + 1, topic


def test_invalid_gain_change_is_rejected_and_the_old_gains_run_on(tuned_run):
    """An invalid W is refused with its reason; the torques keep following the old W.

    Every cycle up to the valid set, those after the refusal included, follows the old W.
    """
    scenario, result, tuner = tuned_run
    rejected = tuner.results['invalid']
    assert tuner.initial_w == OLD_W
    assert not rejected.successful
    assert rejected.reason.startswith('W:') and 'positive semi-definite' in rejected.reason
    series = _tuned_series(tuned_run)
    old = _law_torques(scenario, series, OLD_W)
    last_old = VALID_STEP + 1
    np.testing.assert_allclose(series['torque'][:last_old], old[:last_old], rtol=0.0, atol=1e-9)
    assert all(w != BAD_W for _, w in _parameter_events(result.bag_dir))


def test_gain_change_takes_effect_at_the_next_cycle_and_is_in_the_bag(tuned_run):
    """A W set mid-run drives the torque from the first cycle after the set, as the bag shows.

    The set is made while the answer to state VALID_STEP is held: the recorded
    torques follow the old W up to that cycle and the new W from the next on;
    the /parameter_events of the set is stamped (servo's sim clock) between
    those two cycles, the servo's ``parameters`` status names that state, and
    the replayed potential energy uses the new W from the next cycle on.
    """
    scenario, result, tuner = tuned_run
    assert tuner.results['valid'].successful
    series = _tuned_series(tuned_run)
    old = _law_torques(scenario, series, OLD_W)
    new = _law_torques(scenario, series, NEW_W)
    torque = series['torque']
    matches_old = np.all(np.abs(torque - old) <= 1e-9, axis=1)
    matches_new = np.all(np.abs(torque - new) <= 1e-9, axis=1)
    first_new = VALID_STEP + 1
    assert np.all(matches_old[:first_new]) and not np.any(matches_new[:first_new])
    assert np.all(matches_new[first_new:])
    events = _parameter_events(result.bag_dir)
    assert [w for _, w in events] == [NEW_W]
    event_s = events[0][0] * 1e-9
    assert series.t_s[first_new - 1] - 1e-12 <= event_s <= series.t_s[first_new] + 1e-12
    error = series['error']
    for k, w in ((first_new - 1, OLD_W), (first_new, NEW_W)):
        assert series['potential_energy'][k] == pytest.approx(
            0.5 * float(error[k] @ np.diag(w) @ error[k]), rel=1e-12, abs=1e-15)
    changes = series.metadata['ros']['parameter_changes']
    assert [change['parameters'] for change in changes] == [{'W': NEW_W}]
    assert changes[0]['applies_after_t_s'] == pytest.approx(series.t_s[VALID_STEP], abs=1e-12)


def test_new_target_mid_run_is_tracked(tuned_run):
    """A target sent on /servo/target is the reference from the next cycle on; the hand follows.

    The target is sent while the answer to state TARGET_STEP is held: the
    reference is the old one up to that cycle and exactly the target after it.
    """
    scenario, result, tuner = tuned_run
    series = _tuned_series(tuned_run)
    target = np.array(tuner.target)
    after = slice(TARGET_STEP + 1, None)
    y_ref = series['y_ref']
    np.testing.assert_allclose(y_ref[after], np.broadcast_to(target, y_ref[after].shape),
                               rtol=0.0, atol=1e-12)
    assert np.all(np.abs(y_ref[:TARGET_STEP + 1] - target).max(axis=1) > 0.02)
    jump = np.linalg.norm(series['y'][TARGET_STEP + 1] - target)
    final = np.linalg.norm(series['y'][-1] - target)
    assert jump > 0.04 and final < 0.1 * jump
    assert any(True for _ in read_bag(result.bag_dir, topics=['/servo/target']))


# -- real time, the executables of the ament index -------------------------------------------

def _installed():
    from importlib import metadata
    try:
        metadata.distribution('takegaki_control')
    except metadata.PackageNotFoundError:
        return False
    return os.path.isfile(os.path.join(sys.prefix, 'lib', 'takegaki_control', 'servo'))


@pytest.fixture(scope='module')
def realtime_run(tmp_path_factory):
    """fig6_5 at 500 Hz for 10 s in real time, nodes started from <prefix>/lib/takegaki_control."""
    if not _installed():
        pytest.skip('package not installed in this venv; scripts/test.sh installs it')
    path, directory = _scenario_file(tmp_path_factory, 'fig6_5_rt500', {
        'duration_s': 10.0, 'period_s': 0.002, 'physics_step_s': 0.001})
    out = str(directory / 'run')
    previous = os.environ.get('AMENT_PREFIX_PATH')
    os.environ['AMENT_PREFIX_PATH'] = sys.prefix
    try:
        scenario = Scenario.from_file(path)
        result = run_ros(scenario, out, realtime=True, domain_id=REALTIME_DOMAIN,
                         launcher='ament')
    finally:
        if previous is None:
            os.environ.pop('AMENT_PREFIX_PATH', None)
        else:
            os.environ['AMENT_PREFIX_PATH'] = previous
    from takegaki_control.runners.bag_replay import write_bag_outputs
    metrics = write_bag_outputs(result.bag_dir, out, scenario=scenario)
    return scenario, result, metrics


def test_ament_executables_start_and_answer_on_their_topics(realtime_run):
    """lib/takegaki_control/{bridge,servo,recorder}: states and answers echoing them, recorded.

    Every answer carries the stamp of a state the bridge sent: one of its steps
    k·P within the run. In real time the recorder (nice 10, keep-last readers) may
    miss a state the servo answered on a loaded machine (1 run in 20 with two
    more suites running beside it), so answers are checked against the bridge's
    step grid, not against the states the bag happens to hold.
    """
    scenario, result, _ = realtime_run
    for name in ('bridge', 'servo', 'recorder'):
        assert result.exit_codes[name] == 0
    with open(os.path.join(os.path.dirname(result.params_path), 'logs', 'servo.log'),
              encoding='utf-8') as stream:
        assert 'servo ready' in stream.read()
    states, commands = set(), []
    for topic, _, message in read_bag(result.bag_dir, topics=['/joint_states',
                                                              '/joint_commands']):
        (states.add if topic == '/joint_states' else commands.append)(
            stamp_ns(message.header.stamp))
    assert states and commands
    period_ns = round(scenario.period_s * 1e9)
    off_grid = [c for c in set(commands)
                if c % period_ns or not 0 <= c <= scenario.cycles * period_ns]
    assert not off_grid, off_grid
    unrecorded = set(commands) - states
    print(f'answers whose state the bag lacks: {len(unrecorded)} of {len(set(commands))}')
    assert len(unrecorded) < len(set(commands) & states)


def test_realtime_nodes_take_or_decline_the_realtime_settings(realtime_run):
    """A real-time run asks bridge and servo for SCHED_FIFO 50, polling idle CPUs, a CPU each.

    Each node logs that it took each setting, or why it may not; with two
    CPUs or more the bridge runs on the second-last allowed CPU and the servo
    on the last. The recorder is asked for none of it.
    """
    _, result, _ = realtime_run
    logs = {}
    for name in ('bridge', 'servo', 'recorder'):
        with open(os.path.join(os.path.dirname(result.params_path), 'logs', f'{name}.log'),
                  encoding='utf-8') as stream:
            logs[name] = stream.read()
    for name in ('bridge', 'servo'):
        assert ('realtime_priority: every thread under SCHED_FIFO at 50' in logs[name]
                or 'realtime_priority: SCHED_FIFO priority 50 not permitted' in logs[name])
        assert ('cpu_dma_latency_us: idle CPUs wake within 0 us' in logs[name]
                or 'cpu_dma_latency_us: cannot ' in logs[name])
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) >= 2:
        assert f'cpu_affinity: every thread on CPU(s) [{cpus[-2]}]' in logs['bridge']
        assert f'cpu_affinity: every thread on CPU(s) [{cpus[-1]}]' in logs['servo']
    for setting in ('realtime_priority', 'cpu_dma_latency_us', 'cpu_affinity'):
        assert setting not in logs['recorder']


def test_realtime_500hz_records_latency_statistics(realtime_run):
    """Real time at 500 Hz for 10 s completes; latency p50/p99/max are in /diagnostics and metrics.

    The figures are recorded (printed, metrics.json), not asserted: they are wall-clock times.
    """
    scenario, result, metrics = realtime_run
    assert bag_info(result.bag_dir).custom_data['takegaki_control.mode'] == 'realtime'
    bridge = metrics['ros']['bridge']
    assert bridge['step'] == scenario.cycles
    reported = []
    for _, _, message in read_bag(result.bag_dir, topics=['/diagnostics']):
        for status in message.status:
            values = {kv.key: kv.value for kv in status.values}
            if status.name == 'bridge: simulation' and 'latency_p99_ms' in values:
                reported.append([float(values[f'latency_{p}_ms']) for p in ('p50', 'p99', 'max')])
    assert reported and np.all(np.isfinite(reported))
    cycle = metrics['run']['cycle']
    assert all(cycle[key] is not None and math.isfinite(cycle[key])
               for key in ('p50_s', 'p99_s', 'max_s'))
    assert metrics['run']['missed_cycles'] is not None
    run = metrics['run']
    print(f'\nreal time 500 Hz, 10 s: state->command latency p50 {1e3 * cycle["p50_s"]:.3f} ms, '
          f'p99 {1e3 * cycle["p99_s"]:.3f} ms, max {1e3 * cycle["max_s"]:.3f} ms; '
          f'{run["missed_cycles"]} of {metrics["ros"]["cycles_recorded"]} cycles over 2 ms; '
          f'bridge {bridge}')


# -- Ctrl-C ---------------------------------------------------------------------------------

def _processes_on_domain(domain_id):
    """Pids of the processes of this network namespace with ROS_DOMAIN_ID=domain_id.

    Only this namespace's: the same test run at the same time under another
    ``tools/isolated`` namespace (another checkout) uses the same domain, and its
    nodes are neither this run's to pause nor to wait for.
    """
    wanted = f'ROS_DOMAIN_ID={domain_id}'.encode()
    network = os.readlink('/proc/self/ns/net')
    found = []
    for entry in os.listdir('/proc'):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            if os.readlink(f'/proc/{entry}/ns/net') != network:
                continue
            with open(f'/proc/{entry}/environ', 'rb') as stream:
                if wanted in stream.read().split(b'\0'):
                    found.append(int(entry))
        except OSError:
            continue
    return found


@pytest.mark.skipif(not os.path.isdir('/proc'), reason='needs /proc to find the nodes')
def test_ctrl_c_stops_every_node_and_finalises_the_bag(tmp_path_factory):
    """SIGINT to `takegaki run` mid-run: exit 130, no node left, a finalised, readable bag."""
    path, directory = _scenario_file(tmp_path_factory, 'fig6_5_interrupted',
                                     {'duration_s': 60.0})
    out = directory / 'run'
    environment = dict(os.environ, PYTHONPATH=ROOT, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    environment.pop('ROS_DOMAIN_ID', None)
    runner = subprocess.Popen(
        [sys.executable, '-m', 'takegaki_control.cli', 'run', path, '--out', str(out),
         '--domain-id', str(INTERRUPT_DOMAIN)], env=environment, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + WAIT_S
        bridge_log = out / 'logs' / 'bridge.log'
        while not (bridge_log.is_file() and 'stepping' in bridge_log.read_text()):
            assert runner.poll() is None, runner.communicate()
            assert time.monotonic() < deadline, 'the run never started stepping'
            time.sleep(0.1)
        time.sleep(1.0)
        runner.send_signal(signal.SIGINT)
        _, stderr = runner.communicate(timeout=WAIT_S)
    finally:
        stop(runner)
    _assert_interrupted_cleanly(runner, stderr, out, INTERRUPT_DOMAIN)


def _assert_interrupted_cleanly(runner, stderr, out, domain_id):
    """Exit 130 saying so, no node left on ``domain_id`` within 10 s, a readable bag in out."""
    assert runner.returncode == 130, stderr
    assert 'interrupted' in stderr
    deadline = time.monotonic() + 10.0
    while _processes_on_domain(domain_id):
        assert time.monotonic() < deadline, _processes_on_domain(domain_id)
        time.sleep(0.1)
    assert (out / 'bag' / 'metadata.yaml').is_file()
    assert bag_info(out / 'bag').message_count > 0
    assert sum(1 for _ in read_bag(out / 'bag', topics=['/joint_states'])) > 0


def _node_pid(domain_id, module):
    """Pid of the node process running ``python -m module`` on ``domain_id``, or None."""
    for pid in _processes_on_domain(domain_id):
        try:
            with open(f'/proc/{pid}/cmdline', 'rb') as stream:
                if module.encode() in stream.read().split(b'\0'):
                    return pid
        except OSError:
            continue
    return None


def _wait_for_stepping(out, deadline, runner=None):
    """Wait until the bridge of the run in ``out`` logged 'stepping'; False on timeout."""
    bridge_log = out / 'logs' / 'bridge.log'
    while not (bridge_log.is_file() and 'stepping' in bridge_log.read_text()):
        if runner is not None:
            assert runner.poll() is None, runner.communicate()
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def _shared_memory_ports(domain_id):
    """The Fast DDS shared-memory port segments the node processes on ``domain_id`` map."""
    ports = set()
    for pid in _processes_on_domain(domain_id):
        try:
            with open(f'/proc/{pid}/maps', encoding='utf-8', errors='replace') as stream:
                ports.update(line.split()[-1] for line in stream if '/fastrtps_port' in line)
        except OSError:
            continue
    return ports


PAUSE_S = 2.0


@pytest.mark.skipif(not os.path.isdir('/proc'), reason='needs /proc to find the recorder')
def test_a_paused_recorder_loses_no_cycle(tmp_path_factory):
    """The recorder stopped (SIGSTOP) for 2 s once stepping starts: its bag still has every cycle.

    The lock-step writers keep every sample until the recorder acknowledged
    it, and bridge and servo wait for those acknowledgements before they
    exit; with the former keep-last-10 writers such a run kept 519 of 2001.
    No node maps a Fast DDS shared-memory port: over shared memory the
    writers regenerated the frozen recorder's port, and about 1 run in 10 a
    writer process was left pushing into a segment nobody listened to (its
    writers delivered only what came before the pause).
    """
    scenario = Scenario.from_file(FIG6_5).variant({'duration_s': 2.0}, name='fig6_5_paused')
    out = tmp_path_factory.mktemp('paused') / 'run'
    paused = []
    shared_memory_ports = set()

    def pause():
        if not _wait_for_stepping(out, time.monotonic() + WAIT_S):
            return
        pid = _node_pid(PAUSED_DOMAIN, processes.NODE_MODULES['recorder'])
        if pid is None:
            return
        os.kill(pid, signal.SIGSTOP)
        try:
            paused.append(pid)
            shared_memory_ports.update(_shared_memory_ports(PAUSED_DOMAIN))
            time.sleep(PAUSE_S)
        finally:
            os.kill(pid, signal.SIGCONT)

    thread = threading.Thread(target=pause, daemon=True)
    thread.start()
    result = run_ros(scenario, str(out), domain_id=PAUSED_DOMAIN)
    thread.join(timeout=WAIT_S)
    assert paused, 'the recorder was never paused'
    assert not shared_memory_ports, shared_memory_ports
    counts = {topic.name: topic.message_count for topic in bag_info(result.bag_dir).topics}
    for topic in ('/joint_states', '/joint_commands'):
        assert counts[topic] == scenario.cycles + 1, (topic, counts)
    series = series_from_bag(result.bag_dir, scenario)
    assert np.all(np.isfinite(series['torque'])) and np.all(np.isfinite(series['q']))


# -- domains ----------------------------------------------------------------------------------

def _bound_port(domain_id):
    """A socket holding ``domain_id`` as another process's domain_coordinator would, or None."""
    from domain_coordinator.impl import PORT_BASE
    holder = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        holder.bind(('', PORT_BASE + domain_id))
    except OSError:
        holder.close()
        return None
    return holder


def test_nodes_get_the_loopback_udp_profile_unless_the_environment_names_one(
        tmp_path, monkeypatch):
    """The nodes' environment names the written Fast DDS profile: UDPv4 127.0.0.1 only."""
    import xml.etree.ElementTree as ElementTree
    path = processes.write_fastdds_profile(str(tmp_path / 'fastdds.xml'))
    namespace = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    participant = ElementTree.parse(path).getroot().find('f:participant', namespace)
    assert participant.get('is_default_profile') == 'true'
    locators = participant.findall('f:rtps/f:defaultUnicastLocatorList/f:locator/*', namespace)
    assert [(locator.tag.split('}')[1], locator.findtext('f:address', namespaces=namespace))
            for locator in locators] == [('udpv4', '127.0.0.1')]
    monkeypatch.delenv(processes.FASTDDS_PROFILE_VARIABLE, raising=False)
    environment = processes.node_environment(LOCKSTEP_DOMAIN, fastdds_profile=path)
    assert environment[processes.FASTDDS_PROFILE_VARIABLE] == os.path.abspath(path)
    monkeypatch.setenv(processes.FASTDDS_PROFILE_VARIABLE, '/etc/own.xml')
    environment = processes.node_environment(LOCKSTEP_DOMAIN, fastdds_profile=path)
    assert environment[processes.FASTDDS_PROFILE_VARIABLE] == '/etc/own.xml'


def test_a_run_skips_a_domain_held_elsewhere_and_refuses_to_share_it():
    """With a pool domain held by another process: a run takes another; naming it is refused."""
    holders = []
    try:
        for domain_id in DOMAIN_ID_POOL:
            holder = _bound_port(domain_id)
            if holder is not None:
                held = domain_id
                holders.append(holder)
                break
        assert holders, 'no domain of the pool is free here'
        with reserved_domain() as picked:
            assert picked != held and picked in DOMAIN_ID_POOL
            with reserved_domain(picked) as again:  # a comparison run: the same
                assert again == picked
        with pytest.raises(ConfigError) as refused:
            with reserved_domain(held):
                pass
        assert refused.value.field == 'domain_id' and 'held by another run' in str(refused.value)
        for domain_id in DOMAIN_ID_POOL:
            holder = _bound_port(domain_id)
            if holder is not None:
                holders.append(holder)
        with pytest.raises(ConfigError) as exhausted:
            with reserved_domain():
                pass
        assert exhausted.value.field == 'domain_id' and 'every domain' in str(exhausted.value)
    finally:
        for holder in holders:
            holder.close()


@pytest.mark.parametrize('out_of_range', ['102', '230', '-1'])
def test_run_rejects_a_domain_outside_0_101(out_of_range, tmp_path, capsys):
    """`takegaki run --domain-id N` outside 0-101: exit 2, the reason names --domain-id.

    (Refused before any process starts: these values never reach DDS.)
    """
    assert cli.main(['run', FIG6_5, '--out', str(tmp_path / 'run'),
                     '--domain-id', out_of_range]) == 2
    message = capsys.readouterr().err
    assert '--domain-id' in message and '0-101' in message
    assert not (tmp_path / 'run').exists()


def _cli_environment():
    environment = dict(os.environ, PYTHONPATH=ROOT, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    environment.pop('ROS_DOMAIN_ID', None)
    return environment


def test_two_runs_started_at_once_both_finish_with_their_own_bags(tmp_path_factory):
    """Two `takegaki run` started together, no --domain-id: two pool domains, two correct bags.

    Each bag holds its own run only: sample by sample the in-process run of
    the scenario (a run that heard the other's bridge or servo would not be).
    """
    path, directory = _scenario_file(tmp_path_factory, 'fig6_5_twice', {'duration_s': 0.5})
    outs = [directory / f'run{index}' for index in range(2)]
    runners = [subprocess.Popen([sys.executable, '-m', 'takegaki_control.cli', 'run', path,
                                 '--out', str(out)], env=_cli_environment(),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
               for out in outs]
    try:
        outputs = [runner.communicate(timeout=2 * WAIT_S) for runner in runners]
    finally:
        for runner in runners:
            stop(runner)
    for runner, (_, stderr) in zip(runners, outputs):
        assert runner.returncode in (0, 1), stderr  # 1: a pass criterion failed
    domains = []
    for out in outs:
        with open(out / 'metrics.json', encoding='utf-8') as stream:
            domains.append(json.load(stream)['runner']['domain_id'])
    assert len(set(domains)) == 2 and set(domains) <= set(DOMAIN_ID_POOL)
    local = run_inprocess(Scenario.from_file(path)).series
    for out in outs:
        ros = TimeSeries.load(os.path.join(out, 'series.npz'))
        assert len(ros) == len(local)
        assert np.max(np.abs(ros['q'] - local['q'])) <= 1e-9
        assert np.max(np.abs(ros['torque'] - local['torque'])) <= 1e-9


# -- SIGINT in the background of a script ----------------------------------------------------

@pytest.mark.skipif(shutil.which('bash') is None or not os.path.isdir('/proc'),
                    reason='needs bash and /proc')
def test_sigint_stops_a_run_started_in_the_background_of_a_script(tmp_path_factory):
    """`takegaki run ... &` in a non-interactive shell ignores SIGINT; it still stops on it.

    Exit 130, no node left on its domain, and a finalised (metadata.yaml), readable bag.
    """
    # Read the child's dispositions once it has exec'd sleep: before that, bash may not
    # have set SIG_IGN yet in the forked child (a loaded machine showed SigIgn 0).
    probe = subprocess.run(['bash', '-c', 'sleep 30 & pid=$!; '
                            'until [ "$(cat /proc/$pid/comm)" = sleep ]; do :; done; '
                            'cat /proc/$pid/status; kill $pid'],
                           capture_output=True, text=True, timeout=WAIT_S)
    ignored = next(line for line in probe.stdout.splitlines() if line.startswith('SigIgn:'))
    assert int(ignored.split()[1], 16) >> (signal.SIGINT - 1) & 1, 'premise: SIGINT ignored'
    path, directory = _scenario_file(tmp_path_factory, 'fig6_5_background',
                                     {'duration_s': 60.0})
    out = directory / 'run'
    command = shlex.join([sys.executable, '-m', 'takegaki_control.cli', 'run', path, '--out',
                          str(out), '--domain-id', str(IGNORED_SIGINT_DOMAIN)])
    shell = subprocess.Popen(['bash', '-c', f'{command} & echo $!; wait $!'],
                             env=_cli_environment(), stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    pid = None
    try:
        pid = int(shell.stdout.readline())
        assert _wait_for_stepping(out, time.monotonic() + WAIT_S, shell), 'never stepped'
        os.kill(pid, signal.SIGINT)
        _, stderr = shell.communicate(timeout=WAIT_S)
    finally:
        if shell.poll() is None:
            with contextlib.suppress(ProcessLookupError, TypeError):
                os.kill(pid, signal.SIGKILL)  # its nodes get SIGTERM (PR_SET_PDEATHSIG)
        stop(shell)
    _assert_interrupted_cleanly(shell, stderr, out, IGNORED_SIGINT_DOMAIN)
