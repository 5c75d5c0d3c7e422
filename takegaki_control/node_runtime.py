"""What every node process of the package shares: QoS, executor, stop signals, parameters."""

import signal
import time

from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_service import ParameterService
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Reliable keep-last 10: states, commands and clock in lock-step, targets and
#: diagnostics; a reliable writer also serves best-effort readers. A keep-last writer
#: drops what a slow reader has not acknowledged once 10 newer samples are written; the
#: lock-step writers use LOCKSTEP_QOS.
RELIABLE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
#: Reliable keep-all: the per-cycle writers in lock-step. A sample stays in the writer until
#: every reliable reader (the recorder too) has acknowledged it, so a reader the scheduler
#: starves falls behind and catches up instead of losing cycles (a recorder stopped for 8 s
#: mid-run lost nothing). Should the middleware's resource limits be reached, ``publish``
#: blocks and then fails (Fast DDS: after 100 ms) and the node exits 1: loud, never a gap.
LOCKSTEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
#: SensorData-style best effort keep-last 1: a real-time state, only the latest matters.
LATEST_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)
#: Reliable keep-last 1: real-time outputs, which best-effort and reliable readers
#: (e.g. a ros2_control forward_command_controller) both accept.
LATEST_RELIABLE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                                 reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.VOLATILE)


def make_executor(kind='events'):
    """Return the single-threaded executor ``kind`` names.

    ``'events'`` is rclpy's EventsExecutor (falling back to the
    SingleThreadedExecutor where this rclpy lacks it), ``'single'`` the
    SingleThreadedExecutor. Both run callbacks one at a time. Measured here:
    the EventsExecutor cut the servo's CPU in a lock-stepped fig6_5 run from
    5.8 s to 3.2 s, raised the bridge's lock-step rate from about 1050 to 1650
    steps/s, and the recorder's cost per message about fourfold.
    """
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            return SingleThreadedExecutor()
        return EventsExecutor()
    return SingleThreadedExecutor()


class StopRequest:
    """Turns stop signals into a flag the spin loop checks between callbacks.

    rclpy's own signal handlers are not installed (``SignalHandlerOptions.NO``),
    so a signal never raises inside a callback or a bag write, and SIGTERM
    (which a default rclpy node ignores) stops the node like SIGINT.

    Args:
        signal_names: Names of the signals that request a stop.
    """

    def __init__(self, signal_names=('SIGINT', 'SIGTERM')):
        self.requested = False
        for name in signal_names:
            if hasattr(signal, name):
                signal.signal(getattr(signal, name), self._handle)

    def _handle(self, signum, frame):
        self.requested = True


SPIN_TIMEOUT_S = 0.1  # longest wait for a callback, so a stop request is seen promptly


def spin_until_stopped(executor, stop, done=None):
    """Spin ``executor`` one callback at a time until a stop request, ``done()`` or shutdown."""
    while not stop.requested and rclpy.ok() and not (done is not None and done()):
        executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)


def spin_node(node, stop):
    """Spin ``node`` alone on the default executor until a stop request, then tear down.

    Ctrl-C and an external rclpy shutdown end the spin like a stop request.
    """
    executor = make_executor()
    executor.add_node(node)
    try:
        spin_until_stopped(executor, stop)
        if rclpy.ok():
            flush_publishers(node.publishers)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        shut_down(executor, node)


#: Longest wait of :func:`flush_publishers` for the readers' acknowledgements, s.
FLUSH_TIMEOUT_S = 5.0


def flush_publishers(publishers, timeout_s=FLUSH_TIMEOUT_S):
    """Wait until every matched reliable reader acknowledged what ``publishers`` wrote.

    A keep-all writer (:data:`LOCKSTEP_QOS`) that is destroyed takes the samples a
    slow reader (the recorder) has not acknowledged with it; waiting here first
    keeps them. Returns at once when all is acknowledged; at most ``timeout_s`` in all.

    Args:
        publishers: rclpy publishers (None entries are skipped).
        timeout_s: Longest wait in all, s.

    Returns:
        bool: True if every publisher was acknowledged in time.
    """
    deadline = time.monotonic() + timeout_s
    acknowledged = True
    for publisher in publishers:
        remaining_s = deadline - time.monotonic()
        if publisher is None:
            continue
        if remaining_s <= 0.0:
            return False
        acknowledged &= publisher.wait_for_all_acked(
            Duration(nanoseconds=int(remaining_s * 1e9)))
    return acknowledged


def shut_down(executor, node):
    """Stop the executor, destroy the node and shut rclpy down (idempotent)."""
    executor.shutdown(timeout_sec=0.0)
    node.destroy_node()
    rclpy.try_shutdown()


def malformed_parameters(messages):
    """Reasons of the ``rcl_interfaces/Parameter`` messages rclpy cannot convert, by index."""
    reasons = {}
    for index, message in enumerate(messages):
        try:
            Parameter.from_parameter_msg(message)
        except (TypeError, ValueError) as error:
            reasons[index] = f'{message.name}: not a usable parameter value ({error})'
    return reasons


class GuardedParameterService(ParameterService):
    """rclpy's parameter services, rejecting a malformed parameter instead of raising.

    rclpy converts every requested parameter with ``Parameter.from_parameter_msg``,
    which raises ``ValueError`` for a value of unknown type; raised inside the
    service callback, that ends the executor's spin and the node, leaving the
    arm without commands. Here such a parameter gets ``successful: false`` with
    the reason; the others of the request are handled as rclpy does.
    """

    def _set_parameters_callback(self, request, response):
        malformed = malformed_parameters(request.parameters)
        if not malformed:
            return super()._set_parameters_callback(request, response)
        for index, message in enumerate(request.parameters):
            if index in malformed:
                response.results.append(SetParametersResult(successful=False,
                                                            reason=malformed[index]))
            else:
                response.results.extend(super()._set_parameters_callback(
                    type(request)(parameters=[message]), type(response)()).results)
        return response

    def _set_parameters_atomically_callback(self, request, response):
        malformed = malformed_parameters(request.parameters)
        if malformed:
            response.result = SetParametersResult(
                successful=False, reason='; '.join(malformed[i] for i in sorted(malformed)))
            return response
        return super()._set_parameters_atomically_callback(request, response)
