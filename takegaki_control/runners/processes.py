"""The node processes of a ROS run: command lines, environment, supervision, signals.

Each node runs in its own process group (a terminal's Ctrl-C reaches the
runner only, which stops the nodes in order), gets SIGTERM if the runner dies
(Linux), and writes its standard output and error to a log file; a node that
fails raises :class:`RosRunError` with the end of its log.
"""

import os
import signal
import subprocess
import sys
import threading

from takegaki_control.errors import ConfigError, TakegakiError
from takegaki_control.resources import PACKAGE

#: Node name -> Python module run with ``python -m`` (the console scripts' targets).
NODE_MODULES = {
    'recorder': 'takegaki_control.ros.recorder_node',
    'servo': 'takegaki_control.ros.servo_node',
    'bridge': 'sim_bridge.bridge_node',
}
#: Wall time a node gets to exit after SIGINT before it is terminated, s.
STOP_TIMEOUT_S = 15.0
_LOG_TAIL_LINES = 25
_PR_SET_PDEATHSIG = 1
#: The environment variable through which Fast DDS 2.x loads a default XML profile.
FASTDDS_PROFILE_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'
#: Fast DDS profile of the nodes: user data on UDPv4 over the loopback only. With
#: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST rmw_fastrtps installs its own shared-memory and
#: UDPv4 transports (FASTDDS_BUILTIN_TRANSPORTS is then ignored); default unicast locators
#: given here make the participants announce, and so be reached on, UDPv4 alone.
FASTDDS_PROFILE = """<?xml version="1.0" encoding="UTF-8"?>
<!-- Written by takegaki_control.runners.ros_runner: the nodes' data over UDPv4 on the
     loopback, not shared memory (a frozen reader's shared-memory port can be orphaned). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="takegaki_loopback_udp" is_default_profile="true">
    <rtps>
      <defaultUnicastLocatorList>
        <locator>
          <udpv4>
            <address>127.0.0.1</address>
          </udpv4>
        </locator>
      </defaultUnicastLocatorList>
    </rtps>
  </participant>
</profiles>
"""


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


def write_fastdds_profile(path):
    """Write :data:`FASTDDS_PROFILE` to ``path``; return ``path``."""
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write(FASTDDS_PROFILE)
    return path


def node_environment(domain_id, launcher='python', fastdds_profile=None):
    """The environment of a node process: private domain, localhost discovery.

    Args:
        domain_id: ``ROS_DOMAIN_ID``.
        launcher: As :func:`node_command`.
        fastdds_profile: Fast DDS XML profile file (:func:`write_fastdds_profile`),
            unless the environment names one already (``FASTRTPS_DEFAULT_PROFILES_FILE``).
    """
    environment = dict(os.environ)
    environment['ROS_DOMAIN_ID'] = str(int(domain_id))
    environment['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    if fastdds_profile and not environment.get(FASTDDS_PROFILE_VARIABLE):
        environment[FASTDDS_PROFILE_VARIABLE] = os.path.abspath(fastdds_profile)
    environment['PYTHONUNBUFFERED'] = '1'
    if launcher == 'python':
        # The package this runner came from, even in a source checkout.
        root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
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


class Terminated(KeyboardInterrupt):
    """SIGTERM of the runner, handled as Ctrl-C."""


def install_stop_handlers():
    """SIGINT raises KeyboardInterrupt, SIGTERM :class:`Terminated`; return the old handlers.

    Installed explicitly: a process started with SIGINT ignored (a background job
    of a non-interactive shell) keeps it ignored, and Python then installs no
    KeyboardInterrupt handler of its own.
    """
    if threading.current_thread() is not threading.main_thread():
        return {}

    def terminated(signum, frame):
        raise Terminated()

    return {signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler),
            signal.SIGTERM: signal.signal(signal.SIGTERM, terminated)}


def restore_handlers(previous):
    """Reinstall the handlers :func:`install_stop_handlers` returned."""
    for signum, handler in previous.items():
        signal.signal(signum, handler)
