"""What every node process of the package shares: QoS, executor, stop signals, parameters.

:func:`run_node` is the entry of every node's ``main()``: start-up errors
(ROS arguments, parameter files, ``ROS_DOMAIN_ID``, parameters) end the
process with exit status 2 and a one-line reason, a stop signal with 0.
"""

import copy
import gc
import os
import re
import signal
import sys
import time

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ListParametersResult,
                                ParameterDescriptor, SetParametersResult)
from rcl_interfaces.srv import (DescribeParameters, GetParameters, GetParameterTypes,
                                ListParameters, SetParameters, SetParametersAtomically)
import rclpy
from rclpy.duration import Duration
from rclpy.exceptions import (InvalidParameterTypeException, ParameterException,
                              ParameterNotDeclaredException, ParameterUninitializedException)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_parameters, QoSProfile,
                       ReliabilityPolicy)
from rclpy.signals import SignalHandlerOptions
from takegaki_control.errors import EXIT_CONFIG_ERROR, EXIT_OK, TakegakiError
from takegaki_control.ros.parameter_table import descriptor_fields
from takegaki_control.ros.realtime_process import (request_cpu_latency, use_cpu_affinity,
                                                   use_realtime_priority)

#: Largest ``ROS_DOMAIN_ID`` a node starts on: above 101 the DDS ports (7400 + 250 d + ...)
#: fall into Linux's ephemeral port range, where a port another socket holds makes
#: discovery fall back or come late (Fast DDS refuses domains above 232 outright).
MAX_DOMAIN_ID = 101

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

    Returns:
        int: :data:`EXIT_OK` (the ``spin`` of :func:`run_node`).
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
    return EXIT_OK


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


class GuardedParameterService:
    """A node's six parameter services, on rclpy's public node API only.

    As rclpy's ``ParameterService`` (start the node with
    ``start_parameter_services=False``), except that a parameter rclpy cannot
    convert (``Parameter.from_parameter_msg`` raises ``ValueError`` for a value
    of unknown type, which inside rclpy's service callback ends the executor's
    spin and the node, leaving the arm without commands) gets
    ``successful: false`` with the reason; the others of the request are
    handled as rclpy does.

    With ``combine``, the writable parameters of a ``set_parameters`` request
    with several are first tried atomically; if that combination is valid they
    all succeed together (so a new servo system and gains of its new size can
    be set in one call, or loaded from one file by ``ros2 param load``).
    Otherwise, and for read-only or undeclared ones, each parameter is tried
    alone, which is rclpy's behaviour.

    Args:
        node: The node.
        combine: Try a multi-parameter ``set_parameters`` atomically first.
    """

    def __init__(self, node, combine=False):
        self._node = node
        self._combine = combine
        name = node.get_name()
        for service_type, service, callback in (
                (DescribeParameters, 'describe_parameters', self._describe),
                (GetParameters, 'get_parameters', self._get),
                (GetParameterTypes, 'get_parameter_types', self._get_types),
                (ListParameters, 'list_parameters', self._list),
                (SetParameters, 'set_parameters', self._set),
                (SetParametersAtomically, 'set_parameters_atomically', self._set_atomically)):
            node.create_service(service_type, f'{name}/{service}', callback,
                                qos_profile=qos_profile_parameters)

    def _describe(self, request, response):
        try:
            response.descriptors = self._node.describe_parameters(list(request.names))
        except ParameterNotDeclaredException:
            response.descriptors = []
        return response

    def _get(self, request, response):
        try:
            response.values = [parameter.get_parameter_value() for parameter in
                               self._node.get_parameters(list(request.names))]
        except (ParameterNotDeclaredException, ParameterUninitializedException):
            response.values = []
        return response

    def _get_types(self, request, response):
        try:
            response.types = self._node.get_parameter_types(list(request.names))
        except ParameterNotDeclaredException:
            response.types = []
        return response

    def _list(self, request, response):
        try:
            response.result = self._node.list_parameters(request.prefixes, request.depth)
        except (TypeError, ValueError):
            response.result = ListParametersResult()
        return response

    def _set_one(self, parameter):
        try:
            return self._node.set_parameters_atomically([parameter])
        except ParameterNotDeclaredException as error:
            return SetParametersResult(successful=False, reason=str(error))

    def _set(self, request, response):
        malformed = malformed_parameters(request.parameters)
        parameters = {index: Parameter.from_parameter_msg(message)
                      for index, message in enumerate(request.parameters)
                      if index not in malformed}
        together = set()
        if self._combine and not malformed:
            node = self._node
            writable = [index for index, parameter in parameters.items()
                        if node.has_parameter(parameter.name)
                        and not node.describe_parameter(parameter.name).read_only]
            if len(writable) > 1 and node.set_parameters_atomically(
                    [parameters[index] for index in writable]).successful:
                together = set(writable)
        for index in range(len(request.parameters)):
            if index in malformed:
                result = SetParametersResult(successful=False, reason=malformed[index])
            elif index in together:
                result = SetParametersResult(successful=True)
            else:
                result = self._set_one(parameters[index])
            response.results.append(result)
        return response

    def _set_atomically(self, request, response):
        malformed = malformed_parameters(request.parameters)
        if malformed:
            response.result = SetParametersResult(
                successful=False, reason='; '.join(malformed[i] for i in sorted(malformed)))
            return response
        try:
            response.result = self._node.set_parameters_atomically(
                [Parameter.from_parameter_msg(message) for message in request.parameters])
        except ParameterNotDeclaredException as error:
            response.result = SetParametersResult(successful=False, reason=str(error))
        return response


#: ParameterSpec.value_type -> rclpy's parameter type.
PARAMETER_TYPES = {
    'bool': Parameter.Type.BOOL,
    'integer': Parameter.Type.INTEGER,
    'double': Parameter.Type.DOUBLE,
    'string': Parameter.Type.STRING,
    'integer_array': Parameter.Type.INTEGER_ARRAY,
    'double_array': Parameter.Type.DOUBLE_ARRAY,
    'string_array': Parameter.Type.STRING_ARRAY,
}


def parameter_descriptor(spec):
    """The rclpy ``ParameterDescriptor`` of a :class:`~.parameter_table.ParameterSpec`."""
    fields = descriptor_fields(spec)
    descriptor = ParameterDescriptor(
        name=spec.name, type=PARAMETER_TYPES[spec.value_type].value,
        description=fields['description'],
        additional_constraints=fields['additional_constraints'],
        read_only=fields['read_only'])
    if fields['range'] is not None:
        low, high = fields['range']
        descriptor.floating_point_range = [FloatingPointRange(from_value=low, to_value=high,
                                                              step=0.0)]
    elif spec.value_type == 'integer' and spec.minimum is not None and spec.maximum is not None:
        descriptor.integer_range = [IntegerRange(from_value=int(spec.minimum),
                                                 to_value=int(spec.maximum), step=0)]
    return descriptor


def declare_table(node, table):
    """Declare every parameter of ``table`` on ``node``; return the checked values.

    A value typed otherwise by ROS (``W: [30, 30, 30, 5]``, integers, in a
    params file; ``flush_period_s:=1``) is taken in the declared type
    (:meth:`~.parameter_table.ParameterTable.convert`).

    Args:
        node: The rclpy node (its parameter overrides give the values).
        table: A :class:`~.parameter_table.ParameterTable`.

    Returns:
        dict: Parameter name -> value, each checked by the table.

    Raises:
        TakegakiError: A value is invalid (``field`` names the parameter).
    """
    return {spec.name: _declare(node, table, spec) for spec in table}


def _declare(node, table, spec):
    parameter_type = PARAMETER_TYPES[spec.value_type]
    descriptor = parameter_descriptor(spec)
    # An empty list has no inferable type: such a parameter is declared by its type and
    # set after, so a read-only one becomes read-only only once it holds its value.
    settable = copy.copy(descriptor)
    settable.read_only = False
    empty_array = spec.value_type.endswith('_array') and not spec.default
    try:
        if empty_array:
            parameter = node.declare_parameter(spec.name, parameter_type, settable)
        else:
            parameter = node.declare_parameter(spec.name, spec.default, descriptor)
    except InvalidParameterTypeException:
        # Read the override as it is (dynamically typed), then declare it converted.
        probe = node.declare_parameter(spec.name, None,
                                       ParameterDescriptor(dynamic_typing=True))
        value = table.check(spec.name, table.convert(spec.name, probe.value))
        node.undeclare_parameter(spec.name)
        empty_array = spec.value_type.endswith('_array') and not value
        if empty_array:
            node.declare_parameter(spec.name, parameter_type, settable, ignore_override=True)
        else:
            node.declare_parameter(spec.name, value, descriptor, ignore_override=True)
        parameter = node.get_parameter_or(spec.name)
    if parameter.type_ == Parameter.Type.NOT_SET:
        node.set_parameters([Parameter(spec.name, parameter_type, [])])  # an empty array
        parameter = node.get_parameter(spec.name)
    if empty_array and spec.read_only:
        node.set_descriptor(spec.name, descriptor)
    return table.check(spec.name, parameter.value)


def converting_callback(table):
    """A pre-set parameters callback taking values typed otherwise in the declared type.

    Integers for doubles, integer or empty lists for double arrays, numbers for
    strings (:meth:`~.parameter_table.ParameterTable.convert`); nothing is
    checked here (the on-set callback does that once).
    """
    def convert(parameters):
        result = []
        for parameter in parameters:
            spec = table.get(parameter.name)
            if (spec is not None and parameter.type_ != Parameter.Type.NOT_SET
                    and parameter.type_ != PARAMETER_TYPES[spec.value_type]):
                value = table.convert(spec.name, parameter.value)
                try:
                    parameter = Parameter(parameter.name, PARAMETER_TYPES[spec.value_type],
                                          value)
                except (TypeError, ValueError):
                    pass  # rclpy rejects the wrong type with its own reason
            result.append(parameter)
        return result

    return convert


def read_only_after_start(node, name, description):
    """Make the already declared parameter ``name`` of ``node`` read-only from now on.

    For the parameters rclpy declares itself (``use_sim_time``): a later set
    is then refused with rclpy's read-only reason, like the node's own
    read-only parameters, and ``describe_parameters`` reports it read-only.
    """
    node.set_descriptor(name, ParameterDescriptor(
        type=node.get_parameter(name).type_.value, description=description, read_only=True))


def domain_id_problem(environ=None):
    """Why ``ROS_DOMAIN_ID`` in ``environ`` (default ``os.environ``) is unusable, or None.

    Unset or empty is the middleware's default domain (0). rcl itself accepts
    ``-1`` silently (as the default domain) and leaves a domain over
    :data:`MAX_DOMAIN_ID` to the middleware (which fails above 232 without a reason).
    """
    environ = os.environ if environ is None else environ
    text = environ.get('ROS_DOMAIN_ID', '')
    if not text.strip():
        return None
    if not re.fullmatch(r'[0-9]+', text.strip()) or int(text) > MAX_DOMAIN_ID:
        return (f'ROS_DOMAIN_ID={text!r}: expected a whole number 0-{MAX_DOMAIN_ID} (above, '
                "the DDS ports fall into Linux's ephemeral port range)")
    return None


def params_file_problem(args):
    """Why a ``--params-file`` of the ROS arguments in ``args`` cannot be read, or None."""
    in_ros_args = False
    for index, arg in enumerate(args):
        if arg == '--ros-args':
            in_ros_args = True
        elif arg == '--':
            in_ros_args = False
        elif in_ros_args and arg == '--params-file':
            path = args[index + 1] if index + 1 < len(args) else None
            if path is None:
                return '--params-file: expected the path of a parameter file after it'
            if not os.path.isfile(path):
                return f'--params-file {path}: no such file'
            if not os.access(path, os.R_OK):
                return f'--params-file {path}: not readable'
    return None


def take_realtime_settings(node, priority, cpu_latency_us, cpus=()):
    """Apply a node's ``realtime_priority``, ``cpu_dma_latency_us`` and ``cpu_affinity``; log it.

    Where the process may not, the node logs why (a warning) and runs without
    (:mod:`~takegaki_control.ros.realtime_process`).

    Returns:
        int or None: The open PM QoS request (held until the process ends), or None.
    """
    logger = node.get_logger()
    problem = use_cpu_affinity(cpus)
    if problem is not None:
        logger.warning(f'cpu_affinity: {problem}')
    elif cpus:
        logger.info(f'cpu_affinity: every thread on CPU(s) {list(cpus)}')
    problem = use_realtime_priority(priority)
    if problem is not None:
        logger.warning(f'realtime_priority: {problem}')
    elif priority:
        logger.info(f'realtime_priority: every thread under SCHED_FIFO at {priority}')
    request, problem = request_cpu_latency(cpu_latency_us)
    if problem is not None:
        logger.warning(f'cpu_dma_latency_us: {problem}')
    elif request is not None:
        logger.info(f'cpu_dma_latency_us: idle CPUs wake within {cpu_latency_us} us while '
                    'the node runs')
    return request


def one_line(error):
    """An exception as one line; rcl's trailing source locations (``, at file.c:12``) dropped."""
    text = re.sub(r', at \S+:\d+', '', str(error))
    return ' '.join(text.split())


def freeze_start_up_objects():
    """Put what start-up built out of the cyclic garbage collector's reach (``gc.freeze``).

    A node process holds a few hundred thousand objects once it runs (rclpy,
    numpy, numba's compiler, the model, PyBullet's bindings); every full
    collection of the cyclic collector traversed all of them: tens of
    milliseconds in the middle of a cycle, a few times a minute at 1 kHz
    (the samples a cycle keeps, e.g. latency windows and bag chunks, push
    objects through the generations). Frozen, they are never traversed again;
    reference counting still frees everything, and the collector still runs
    on what the running node allocates.

    Returns:
        int: How many objects were frozen.
    """
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


def run_node(name, make_node, spin, args=None, signal_names=('SIGINT', 'SIGTERM'),
             config_errors=()):
    """Start a node process and run it: the whole of a node's ``main()``.

    Stop signals are turned into a :class:`StopRequest` before anything else.
    ``ROS_DOMAIN_ID``, the ``--params-file`` arguments, rclpy's own argument
    parsing and the node's construction are checked in that order; the first
    failure is logged as ``not starting: <reason>`` on one line and gives
    :data:`EXIT_CONFIG_ERROR`, with no traceback. The objects of a started node
    are then frozen (:func:`freeze_start_up_objects`) before it spins.

    Args:
        name: Logger name for start-up errors (the node's name).
        make_node: Called with no arguments once rclpy is initialised; returns the node.
            A :class:`~takegaki_control.errors.TakegakiError`, an rclpy
            ``ParameterException``, an ``RCLError`` (e.g. an invalid name) or one
            of ``config_errors`` it raises is a start-up error.
        spin: ``spin(node, stop)`` runs the node until ``stop.requested`` (or its
            own end), tears it down and returns the exit status. Ctrl-C and an
            external rclpy shutdown inside it give :data:`EXIT_OK`.
        args: Command-line arguments (default ``sys.argv``).
        signal_names: Signals that request a stop.
        config_errors: Further exception types of ``make_node`` that mean an
            unusable configuration (e.g. ``OSError`` for the recorder's directory).

    Returns:
        int: The exit status.
    """
    stop = StopRequest(signal_names)
    logger = rclpy.logging.get_logger(name)
    problem = domain_id_problem() or params_file_problem(
        list(sys.argv if args is None else args))
    if problem is not None:
        logger.error(f'not starting: {problem}')
        return EXIT_CONFIG_ERROR
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except _rclpy.RCLError as error:
        logger.error(f'not starting: invalid ROS arguments ({one_line(error)})')
        return EXIT_CONFIG_ERROR
    try:
        node = make_node()
    except (TakegakiError, ParameterException, _rclpy.RCLError, *config_errors) as error:
        logger.error(f'not starting: {one_line(error)}')
        rclpy.try_shutdown()
        return EXIT_CONFIG_ERROR
    except BaseException:
        rclpy.try_shutdown()
        raise
    freeze_start_up_objects()
    try:
        return spin(node, stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        return EXIT_OK
    finally:
        rclpy.try_shutdown()
