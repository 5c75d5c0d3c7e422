"""Run a scenario over ROS 2: bridge, servo and recorder as three processes (SPEC §3.5).

:func:`run_scenario_ros` translates a scenario into one parameter file
(``OUT/params.yaml``: sections ``bridge``, ``servo`` and ``recorder``, so the
run can be repeated by hand), starts the three nodes as separate processes
on a private ``ROS_DOMAIN_ID`` with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``,
the servo and the recorder on the bridge's simulation clock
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
(``takegaki_control.runners.scenario``) and next to it (``OUT/scenario.yaml``), so
``takegaki analyze OUT/bag`` recomputes the same metrics and figures from
the bag alone.

Each node's standard output and error go to ``OUT/logs/<node>.log``; a node
that fails makes the run raise :class:`RosRunError` with the end of its log.
Ctrl-C (or SIGTERM) of the runner stops the bridge, then the servo, then
the recorder (the bag is finalised) and re-raises ``KeyboardInterrupt``. The
children run in their own process groups (a terminal's Ctrl-C reaches the
runner only, which stops them in order) and get SIGTERM if the runner dies.

Domain: ``domain_id`` (0-101), or by default the first of
:data:`DOMAIN_ID_POOL` (79-101; the tests own 1-78, see CONTRIBUTING.md)
that no other run on this machine holds. A run holds its domain for its whole
length through ``domain_coordinator`` (a TCP port 32768 + domain bound,
released when the runner exits however it exits), so runs started at once
take different domains; an explicit ``domain_id`` another run holds is refused.
"""

import contextlib
from dataclasses import dataclass
import os
import shutil
import signal
import subprocess
import sys
import threading
import time

import domain_coordinator
from sim_bridge.devices.device_config import SECTIONS as DEVICE_SECTIONS
from takegaki_control.errors import ConfigError, TakegakiError
from takegaki_control.model.robot_model import DEFAULT_GRAVITY_WORLD
from takegaki_control.ros.servo_parameters import parameters_from_config
from takegaki_control.runners.bag_replay import (CUSTOM_DATA_MODE, CUSTOM_DATA_SCENARIO,
                                                 CUSTOM_DATA_SCENARIO_PATH, write_bag_outputs)
from takegaki_control.runners.joint_order import joint_permutation
from takegaki_control.runners.scenario import Scenario
import yaml

PACKAGE = 'takegaki_control'
#: ``ROS_DOMAIN_ID`` values a run accepts: what the ROS 2 documentation advises on Linux
#: (above ~101 the middleware's ports fall into the kernel's ephemeral port range, where a
#: port taken by another socket delays discovery; Fast DDS refuses domains above 232).
DOMAIN_ID_RANGE = range(0, 102)
#: Domains a run picks from when it is given none: the first one no other run holds.
DOMAIN_ID_POOL = range(79, 102)
#: Node name -> Python module run with ``python -m`` (the console scripts' targets).
NODE_MODULES = {
    'recorder': 'takegaki_control.ros.recorder_node',
    'servo': 'takegaki_control.ros.servo_node',
    'bridge': 'sim_bridge.bridge_node',
}
#: Start order: the recorder first (it subscribes as publishers appear), the bridge last.
START_ORDER = ('recorder', 'servo', 'bridge')
#: Niceness of the node processes in real time: the recorder yields the CPU to the control
#: loop (its reader queues, 1000 messages per topic, absorb the delay). Not in lock-step:
#: there the keep-all writers hold every cycle until the recorder took it, and a starved
#: recorder would only make them wait.
REALTIME_NICENESS = {'recorder': 10}
#: Wall time the bridge waits, once servo and recorder are subscribed, before stepping, s.
START_DELAY_S = 0.5
#: Lock-step: wall time the bridge waits for one command before its policy acts, s.
LOCKSTEP_TIMEOUT_S = 5.0
#: Wall time allowed for the processes to start and discover each other, s.
STARTUP_TIMEOUT_S = 60.0
#: Lock-step runs may be this many times slower than real time before the runner gives up.
LOCKSTEP_SLOWEST_FACTOR = 20.0
#: Real time, after the bridge ended: wall time the servo gets to answer the last state, s.
#: (In lock-step the bridge ends only once that answer arrived.)
FINAL_ANSWER_GRACE_S = 0.5
#: Wall time a node gets to exit after SIGINT before it is terminated, s.
STOP_TIMEOUT_S = 15.0
_POLL_S = 0.05
#: What the recorder logs once it subscribed a topic (recorder_node).
RECORDING_LOG_LINE = 'Recording {topic} ['
_LOG_TAIL_LINES = 25
_PR_SET_PDEATHSIG = 1


class RosRunError(TakegakiError):
    """A node of a ROS run failed (it exited early or with an error, or timed out).

    Attributes:
        node: Name of the node (``bridge``, ``servo``, ``recorder``).
        log_path: Its log file (standard output and error).
    """

    def __init__(self, node, reason, log_path=None, log_tail=''):
        self.node = node
        self.reason = reason
        self.log_path = log_path
        message = f'{node}: {reason}'
        if log_path:
            message += f' (log {log_path})'
        if log_tail:
            message += '\n' + log_tail
        super().__init__(message)


def check_domain_id(domain_id, field='domain_id'):
    """Return ``domain_id`` as an int if it is in :data:`DOMAIN_ID_RANGE` (0-101).

    Raises:
        ConfigError: naming ``field``, for anything else.
    """
    if isinstance(domain_id, bool) or not isinstance(domain_id, int) \
            or domain_id not in DOMAIN_ID_RANGE:
        raise ConfigError(field, domain_id,
                          f'expected a whole number {DOMAIN_ID_RANGE.start}-'
                          f'{DOMAIN_ID_RANGE.stop - 1} (above 101 the DDS ports fall into '
                          "Linux's ephemeral port range)")
    return domain_id


#: Domains this process holds (a comparison run reuses its main run's).
_held_domains = set()
_held_lock = threading.Lock()


class _NoneFree(Exception):
    """Every candidate domain is held."""


def _first_free(candidates):
    """A ``domain_coordinator`` selector: the next candidate this process does not hold."""
    candidates = iter(candidates)

    def select():
        with _held_lock:
            for candidate in candidates:
                if candidate not in _held_domains:
                    return candidate
        raise _NoneFree()
    return select


@contextlib.contextmanager
def reserved_domain(domain_id=None):
    """Hold a ``ROS_DOMAIN_ID`` for this process while the context lasts; yield it.

    ``domain_coordinator`` holds domain d by binding TCP port 32768 + d: no other
    process of the same network namespace (whose loopback carries the run's
    localhost discovery) can hold it until this one releases it or exits.

    Args:
        domain_id: The domain to hold (0-101), or None for the first free one of
            :data:`DOMAIN_ID_POOL`. One this process already holds is yielded as is.

    Raises:
        ConfigError: ``domain_id`` is out of range or held by another process, or
            every domain of the pool is.
    """
    if domain_id is not None:
        domain_id = check_domain_id(domain_id)
        with _held_lock:
            nested = domain_id in _held_domains
        if nested:
            yield domain_id
            return
    candidates = DOMAIN_ID_POOL if domain_id is None else [domain_id]
    reservation = domain_coordinator.domain_id(_first_free(candidates))
    try:
        held = reservation.__enter__()
    except (_NoneFree, RuntimeError):
        if domain_id is not None:
            raise ConfigError('domain_id', domain_id, 'held by another run on this machine '
                              '(choose another, or leave it out for a free one)') from None
        raise ConfigError('domain_id', None,
                          f'every domain {DOMAIN_ID_POOL.start}-{DOMAIN_ID_POOL.stop - 1} is '
                          'held by another run on this machine; pass a free one') from None
    with _held_lock:
        _held_domains.add(held)
    try:
        yield held
    finally:
        with _held_lock:
            _held_domains.discard(held)
        # Closed as on a normal exit whatever the body raised: domain_coordinator would
        # take an OSError of the body for a busy port and try the next domain.
        reservation.__exit__(None, None, None)


# -- parameters ---------------------------------------------------------------------------

def _flow(value):
    """A YAML flow string for a mapping/list parameter (one line)."""
    return yaml.safe_dump(value, default_flow_style=True, sort_keys=False,
                          width=1 << 16).strip()


def _plant_joint_names(scenario):
    from sim_bridge import Plant
    plant = Plant(scenario.urdf_path, time_step_s=scenario.physics_step_s,
                  gravity_mps2=scenario.gravity_mps2)
    try:
        return tuple(plant.joint_names)
    finally:
        plant.close()


def initial_positions_urdf_order(scenario):
    """The scenario's initial joint positions in the bridge's (URDF) joint order, rad.

    Raises:
        ConfigError: The servo's chain does not hold every movable joint of the URDF.
    """
    plant_names = _plant_joint_names(scenario)
    if joint_permutation(plant_names, scenario.model) is None:
        return [float(v) for v in scenario.initial_positions]
    by_name = dict(zip(scenario.model.joint_names, scenario.initial_positions))
    return [float(by_name[name]) for name in plant_names]


def bridge_parameters(scenario, realtime=False):
    """The bridge node's parameters for a scenario (see ``docs/bridge_node.md``).

    Args:
        scenario: A :class:`~takegaki_control.runners.scenario.Scenario`.
        realtime: Wall-clock stepping instead of lock-step.

    Returns:
        dict: Parameter name -> value (empty arrays and defaults left out).
    """
    raw = scenario.raw
    parameters = {
        'urdf_path': scenario.urdf_path,
        'initial_positions': initial_positions_urdf_order(scenario),
        'period_s': float(scenario.period_s),
        'physics_step_s': float(scenario.physics_step_s),
        'lockstep': not realtime,
        'lockstep_timeout_s': LOCKSTEP_TIMEOUT_S,
        # Exactly the in-process runner's cycles: states at t = kP, k = 0 .. cycles.
        'duration_s': scenario.cycles * float(scenario.period_s),
        'computation_delay_cycles': int(scenario.computation_delay_cycles),
        'publish_velocity': scenario.servo.velocity_source == 'measured',
        # Ground truth for the analysis when the readings are not the true state.
        'publish_true_state': (scenario.servo.velocity_source != 'measured'
                               or any(scenario.devices.enabled(name) for name in DEVICE_SECTIONS)),
        'gravity_mps2': float(scenario.gravity_mps2),
        'wait_for_servo': True,
        'wait_for_subscribers': 2,
        'start_delay_s': START_DELAY_S,
    }
    if raw.get('devices'):
        parameters['devices'] = _flow(raw['devices'])
    if raw.get('events'):
        parameters['events'] = _flow(raw['events'])
    crank = scenario.crank
    if crank is not None:
        crank = dict(crank)
        parameters['crank_enabled'] = True
        for key in ('radius_m', 'grip', 'hand_link'):
            if key in crank:
                parameters[f'crank_{key}'] = crank.pop(key)
        centre = crank.pop('centre_world', None)
        angle = crank.pop('initial_angle_rad', None)
        if centre is not None:
            parameters['crank_centre_world'] = [float(v) for v in centre]
            if angle is not None:
                crank['initial_angle_rad'] = angle
        elif angle is not None:
            parameters['crank_initial_angle_rad'] = float(angle)
        if crank:
            parameters['crank_options'] = _flow({k: float(v) for k, v in crank.items()})
    return parameters


def servo_node_parameters(scenario, realtime=False):
    """The servo node's parameters for a scenario (``parameters_from_config`` + the node's).

    Raises:
        ConfigError: The scenario needs what the servo node cannot be told
            (another base link or gravity than the URDF root and 9.8 m/s²).
    """
    arm = scenario.raw.get('arm', {})
    if arm.get('base_link') not in (None, scenario.model.base_link):
        raise ConfigError('arm.base_link', arm['base_link'],
                          'the servo node takes the URDF root as its base')
    default_gravity = -float(DEFAULT_GRAVITY_WORLD[2])
    if abs(scenario.gravity_mps2 - default_gravity) > 1e-12:
        raise ConfigError('arm.gravity_mps2', scenario.gravity_mps2,
                          f'the servo node models g = {default_gravity} m/s^2')
    parameters = {name: value for name, value in parameters_from_config(scenario.servo).items()
                  if not (isinstance(value, list) and not value)}
    parameters['urdf_path'] = scenario.urdf_path
    if arm.get('tip_link'):
        parameters['tip_link'] = arm['tip_link']
    parameters['lockstep'] = not realtime
    parameters['use_sim_time'] = True
    return parameters


def recorder_parameters(bag_dir, custom_data=None, realtime=False):
    """The recorder node's parameters: the bag directory, sim time, ``custom_data``.

    In lock-step the readers keep all (``subscription_depth: 0``): with the
    bridge's and the servo's keep-all writers no cycle is lost however far the
    recorder falls behind; in real time they keep the last 1000 per topic.
    """
    parameters = {'output_dir': os.path.abspath(bag_dir), 'use_sim_time': True}
    if not realtime:
        parameters['subscription_depth'] = 0
    if custom_data:
        parameters['custom_data'] = [f'{key}={value}' for key, value in custom_data.items()]
    return parameters


def scenario_text(scenario):
    """The scenario as YAML text: its file if it has one and it is unchanged, else a dump."""
    path = scenario.source_path
    if path and os.path.isfile(path):
        with open(path, encoding='utf-8') as stream:
            text = stream.read()
        if yaml.safe_load(text) == scenario.raw:
            return text
    return yaml.safe_dump(scenario.raw, sort_keys=False, allow_unicode=True)


def node_parameters(scenario, bag_dir, realtime=False, text=None):
    """The parameters of the three nodes: ``{'bridge': {...}, 'servo': {...}, 'recorder': {...}}``.

    Args:
        scenario: The scenario.
        bag_dir: The recorder's bag directory.
        realtime: Wall-clock stepping instead of lock-step.
        text: The scenario's YAML for the bag's ``custom_data`` (default
            :func:`scenario_text`).
    """
    custom_data = {
        CUSTOM_DATA_SCENARIO: scenario_text(scenario) if text is None else text,
        CUSTOM_DATA_SCENARIO_PATH: scenario.source_path or '',
        CUSTOM_DATA_MODE: 'realtime' if realtime else 'lockstep',
    }
    return {'bridge': bridge_parameters(scenario, realtime),
            'servo': servo_node_parameters(scenario, realtime),
            'recorder': recorder_parameters(bag_dir, custom_data, realtime)}


def write_params_file(path, parameters):
    """Write a ROS 2 parameter file: one ``<node>: {ros__parameters: ...}`` section each."""
    document = {node: {'ros__parameters': values} for node, values in parameters.items()}
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write('# Written by takegaki_control.runners.ros_runner; run a node by hand with\n'
                     '#   <node> --ros-args --params-file THIS_FILE\n')
        yaml.safe_dump(document, stream, sort_keys=False, width=1 << 16, allow_unicode=True)
    return path


# -- processes ----------------------------------------------------------------------------

def _child_setup(niceness):
    """Child pre-exec: default SIGINT/SIGTERM, SIGTERM when the runner dies (Linux); nice.

    Ignored signals survive ``exec``: a runner started with SIGINT ignored would
    pass that on (the nodes install their own handlers, but only once running).
    """
    def setup():
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, signal.SIG_DFL)
        try:
            import ctypes
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM))
        except (OSError, AttributeError):
            pass
        if niceness:
            try:
                os.nice(niceness)
            except OSError:
                pass
    return setup


def node_command(name, launcher='python'):
    """The command line that starts node ``name``.

    Args:
        name: ``bridge``, ``servo`` or ``recorder``.
        launcher: ``python``: ``sys.executable -m <module>``; ``ament``: the
            executable ``<prefix>/lib/takegaki_control/<name>`` of the package
            found through the ament index (what ``ros2 run`` starts).
    """
    if launcher == 'python':
        return [sys.executable, '-m', NODE_MODULES[name]]
    if launcher == 'ament':
        from ament_index_python.packages import get_package_prefix
        return [os.path.join(get_package_prefix(PACKAGE), 'lib', PACKAGE, name)]
    raise ConfigError('launcher', launcher, "expected 'python' or 'ament'")


def node_environment(domain_id, launcher='python'):
    """The environment of a node process: private domain, localhost discovery."""
    environment = dict(os.environ)
    environment['ROS_DOMAIN_ID'] = str(int(domain_id))
    environment['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    environment['PYTHONUNBUFFERED'] = '1'
    if launcher == 'python':
        # The package this runner came from, even in a source checkout.
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        paths = [root] + [p for p in environment.get('PYTHONPATH', '').split(os.pathsep) if p]
        environment['PYTHONPATH'] = os.pathsep.join(dict.fromkeys(paths))
    return environment


class NodeProcess:
    """One node in its own process (group), its output in a log file.

    Args:
        name: Node name.
        command: Command line (without ROS arguments).
        params_path: Parameter file passed with ``--ros-args --params-file``.
        environment: Process environment.
        log_path: File for its standard output and error.
    """

    def __init__(self, name, command, params_path, environment, log_path, niceness=0):
        self.name = name
        self.log_path = log_path
        self._log = open(log_path, 'wb')
        self.process = subprocess.Popen(
            list(command) + ['--ros-args', '--params-file', params_path],
            stdin=subprocess.DEVNULL, stdout=self._log, stderr=subprocess.STDOUT,
            env=environment, start_new_session=True,
            preexec_fn=_child_setup(niceness) if sys.platform.startswith('linux') else None)

    def poll(self):
        """Exit code, or None while running."""
        return self.process.poll()

    def signal(self, signum):
        """Send ``signum`` if still running."""
        if self.process.poll() is None:
            try:
                self.process.send_signal(signum)
            except ProcessLookupError:
                pass

    def stop(self, timeout_s=STOP_TIMEOUT_S):
        """SIGINT, then SIGTERM and SIGKILL if it does not exit; return its exit code."""
        for signum, wait_s in ((signal.SIGINT, timeout_s), (signal.SIGTERM, 5.0),
                               (signal.SIGKILL, 5.0)):
            self.signal(signum)
            try:
                return self.process.wait(timeout=wait_s)
            except subprocess.TimeoutExpired:
                continue
        return self.process.poll()

    def wait(self, timeout_s):
        """Wait for the exit; return the code, or None on timeout."""
        try:
            return self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def log_tail(self, lines=_LOG_TAIL_LINES):
        """The last lines of its log."""
        self._log.flush()
        try:
            with open(self.log_path, encoding='utf-8', errors='replace') as stream:
                return ''.join(stream.readlines()[-lines:]).rstrip()
        except OSError:
            return ''

    def error(self, reason):
        """A :class:`RosRunError` about this node with the end of its log."""
        return RosRunError(self.name, reason, self.log_path, self.log_tail())

    def close(self):
        """Close the log file (after the exit)."""
        self._log.close()


class _Terminated(KeyboardInterrupt):
    """SIGTERM of the runner, handled as Ctrl-C."""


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
    previous_handlers = _install_stop_handlers()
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
        _restore_handlers(previous_handlers)
        for node in nodes.values():
            node.close()
    return RosRunResult(scenario=scenario, bag_dir=bag_dir, params_path=params_path,
                        domain_id=domain_id, realtime=realtime,
                        wall_time_s=time.monotonic() - started,
                        bridge_wall_time_s=bridge_wall_time_s, exit_codes=codes)


def servo_topics(scenario):
    """The topics the servo publishes every cycle for ``scenario`` (the recorder records them)."""
    topics = ['/joint_commands', '/effort_controller/commands', '/servo/task_state',
              '/servo/reference']
    if scenario.servo.adaptive is not None:
        topics.append('/servo/adaptive_gains')
    return topics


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


def _install_stop_handlers():
    """SIGINT raises KeyboardInterrupt, SIGTERM :class:`_Terminated`; return the old handlers.

    Installed explicitly: a process started with SIGINT ignored (a background job
    of a non-interactive shell) keeps it ignored, and Python then installs no
    KeyboardInterrupt handler of its own.
    """
    if threading.current_thread() is not threading.main_thread():
        return {}

    def terminated(signum, frame):
        raise _Terminated()

    return {signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler),
            signal.SIGTERM: signal.signal(signal.SIGTERM, terminated)}


def _restore_handlers(previous):
    for signum, handler in previous.items():
        signal.signal(signum, handler)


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
