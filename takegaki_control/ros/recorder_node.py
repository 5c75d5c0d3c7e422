"""Recorder node: the run's topics into a rosbag2 bag (MCAP storage), via the ROS-free bag layer.

Listed topics are subscribed as soon as a publisher of theirs appears in the
graph, with the type the graph reports and a QoS matching what the publishers
offer; messages arrive serialized (``raw=True``) and go to
:class:`~takegaki_control.bag.Rosbag2Writer` as they are, with no
re-serialization. A steady-clock timer flushes the writer every
``flush_period_s``, so a killed recorder leaves a bag that
:func:`~takegaki_control.bag.recover_bag` repairs, losing at most the last
flush period. SIGINT, SIGTERM and SIGHUP finalise the bag (``metadata.yaml``)
and exit 0. Callbacks run on rclpy's EventsExecutor when available (several
times less CPU per message than the single-threaded executor).

Log times (``log_time:=clock``, the default): system time, or with
``use_sim_time`` the simulation time taken from the ``/clock`` messages it
records (the stamp of the latest one, decoded from their CDR): the recorder
holds no ``/clock`` subscription of its own (rclpy's time source would add
one, a second message per cycle that only the recorder needs). Only a
recorder told to use sim time without recording ``/clock`` subscribes it for
its clock. Topics listed in ``best_effort_topics`` are read best effort
whatever is offered, so their writers never resend to the recorder nor wait
for it (``takegaki run --realtime`` lists the per-cycle ones).
With ``log_time:=stamp`` each message is logged at its own leading stamp
(``header.stamp``; a type without one at the latest stamp seen), so the
recorder needs no ``/clock`` at all: ``takegaki run`` records that way, one
message per cycle fewer for the recorder to take.

Run: ``recorder --ros-args -p output_dir:=RUN/bag`` (see ``docs/recorder.md``).
"""

import importlib
import os
import struct
import sys
import time

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import NameValidationException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from takegaki_control.bag import message_definition, QosProfile, Rosbag2Writer
from takegaki_control.bag.rosbag2_writer import DEFAULT_CHUNK_SIZE_BYTES
from takegaki_control.errors import ConfigError, ConfigTypeError, EXIT_OK
from takegaki_control.ros.node_runtime import (declare_table, GuardedParameterService,
                                               make_executor, read_only_after_start, run_node,
                                               shut_down, spin_until_stopped)
from takegaki_control.ros.parameter_table import ParameterSpec, ParameterTable
from takegaki_control.ros.wire import CLOCK, RUN_TOPICS

#: SPEC 3.3 topics, the servo's adaptive gains, and the parameter events that make a
#: run's gain changes replayable.
DEFAULT_TOPICS = RUN_TOPICS
DEFAULT_FLUSH_PERIOD_S = 0.5
DEFAULT_DISCOVERY_PERIOD_S = 0.1
#: Reader history (messages) per topic: ~1 s of slack for a 1 kHz stream.
DEFAULT_SUBSCRIPTION_DEPTH = 1000

#: The recorder's parameters, all read-only after start.
PARAMETERS = ParameterTable((
    ParameterSpec('output_dir', 'string', '', '',
                  'bag directory to create (must not exist or be empty)', apply='startup'),
    ParameterSpec('topics', 'string_array', list(DEFAULT_TOPICS), '',
                  'topics to record (names are expanded and remapped)', apply='startup'),
    ParameterSpec('chunk_size_bytes', 'integer', DEFAULT_CHUNK_SIZE_BYTES, 'bytes',
                  'MCAP chunk size; a chunk reaches disk when full', apply='startup'),
    ParameterSpec('flush_period_s', 'double', DEFAULT_FLUSH_PERIOD_S, 's',
                  'wall-clock period of writer flushes; a kill loses at most this',
                  minimum=0.0, above_minimum=True, apply='startup'),
    ParameterSpec('discovery_period_s', 'double', DEFAULT_DISCOVERY_PERIOD_S, 's',
                  'wall-clock period of polling the graph for listed topics',
                  minimum=0.0, above_minimum=True, apply='startup'),
    ParameterSpec('subscription_depth', 'integer', DEFAULT_SUBSCRIPTION_DEPTH, 'messages',
                  'keep-last reader history per topic; 0: keep all', minimum=0,
                  apply='startup'),
    ParameterSpec('best_effort_topics', 'string_array', [''], '',
                  'topics read best effort whatever the publishers offer: their writers '
                  'then never resend to the recorder nor wait for its acknowledgements',
                  apply='startup'),
    ParameterSpec('log_time', 'string', 'clock', '',
                  "log time of each message: 'clock', the node's clock when it arrives (sim "
                  "time from /clock with use_sim_time); 'stamp', the message's own leading "
                  'stamp (header.stamp), for a type without one the latest stamp seen: no '
                  '/clock message is needed per cycle (run it with use_sim_time false)',
                  apply='startup'),
    ParameterSpec('custom_data', 'string_array', [''], '',
                  'KEY=VALUE entries for custom_data of metadata.yaml '
                  '(as ros2 bag record --custom-data)', apply='startup'),
), 'recorder')

# How long a stop request keeps taking messages already queued in the readers.
_DRAIN_LIMIT_S = 1.0
_DRAIN_IDLE_ROUNDS = 2
_STOP_SIGNALS = ('SIGINT', 'SIGTERM', 'SIGHUP')


_TIME_LE, _TIME_BE = struct.Struct('<iI'), struct.Struct('>iI')
_CDR_HEADER_BYTES = 4


def clock_stamp_ns(cdr_bytes):
    """The time of a serialized ``rosgraph_msgs/Clock`` (CDR with encapsulation header), ns.

    The message is one ``builtin_interfaces/Time`` (int32 sec, uint32 nanosec)
    right after the 4-byte encapsulation header, whose second byte says the
    byte order (1: little endian).

    Returns:
        int, or None for a payload too short to hold a time or a negative time.
    """
    if len(cdr_bytes) < _CDR_HEADER_BYTES + _TIME_LE.size:
        return None
    layout = _TIME_LE if cdr_bytes[1] & 1 else _TIME_BE
    sec, nanosec = layout.unpack_from(cdr_bytes, _CDR_HEADER_BYTES)
    t_ns = sec * 1_000_000_000 + nanosec
    return t_ns if t_ns >= 0 else None


#: Field types whose value is (or begins with) a ``builtin_interfaces/Time``.
_STAMP_TYPES = ('std_msgs/Header', 'Header', 'builtin_interfaces/Time', 'time')
LOG_TIME_SOURCES = ('clock', 'stamp')


def leads_with_stamp(definition):
    """True if the first field of a ``ros2msg`` definition is a Header or a Time.

    Such a message's CDR holds that time right after the encapsulation header,
    where :func:`clock_stamp_ns` reads it.
    """
    for line in definition.splitlines():
        line = line.partition('#')[0].strip()
        if not line or '=' in line:
            continue  # blank, comment or constant
        return line.split()[0] in _STAMP_TYPES
    return False


def _message_class(type_name):
    """Import the Python class of ``pkg/msg/Name``."""
    package, _, name = type_name.partition('/msg/')
    if not package or not name or '/' in name:
        raise ImportError(f'not a message type name: {type_name!r}')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def subscription_qos(offered, depth, best_effort=False):
    """Return the subscription QoS that matches every offered publisher profile.

    As rosbag2 adapts to offers: reliable only if every publisher is reliable,
    transient-local only if every publisher is; keep-last ``depth`` history, or
    keep-all for ``depth`` 0 (a full reader then stops acknowledging, so a keep-all
    writer keeps the samples instead of the reader overwriting them); deadline,
    lifespan and liveliness left at the defaults, which accept any offer.

    With ``best_effort``: best effort and volatile whatever is offered (a
    reliable writer then sends each sample to the recorder once, and neither
    resends nor waits for it).

    Args:
        offered: rclpy ``QoSProfile`` of each publisher (non-empty).
        depth: Reader history depth (messages); 0: keep all.
        best_effort: Read best effort (volatile).

    Returns:
        rclpy ``QoSProfile``.
    """
    reliable = not best_effort and all(
        p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
    transient = not best_effort and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST if depth else HistoryPolicy.KEEP_ALL, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE)


def check_output_dir(output_dir):
    """Validate the bag directory: given, and not an existing non-empty directory or a file.

    Raises:
        ConfigError: naming ``output_dir``.
    """
    if not output_dir:
        raise ConfigError('output_dir', output_dir,
                          'required: the bag directory to create (-p output_dir:=DIR)')
    if os.path.isdir(output_dir):
        if os.listdir(output_dir):
            raise ConfigError('output_dir', output_dir,
                              'exists and is not empty; refusing to overwrite it '
                              '(choose a new directory)')
    elif os.path.lexists(output_dir):
        raise ConfigError('output_dir', output_dir, 'exists and is not a directory')


def parse_custom_data(entries):
    """The ``custom_data`` map from ``KEY=VALUE`` strings (empty strings are skipped).

    Raises:
        ConfigError: naming ``custom_data``, for an entry without ``=`` or an empty key.
    """
    if isinstance(entries, str) or not isinstance(entries, (list, tuple)):
        raise ConfigTypeError('custom_data', entries, 'a string array of KEY=VALUE entries')
    custom_data = {}
    for entry in entries:
        if not isinstance(entry, str):
            raise ConfigTypeError('custom_data', entries, 'a string array of KEY=VALUE entries')
        if not entry:
            continue
        key, separator, value = entry.partition('=')
        if not separator or not key:
            raise ConfigError('custom_data', entry, 'expected KEY=VALUE')
        custom_data[key] = value
    return custom_data


class RecorderNode(Node):
    """Records listed topics into a rosbag2 MCAP bag, subscribing as publishers appear.

    Parameters (read-only after start): ``output_dir`` (string, required),
    ``topics`` (string array), ``chunk_size_bytes`` (int), ``flush_period_s``,
    ``discovery_period_s`` (double, s), ``subscription_depth`` (int),
    ``best_effort_topics``, ``custom_data`` (string arrays).

    Args:
        **kwargs: Passed to :class:`rclpy.node.Node` (e.g. ``context``,
            ``parameter_overrides``).

    Raises:
        ConfigError: invalid parameter or unusable ``output_dir`` (nothing is created then).
    """

    def __init__(self, **kwargs):
        start_services = kwargs.pop('start_parameter_services', True)
        super().__init__('recorder', start_parameter_services=False, **kwargs)
        if start_services:
            self._parameter_service = GuardedParameterService(self)
        read_only_after_start(self, 'use_sim_time',
                              'log times on /clock (true) or system time (false); fixed at '
                              'start, or the bag would mix the two time bases')
        values = declare_table(self, PARAMETERS)
        output_dir = values['output_dir']
        self.flush_period_s = values['flush_period_s']
        self.discovery_period_s = values['discovery_period_s']
        self.subscription_depth = values['subscription_depth']
        custom_data = parse_custom_data(values['custom_data'])
        self.log_time = values['log_time']
        if self.log_time not in LOG_TIME_SOURCES:
            raise ConfigError('log_time', self.log_time, f'expected one of {LOG_TIME_SOURCES}')

        self.topics = self._resolved('topics', values['topics'])
        self.best_effort_topics = set(self._resolved('best_effort_topics',
                                                     values['best_effort_topics']))

        check_output_dir(output_dir)
        self.output_dir = os.path.abspath(output_dir)
        self.writer = Rosbag2Writer(self.output_dir, chunk_size_bytes=values['chunk_size_bytes'],
                                    chunk_interval_s=self.flush_period_s,
                                    custom_data=custom_data)
        self._awaited_topics = list(self.topics)
        self._given_up = set()
        self._subscriptions_by_topic = {}
        self._unflushed = False
        # Sim time from the recorded /clock: rclpy's time source subscribed /clock a second
        # time (one more message per cycle, for the recorder alone); it is switched off.
        self.sim_time_from_recorded_clock = (
            self.log_time == 'clock' and self.get_parameter('use_sim_time').value
            and CLOCK in self.topics)
        self._sim_now_ns = 0
        if self.sim_time_from_recorded_clock:
            self._time_source.ros_time_is_active = False  # destroys its /clock subscription
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._flush_timer = self.create_timer(self.flush_period_s, self.flush, clock=steady)
        self._discovery_timer = self.create_timer(self.discovery_period_s, self.discover,
                                                  clock=steady)
        self.get_logger().info(
            f'Recording {len(self.topics)} topics into {self.output_dir} '
            f'(flush every {self.flush_period_s} s)')
        self.discover()

    def _resolved(self, field, topics):
        """The listed topic names expanded and remapped, each once (empty names skipped)."""
        resolved = []
        for topic in topics:
            if not topic:
                continue
            try:
                name = self.resolve_topic_name(topic)
            except NameValidationException as exc:
                raise ConfigError(field, topic, f'not a valid topic name: {exc}')
            if name not in resolved:
                resolved.append(name)
        return resolved

    # -- discovery ------------------------------------------------------------------------

    def discover(self):
        """Subscribe to every listed topic that now has a publisher (timer callback)."""
        if not self._awaited_topics or self.writer.closed:
            return
        known = dict(self.get_topic_names_and_types())
        for topic in list(self._awaited_topics):
            if topic in known:
                publishers = self.get_publishers_info_by_topic(topic)
                if publishers:  # a topic seen only through subscribers waits for its type
                    self._subscribe(topic, publishers)
        if not self._awaited_topics:
            self._discovery_timer.cancel()

    def _subscribe(self, topic, publishers):
        type_name = publishers[0].topic_type
        types = sorted({p.topic_type for p in publishers})
        if len(types) > 1:
            self.get_logger().warning(
                f'{topic}: publishers disagree on the type {types}; recording {type_name}')
        try:
            message_class = _message_class(type_name)
        except (ImportError, AttributeError) as exc:
            if topic not in self._given_up:
                self._given_up.add(topic)
                self.get_logger().error(
                    f'{topic}: cannot import message type {type_name} ({exc}); '
                    'not recorded until its Python package is installed')
            return
        try:
            definition = message_definition(type_name)
        except ConfigError as exc:
            definition = ''
            self.get_logger().warning(
                f'{topic}: {exc}; recorded with an empty schema (raw CDR only)')
        offered = [p.qos_profile for p in publishers]
        self.writer.add_topic(topic, type_name, qos=[QosProfile.from_rclpy(p) for p in offered],
                              definition=definition)
        qos = subscription_qos(offered, self.subscription_depth,
                               best_effort=topic in self.best_effort_topics)
        self._subscriptions_by_topic[topic] = self.create_subscription(
            message_class, topic, self._make_callback(topic, leads_with_stamp(definition)),
            qos, raw=True,
            event_callbacks=SubscriptionEventCallbacks(
                incompatible_qos=self._make_incompatible_callback(topic),
                use_default_callbacks=False))
        self._awaited_topics.remove(topic)
        self._given_up.discard(topic)
        self.get_logger().info(
            f'Recording {topic} [{type_name}] {qos.reliability.name.lower()}/'
            f'{qos.durability.name.lower()} ({len(publishers)} publisher(s))')

    def _make_callback(self, topic, stamped=False):
        write = self.writer.write

        # One argument: rclpy's EventsExecutor (Jazzy 7.1) fails on message-info callbacks,
        # so publish time = log time, as in rosbag2 before Jazzy.
        if self.log_time == 'stamp':
            if stamped:
                def callback(cdr_bytes):
                    t_ns = clock_stamp_ns(cdr_bytes)
                    if t_ns is None:
                        t_ns = self._sim_now_ns
                    elif t_ns > self._sim_now_ns:
                        self._sim_now_ns = t_ns
                    write(topic, cdr_bytes, t_ns)
                    self._unflushed = True
            else:
                def callback(cdr_bytes):
                    write(topic, cdr_bytes, self._sim_now_ns)
                    self._unflushed = True
        elif not self.sim_time_from_recorded_clock:
            if self.get_parameter('use_sim_time').value:
                clock = self.get_clock()

                def callback(cdr_bytes):
                    write(topic, cdr_bytes, clock.now().nanoseconds)
                    self._unflushed = True
            else:
                wall_ns = time.time_ns  # the node's system clock

                def callback(cdr_bytes):
                    write(topic, cdr_bytes, wall_ns())
                    self._unflushed = True
        elif topic == CLOCK:
            def callback(cdr_bytes):
                t_ns = clock_stamp_ns(cdr_bytes)
                if t_ns is not None:  # the latest, as rclpy's time source takes it
                    self._sim_now_ns = t_ns
                write(topic, cdr_bytes, self._sim_now_ns)
                self._unflushed = True
        else:
            def callback(cdr_bytes):
                write(topic, cdr_bytes, self._sim_now_ns)
                self._unflushed = True

        return callback

    def _make_incompatible_callback(self, topic):
        def callback(event):
            self.get_logger().warning(
                f'{topic}: a publisher offers QoS incompatible with the recording '
                f'subscription (policy {event.last_policy_kind.name}); its messages are '
                'not recorded. Give all publishers of a topic the same QoS.')

        return callback

    # -- writing --------------------------------------------------------------------------

    def flush(self):
        """Hand everything received so far to the OS (timer callback)."""
        if self._unflushed and not self.writer.closed:
            self.writer.flush()
            self._unflushed = False

    @property
    def message_count(self):
        """Messages recorded so far."""
        return self.writer.message_count

    def drain(self, executor, limit_s=_DRAIN_LIMIT_S):
        """Take the messages already queued in the readers, for at most ``limit_s`` (wall).

        Returns once the executor found nothing to record in two rounds in a row.
        """
        deadline = time.monotonic() + limit_s
        idle_rounds = 0
        while idle_rounds < _DRAIN_IDLE_ROUNDS and time.monotonic() < deadline:
            before = self.writer.message_count
            executor.spin_once(timeout_sec=0.05)
            idle_rounds = idle_rounds + 1 if self.writer.message_count == before else 0

    def close(self):
        """Finalise the bag (``metadata.yaml``); idempotent.

        Returns:
            The :class:`~takegaki_control.bag.BagMetadata` written.
        """
        if self.writer.closed:
            return self.writer.metadata
        self._flush_timer.cancel()
        self._discovery_timer.cancel()
        metadata = self.writer.close()
        self.get_logger().info(
            f'Bag closed: {metadata.message_count} messages on '
            f'{len(metadata.topics)} topics in {self.output_dir}')
        return metadata


def _record(node, stop):
    """Spin the recorder until a stop request, take what is queued, finalise the bag."""
    executor = make_executor()
    executor.add_node(node)
    try:
        spin_until_stopped(executor, stop)
        if rclpy.ok():
            node.drain(executor)
    finally:
        node.close()
        shut_down(executor, node)
    return EXIT_OK


def main(args=None):
    """Run the recorder until SIGINT/SIGTERM/SIGHUP, then finalise the bag.

    Args:
        args: Command-line arguments for rclpy (default ``sys.argv``).

    Returns:
        0 on a clean stop, 2 if it cannot start: an invalid configuration (e.g. an
        existing ``output_dir``, or one that cannot be created), parameter file,
        ROS arguments or ``ROS_DOMAIN_ID`` (the reason is logged).
    """
    return run_node('recorder', RecorderNode, _record, args, signal_names=_STOP_SIGNALS,
                    config_errors=(OSError,))


if __name__ == '__main__':
    sys.exit(main())
