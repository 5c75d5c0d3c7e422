"""Run a scenario over ROS 2: bridge, servo and recorder as three processes (SPEC §3.5).

:func:`run_scenario_ros` translates a scenario into one parameter file
(``OUT/params.yaml``: sections ``bridge``, ``servo`` and ``recorder``, so the
run can be repeated by hand; :mod:`takegaki_control.runners.ros_parameters`),
starts the three nodes as separate processes on a private ``ROS_DOMAIN_ID``
with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, the servo and the recorder on
the bridge's simulation clock
(``use_sim_time``), and waits for the bridge to reach ``duration_s`` (it then
exits 0). The servo and then the recorder are stopped with SIGINT, which
finalises the bag (``OUT/bag``). The time series is rebuilt from the bag
(:mod:`takegaki_control.runners.bag_replay`) and analysed as the in-process runner's
(``OUT/metrics.json``, figures, ``series.npz``).

Lock-step (default): the bridge publishes state k and integrates the period
only once the command stamped t_k arrived, so the run is deterministic and
equals the in-process run of the same scenario sample by sample. The bridge
is started only once the recorder has subscribed the servo's topics, starts
stepping only once the servo and the recorder are subscribed to the states
and a short settling delay has passed (late discovery matches), and
the servo holds its first answer until its command publisher is matched, so
no sample is lost at the start. Nor later: in lock-step the bridge's and the
servo's writers keep all and the recorder's readers keep all, so a recorder
the scheduler starves falls behind and catches up (a keep-last writer would
drop what it had not acknowledged); the bridge ends once the answer to its
last state arrived, and every node waits for its readers' acknowledgements
before it exits. Real time (``realtime=True``): the bridge steps on a
wall-clock timer at the servo period and the servo answers what it receives.

The scenario's raw YAML goes into the bag's ``custom_data``
(``takegaki_control.scenario``) and next to it (``OUT/scenario.yaml``), so
``takegaki analyze OUT/bag`` recomputes the same metrics and figures from
the bag alone.

Each node's standard output and error go to ``OUT/logs/<node>.log``; a node
that fails makes the run raise ``RosRunError`` with the end of its log (the
processes: :mod:`takegaki_control.runners.processes`).
Ctrl-C (or SIGTERM) of the runner stops the bridge, then the servo, then
the recorder (the bag is finalised) and re-raises ``KeyboardInterrupt``. The
children run in their own process groups (a terminal's Ctrl-C reaches the
runner only, which stops them in order) and get SIGTERM if the runner dies.

Domain (:mod:`takegaki_control.runners.domains`): ``domain_id`` (0-101), or by
default the first of ``DOMAIN_ID_POOL`` (79-101; the tests own 1-78, see CONTRIBUTING.md)
that no other run on this machine holds. A run holds its domain for its whole
length through ``domain_coordinator`` (a TCP port 32768 + domain bound,
released when the runner exits however it exits), so runs started at once
take different domains; an explicit ``domain_id`` another run holds is refused.
"""

from dataclasses import dataclass
import os
import shutil
import signal
import time

from takegaki_control.errors import ConfigError
from takegaki_control.runners.bag_replay import write_bag_outputs
from takegaki_control.runners.domains import reserved_domain
from takegaki_control.runners.processes import (install_stop_handlers, node_command,
                                                node_environment, NodeProcess, restore_handlers,
                                                STOP_TIMEOUT_S)
from takegaki_control.runners.ros_parameters import (node_parameters, servo_topics,
                                                     write_params_file)
from takegaki_control.runners.scenario import Scenario

#: Start order: the recorder first (it subscribes as publishers appear), the bridge last.
START_ORDER = ('recorder', 'servo', 'bridge')
#: Niceness of the node processes in real time: the recorder yields the CPU to the control
#: loop (its reader queues, 1000 messages per topic, absorb the delay). Not in lock-step:
#: there the keep-all writers hold every cycle until the recorder took it, and a starved
#: recorder would only make them wait.
REALTIME_NICENESS = {'recorder': 10}
#: Wall time allowed for the processes to start and discover each other, s.
STARTUP_TIMEOUT_S = 60.0
#: Lock-step runs may be this many times slower than real time before the runner gives up.
LOCKSTEP_SLOWEST_FACTOR = 20.0
#: Real time, after the bridge ended: wall time the servo gets to answer the last state, s.
#: (In lock-step the bridge ends only once that answer arrived.)
FINAL_ANSWER_GRACE_S = 0.5
_POLL_S = 0.05
#: What the recorder logs once it subscribed a topic (recorder_node).
RECORDING_LOG_LINE = 'Recording {topic} ['


@dataclass
class RosRunResult:
    """What :func:`run_ros` produced.

    Attributes:
        scenario: The scenario run.
        bag_dir: The recorded bag.
        params_path: The parameter file of the three nodes.
        domain_id: The ``ROS_DOMAIN_ID`` used.
        realtime: Whether the bridge stepped in real time.
        wall_time_s: Wall time from starting the processes to the finalised bag, s.
        bridge_wall_time_s: Wall time of the bridge process, s.
        exit_codes: Node name -> exit code.
    """

    scenario: Scenario
    bag_dir: str
    params_path: str
    domain_id: int
    realtime: bool
    wall_time_s: float
    bridge_wall_time_s: float
    exit_codes: dict


def _prepare_bag_dir(bag_dir):
    """Remove an earlier run's bag at ``bag_dir``; refuse anything else that is there."""
    if not os.path.lexists(bag_dir):
        return
    if os.path.isdir(bag_dir) and not os.path.islink(bag_dir):
        entries = os.listdir(bag_dir)
        if all(e == 'metadata.yaml' or e.endswith(('.mcap', '.tmp', '.recovering'))
               for e in entries):
            shutil.rmtree(bag_dir)
            return
    raise ConfigError('out', bag_dir, 'exists and is not a bag of an earlier run; '
                      'choose another output directory')


def run_ros(scenario, out_dir, realtime=False, domain_id=None, bag_name='bag',
            launcher='python', timeout_s=None, text=None):
    """Run a scenario with bridge, servo and recorder as separate processes.

    Args:
        scenario: A :class:`~takegaki_control.runners.scenario.Scenario`.
        out_dir: Output directory (created): ``params.yaml``, ``logs/``, the bag.
        realtime: Wall-clock stepping instead of lock-step.
        domain_id: ``ROS_DOMAIN_ID`` (0-101); default the first free one of
            :data:`DOMAIN_ID_POOL`. Held for the run (:func:`reserved_domain`).
        bag_name: Name of the bag directory below ``out_dir``.
        launcher: How the nodes are started (:func:`node_command`).
        timeout_s: Wall time allowed for the whole run; default
            ``STARTUP_TIMEOUT_S`` + duration (× ``LOCKSTEP_SLOWEST_FACTOR`` in lock-step).
        text: Scenario YAML for the bag (default :func:`scenario_text`).

    Returns:
        RosRunResult.

    Raises:
        RosRunError: A node failed or the run timed out (all nodes are stopped).
        ConfigError: The scenario cannot run over ROS, ``out_dir`` holds
            something else where the bag goes, or ``domain_id`` is out of range
            or held by another run.
        KeyboardInterrupt: SIGINT or SIGTERM (handled even where the runner was
            started with SIGINT ignored, as a background job of a script is); the
            nodes are stopped and the bag finalised.
    """
    with reserved_domain(domain_id) as held:
        return _run_ros(scenario, out_dir, realtime, held, bag_name, launcher, timeout_s, text)


def _run_ros(scenario, out_dir, realtime, domain_id, bag_name, launcher, timeout_s, text):
    started = time.monotonic()
    os.makedirs(out_dir, exist_ok=True)
    bag_dir = os.path.abspath(os.path.join(out_dir, bag_name))
    suffix = '' if bag_name == 'bag' else '_' + bag_name
    _prepare_bag_dir(bag_dir)
    parameters = node_parameters(scenario, bag_dir, realtime, text)
    params_path = write_params_file(os.path.join(out_dir, f'params{suffix}.yaml'), parameters)
    log_dir = os.path.join(out_dir, 'logs')
    os.makedirs(log_dir, exist_ok=True)
    if timeout_s is None:
        factor = 1.0 if realtime else LOCKSTEP_SLOWEST_FACTOR
        timeout_s = STARTUP_TIMEOUT_S + factor * scenario.duration_s
    environment = node_environment(domain_id, launcher)
    niceness = REALTIME_NICENESS if realtime else {}
    nodes = {}
    previous_handlers = install_stop_handlers()
    try:
        for name in START_ORDER:
            if name == 'bridge':
                _wait_for_recording(nodes, servo_topics(scenario), started + STARTUP_TIMEOUT_S)
            nodes[name] = NodeProcess(name, node_command(name, launcher), params_path,
                                      environment, os.path.join(log_dir, f'{name}{suffix}.log'),
                                      niceness=niceness.get(name, 0))
        bridge_started = time.monotonic()
        _wait_for_bridge(nodes, started + timeout_s)
        bridge_wall_time_s = time.monotonic() - bridge_started
        codes = _finish(nodes, realtime)
    except BaseException:
        _stop_all(nodes)
        raise
    finally:
        restore_handlers(previous_handlers)
        for node in nodes.values():
            node.close()
    return RosRunResult(scenario=scenario, bag_dir=bag_dir, params_path=params_path,
                        domain_id=domain_id, realtime=realtime,
                        wall_time_s=time.monotonic() - started,
                        bridge_wall_time_s=bridge_wall_time_s, exit_codes=codes)


def _wait_for_recording(nodes, topics, deadline):
    """Wait until the recorder has subscribed every one of ``topics`` (its log says so).

    The bridge is started only then: the recorder's graph poll and subscriptions
    no longer race the first cycles, however slowly it is scheduled.
    """
    recorder = nodes['recorder']
    wanted = {RECORDING_LOG_LINE.format(topic=topic) for topic in topics}
    while True:
        try:
            with open(recorder.log_path, encoding='utf-8', errors='replace') as stream:
                text = stream.read()
        except OSError:
            text = ''
        missing = sorted(line for line in wanted if line not in text)
        if not missing:
            return
        for name, node in nodes.items():
            code = node.poll()
            if code is not None:
                raise node.error(f'exited with status {code} before the run started')
        if time.monotonic() > deadline:
            raise recorder.error(f'did not subscribe {missing} in time')
        time.sleep(_POLL_S)


def _wait_for_bridge(nodes, deadline):
    bridge = nodes['bridge']
    while True:
        code = bridge.poll()
        if code is not None:
            if code != 0:
                raise bridge.error(f'exited with status {code}')
            return
        for name in ('servo', 'recorder'):
            code = nodes[name].poll()
            if code is not None:
                raise nodes[name].error(f'exited with status {code} before the bridge finished')
        if time.monotonic() > deadline:
            raise bridge.error('did not reach duration_s in time (run timed out)')
        time.sleep(_POLL_S)


def _finish(nodes, realtime):
    """Stop the servo (after it answered the last state), then the recorder; check exits.

    Each node waits, before it exits, until its readers acknowledged what it
    published, so the recorder, stopped last, has every message.
    """
    if realtime:
        time.sleep(FINAL_ANSWER_GRACE_S)
    codes = {'bridge': nodes['bridge'].poll()}
    for name in ('servo', 'recorder'):
        node = nodes[name]
        if node.poll() is not None:
            raise node.error(f'exited with status {node.poll()} before it was stopped')
        node.signal(signal.SIGINT)
        code = node.wait(STOP_TIMEOUT_S)
        if code is None:
            node.stop(timeout_s=0.0)
            raise node.error(f'did not exit within {STOP_TIMEOUT_S} s of SIGINT')
        if code != 0:
            raise node.error(f'exited with status {code}')
        codes[name] = code
    return codes


def _stop_all(nodes):
    """Stop every node still running: bridge and servo first, the recorder last."""
    for name in ('bridge', 'servo'):
        if name in nodes:
            nodes[name].signal(signal.SIGINT)
    for name in ('bridge', 'servo', 'recorder'):
        if name in nodes:
            nodes[name].stop()


def runner_section(result):
    """The ``runner`` section of ``metrics.json`` (facts of this run not in the bag)."""
    return {
        'transport': 'ros', 'mode': 'realtime' if result.realtime else 'lockstep',
        'domain_id': result.domain_id, 'params_file': os.path.basename(result.params_path),
        'wall_time_s': result.wall_time_s, 'bridge_process_wall_time_s': result.bridge_wall_time_s,
        'exit_codes': dict(result.exit_codes),
    }


def run_scenario_ros(path, out_dir, realtime=False, domain_id=None):
    """Run a scenario file over ROS and write ``metrics.json``, figures and the series.

    With a ``compare`` section the comparison run is made over ROS too, into
    ``OUT/bag_<label>``; its metrics go under ``compare``.

    Args:
        path: Scenario YAML.
        out_dir: Output directory (created if missing).
        realtime: Wall-clock stepping instead of lock-step.
        domain_id: ``ROS_DOMAIN_ID`` (0-101); default the first free one of
            :data:`DOMAIN_ID_POOL`, held for both runs of a comparison.

    Returns:
        dict: The metrics written to ``out_dir/metrics.json``.
    """
    scenario = Scenario.from_file(path)
    with open(path, encoding='utf-8') as stream:
        text = stream.read()
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(out_dir, 'scenario.yaml'), 'w', encoding='utf-8') as stream:
        stream.write(text)
    with reserved_domain(domain_id) as held:
        result = run_ros(scenario, out_dir, realtime=realtime, domain_id=held, text=text)
        compared = scenario.compared()
        compare_bag = None
        if compared is not None:
            label = scenario.compare_label
            compare_result = run_ros(compared, out_dir, realtime=realtime, domain_id=held,
                                     bag_name=f'bag_{label}')
            compare_bag = compare_result.bag_dir
    return write_bag_outputs(result.bag_dir, out_dir, scenario=scenario,
                             compare_bag_dir=compare_bag,
                             extra={'runner': runner_section(result)})
