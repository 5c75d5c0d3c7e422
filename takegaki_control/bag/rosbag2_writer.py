"""A rosbag2 (Jazzy, MCAP storage) bag writer that needs no ROS installation.

The layout is what ``ros2 bag record -s mcap`` leaves: a directory holding
``<name>_0.mcap`` (profile ``ros2``, schema encoding ``ros2msg`` with the
complete message definition, message encoding ``cdr``, channel metadata
``offered_qos_profiles`` and ``topic_type_hash``) and a version 9
``metadata.yaml`` written on :meth:`Rosbag2Writer.close`. As rosbag2 Jazzy's
MCAP storage does, the file also holds the same metadata: a Metadata record
named ``rosbag2`` whose ``serialized_metadata`` is the YAML of the
``rosbag2_bagfile_information`` map, so a bag whose ``metadata.yaml`` is lost
still reads as version 9 (:func:`~takegaki_control.bag.rosbag2_reader.bag_info`,
:func:`~takegaki_control.bag.rosbag2_reader.recover_bag`).

Crash safety: messages are grouped in small chunks (64 KiB, and at most
``chunk_interval_s`` of wall time) and every finished chunk goes straight to
the operating system (no user-space buffering), so a killed recorder loses at
most the chunk in progress; :func:`~takegaki_control.bag.rosbag2_reader.recover_bag`
turns what is left into a valid bag.

Not thread-safe: serialise calls (one executor thread, or a lock of your own).
"""

import os
import time

from mcap.writer import CompressionType, LIBRARY_IDENTIFIER, Writer

from takegaki_control.bag.cdr import CdrSerializer
from takegaki_control.bag.message_definitions import canonical_type_name
from takegaki_control.bag.message_definitions import message_definition
from takegaki_control.bag.message_definitions import type_description_hash
from takegaki_control.bag.metadata import BagMetadata, FileInformation
from takegaki_control.bag.metadata import METADATA_FILENAME, TopicInformation
from takegaki_control.bag.qos import as_qos_profiles, offered_qos_profiles_string
from takegaki_control.errors import ConfigError, ConfigTypeError, InputError

#: Header ``library`` string of the MCAP files written here.
LIBRARY = f'takegaki_control rosbag2_writer; {LIBRARY_IDENTIFIER}'

#: Name and key of the MCAP Metadata record holding the bag's metadata (rosbag2_storage_mcap).
METADATA_RECORD = 'rosbag2'
METADATA_RECORD_KEY = 'serialized_metadata'

#: rosbag2's own MCAP default. The writer keeps one index entry (about 1 KiB) per
#: chunk until the summary is written, so small chunks make a long recording's
#: memory grow: 64 KiB chunks at 1 kHz grew the recorder by 0.36 MiB per minute.
DEFAULT_CHUNK_SIZE_BYTES = 768 * 1024
DEFAULT_CHUNK_INTERVAL_S = 1.0

# opcode (1) + record length (8) + channel id (2) + sequence (4) + log and publish time (16)
_MESSAGE_RECORD_OVERHEAD = 31
_TIME_LIMIT = 1 << 64
_BYTES_TYPES = (bytes, bytearray, memoryview)
_COMPRESSION = {None: CompressionType.NONE, 'none': CompressionType.NONE, '': CompressionType.NONE,
                'lz4': CompressionType.LZ4, 'zstd': CompressionType.ZSTD}


def _checked_time(field, value):
    """Return a time as int ns, accepting integral numbers (numpy ints); else raise."""
    if isinstance(value, bool) or not hasattr(value, '__index__'):
        raise InputError(field, value, 'expected an integer time in ns')
    value = int(value)
    if not 0 <= value < _TIME_LIMIT:
        raise InputError(field, value, 'expected 0 <= ns < 2**64')
    return value


def serialized_metadata(metadata):
    """The ``serialized_metadata`` text of a bag: the ``rosbag2_bagfile_information`` map.

    rosbag2's MCAP storage stores the encoded ``BagMetadata`` node, i.e.
    ``metadata.yaml`` without its top-level key.
    """
    lines = metadata.to_yaml().split('\n')[1:]
    return '\n'.join(line[2:] for line in lines)


def parse_serialized_metadata(text):
    """Parse a ``serialized_metadata`` text into a :class:`BagMetadata`.

    Raises:
        ConfigError: not rosbag2 metadata.
    """
    indented = '\n'.join('  ' + line for line in text.split('\n'))
    return BagMetadata.from_yaml('rosbag2_bagfile_information:\n' + indented)


class _UnbufferedFile:
    """Write-only file whose every write reaches the OS at once (what mcap's Writer needs)."""

    def __init__(self, path):
        self._file = open(path, 'xb', buffering=0)
        self._position = 0

    def write(self, data):
        view = memoryview(data)
        total = len(view)
        while view:
            written = self._file.write(view)
            view = view[written:]
        self._position += total
        return total

    def tell(self):
        return self._position

    def flush(self):
        pass

    def fsync(self):
        os.fsync(self._file.fileno())

    def close(self):
        self._file.close()


class _Topic:
    __slots__ = ('name', 'type_name', 'channel_id', 'qos_profiles', 'type_hash',
                 'serializer', 'definition', 'message_count')

    def __init__(self, name, type_name, channel_id, qos_profiles, type_hash, definition):
        self.name = name
        self.type_name = type_name
        self.channel_id = channel_id
        self.qos_profiles = qos_profiles
        self.type_hash = type_hash
        self.definition = definition
        self.serializer = None
        self.message_count = 0


class Rosbag2Writer:
    """Writes a rosbag2 bag directory with one MCAP file.

    Args:
        bag_dir: Directory to create (its parent is created too); it must not
            already hold a bag.
        chunk_size_bytes: Target uncompressed chunk size (bytes); a killed
            writer loses at most about this much.
        compression: ``None`` | ``'lz4'`` | ``'zstd'`` chunk compression.
        chunk_interval_s: A chunk is also closed once it is this old (wall
            time, checked on each write), so a slow stream loses at most this
            much; ``None`` disables the limit.
        custom_data: ``custom_data`` map of ``metadata.yaml`` (str -> str).
        fsync_chunks: ``fsync`` after every chunk (survives power loss, costs I/O).

    Raises:
        ConfigError: invalid argument, or ``bag_dir`` already holds a bag.
    """

    def __init__(self, bag_dir, chunk_size_bytes=DEFAULT_CHUNK_SIZE_BYTES, compression=None,
                 chunk_interval_s=DEFAULT_CHUNK_INTERVAL_S, custom_data=None,
                 fsync_chunks=False):
        if isinstance(chunk_size_bytes, bool) or not isinstance(chunk_size_bytes, int):
            raise ConfigTypeError('chunk_size_bytes', chunk_size_bytes, 'int')
        if chunk_size_bytes < 1:
            raise ConfigError('chunk_size_bytes', chunk_size_bytes, 'expected >= 1 byte')
        if compression not in _COMPRESSION:
            raise ConfigError('compression', compression, "expected None, 'lz4' or 'zstd'")
        if chunk_interval_s is not None and not (
                isinstance(chunk_interval_s, (int, float)) and chunk_interval_s > 0):
            raise ConfigError('chunk_interval_s', chunk_interval_s, 'expected None or > 0 s')
        custom_data = dict(custom_data or {})
        for key, value in custom_data.items():
            if not isinstance(key, str) or not isinstance(value, str):
                raise ConfigTypeError(f'custom_data[{key!r}]', value, 'str keys and values')

        self.bag_dir = os.path.abspath(os.fspath(bag_dir))
        name = os.path.basename(os.path.normpath(self.bag_dir))
        self.relative_file_path = f'{name}_0.mcap'
        self.mcap_path = os.path.join(self.bag_dir, self.relative_file_path)
        if os.path.exists(os.path.join(self.bag_dir, METADATA_FILENAME)) or os.path.exists(
                self.mcap_path):
            raise ConfigError('bag_dir', self.bag_dir, 'already holds a bag')
        os.makedirs(self.bag_dir, exist_ok=True)

        self._custom_data = custom_data
        self._chunk_size = chunk_size_bytes
        self._chunk_interval_ns = (None if chunk_interval_s is None
                                   else int(chunk_interval_s * 1e9))
        self._fsync = bool(fsync_chunks)
        try:
            self._stream = _UnbufferedFile(self.mcap_path)
        except FileExistsError:
            raise ConfigError('bag_dir', self.bag_dir, 'already holds a bag')
        try:
            self._mcap = Writer(self._stream, chunk_size=1 << 62,
                                compression=_COMPRESSION[compression], enable_crcs=True)
        except Exception as exc:  # mcap raises when the compressor module is missing
            self._stream.close()
            os.remove(self.mcap_path)
            raise ConfigError('compression', compression, f'not available: {exc}')
        self._mcap.start(profile='ros2', library=LIBRARY)
        self._topics = {}
        self._schema_ids = {}
        self._chunk_bytes = 0
        self._chunk_started_ns = None
        self._message_count = 0
        self._start_ns = None
        self._end_ns = None
        self._closed = False
        self.metadata = None

    # -- topics ---------------------------------------------------------------------------

    def add_topic(self, topic, type_name, qos=None, definition=None, type_hash=None):
        """Declare a topic (idempotent for the same type).

        Args:
            topic: Topic name, e.g. ``/joint_states``.
            type_name: ``pkg/msg/Name`` (``pkg/Name`` accepted).
            qos: Offered QoS: None (rosbag2's default: keep_last 10, reliable,
                volatile), a :class:`~takegaki_control.bag.qos.QosProfile`, a dict,
                an rclpy ``QoSProfile`` or a list of them (one per publisher).
            definition: Complete ``ros2msg`` definition; default: looked up.
            type_hash: RIHS01 type hash; default: looked up (``''`` if unknown).

        Returns:
            The MCAP channel id.

        Raises:
            ConfigError: bad name, unknown type, or topic re-declared with another type.
        """
        self._check_open()
        if not isinstance(topic, str) or not topic:
            raise ConfigError('topic', topic, 'expected a non-empty topic name')
        type_name = canonical_type_name(type_name)
        existing = self._topics.get(topic)
        if existing is not None:
            if existing.type_name != type_name:
                raise ConfigError('topic', topic,
                                  f'already recorded as {existing.type_name}, not {type_name}')
            return existing.channel_id
        profiles = as_qos_profiles(qos)
        if definition is None:
            definition = message_definition(type_name)
        if type_hash is None:
            type_hash = type_description_hash(type_name)
        schema_id = self._schema_ids.get(type_name)
        if schema_id is None:
            schema_id = self._mcap.register_schema(type_name, 'ros2msg', definition.encode())
            self._schema_ids[type_name] = schema_id
            self._chunk_bytes += len(definition) + 64
        channel_id = self._mcap.register_channel(
            topic=topic, message_encoding='cdr', schema_id=schema_id,
            metadata={'offered_qos_profiles': offered_qos_profiles_string(profiles),
                      'topic_type_hash': type_hash})
        self._chunk_bytes += 512
        self._topics[topic] = _Topic(topic, type_name, channel_id, profiles, type_hash,
                                     definition)
        return channel_id

    @property
    def topics(self):
        """Dict topic name -> message type of the declared topics."""
        return {name: t.type_name for name, t in self._topics.items()}

    @property
    def message_count(self):
        """Messages written so far."""
        return self._message_count

    # -- writing --------------------------------------------------------------------------

    def write(self, topic, cdr_bytes, log_time_ns, publish_time_ns=None):
        """Append one already-serialized message (hot path).

        Args:
            topic: A topic declared with :meth:`add_topic`.
            cdr_bytes: CDR payload with its encapsulation header (what an rclpy
                ``raw=True`` subscription delivers).
            log_time_ns: Receive time (ns since epoch, or sim time).
            publish_time_ns: Publish time (ns); default ``log_time_ns``.

        Raises:
            InputError: unknown topic, closed writer, a time that is not an
                integer in [0, 2**64) ns, or a payload that is not bytes-like.
                Nothing is written then.
        """
        entry = self._topics.get(topic)
        if entry is None or self._closed:
            self._reject(topic)
        # Validate before mcap touches its buffers: a failure inside add_message would
        # leave a half-written record in the chunk.
        if log_time_ns.__class__ is not int or not 0 <= log_time_ns < _TIME_LIMIT:
            log_time_ns = _checked_time('log_time_ns', log_time_ns)
        if publish_time_ns is None:
            publish_time_ns = log_time_ns
        elif publish_time_ns.__class__ is not int or not 0 <= publish_time_ns < _TIME_LIMIT:
            publish_time_ns = _checked_time('publish_time_ns', publish_time_ns)
        if not isinstance(cdr_bytes, _BYTES_TYPES):
            raise InputError('cdr_bytes', type(cdr_bytes).__name__, 'expected bytes')
        self._mcap.add_message(entry.channel_id, log_time_ns, cdr_bytes, publish_time_ns)
        entry.message_count += 1
        self._message_count += 1
        if self._start_ns is None:
            self._start_ns = self._end_ns = log_time_ns
            self._chunk_started_ns = time.monotonic_ns()
        elif log_time_ns > self._end_ns:
            self._end_ns = log_time_ns
        elif log_time_ns < self._start_ns:
            self._start_ns = log_time_ns
        self._chunk_bytes += len(cdr_bytes) + _MESSAGE_RECORD_OVERHEAD
        if self._chunk_bytes >= self._chunk_size:
            self._end_chunk()
        elif self._chunk_interval_ns is not None:
            now = time.monotonic_ns()
            if self._chunk_started_ns is None:
                self._chunk_started_ns = now
            elif now - self._chunk_started_ns >= self._chunk_interval_ns:
                self._end_chunk()

    def write_message(self, topic, message, log_time_ns, publish_time_ns=None):
        """Serialize a message (no rclpy needed) and append it.

        Args:
            topic: A topic declared with :meth:`add_topic`.
            message: dict, object with attributes (rclpy message, namespace,
                decoded message) or a mix; missing fields take defaults.
            log_time_ns: Receive time (ns).
            publish_time_ns: Publish time (ns); default ``log_time_ns``.

        Raises:
            InputError: unknown topic, closed writer, or a field that cannot be serialized.
        """
        entry = self._topics.get(topic)
        if entry is None or self._closed:
            self._reject(topic)
        serializer = entry.serializer
        if serializer is None:
            serializer = entry.serializer = CdrSerializer(entry.type_name, entry.definition)
        self.write(topic, serializer.serialize(message), log_time_ns, publish_time_ns)

    def serializer(self, topic):
        """Return the :class:`~takegaki_control.bag.cdr.CdrSerializer` of a declared topic."""
        entry = self._topics.get(topic)
        if entry is None:
            self._reject(topic)
        if entry.serializer is None:
            entry.serializer = CdrSerializer(entry.type_name, entry.definition)
        return entry.serializer

    def flush(self):
        """End the chunk in progress and hand everything written so far to the OS."""
        self._check_open()
        self._end_chunk()

    def _end_chunk(self):
        self._mcap.flush()
        if self._fsync:
            self._stream.fsync()
        self._chunk_bytes = 0
        self._chunk_started_ns = None

    def _reject(self, topic):
        if self._closed:
            raise InputError('bag', self.bag_dir, 'the writer is closed')
        raise InputError('topic', topic, 'not declared with add_topic()')

    def _check_open(self):
        if self._closed:
            raise InputError('bag', self.bag_dir, 'the writer is closed')

    # -- closing --------------------------------------------------------------------------

    def close(self):
        """Finish the MCAP file and write ``metadata.yaml`` (idempotent).

        Returns:
            The :class:`~takegaki_control.bag.metadata.BagMetadata` written.
        """
        if self._closed:
            return self.metadata
        self._closed = True
        self.metadata = self._build_metadata()
        try:
            self._mcap.add_metadata(METADATA_RECORD,
                                    {METADATA_RECORD_KEY: serialized_metadata(self.metadata)})
            self._mcap.finish()
            if self._fsync:
                self._stream.fsync()
        finally:
            self._stream.close()
        self.metadata.save(self.bag_dir)
        return self.metadata

    def _build_metadata(self):
        start = self._start_ns or 0
        duration = (self._end_ns - self._start_ns) if self._start_ns is not None else 0
        topics = [TopicInformation(
            name=t.name, type_name=t.type_name, serialization_format='cdr',
            offered_qos_profiles=list(t.qos_profiles), type_description_hash=t.type_hash,
            message_count=t.message_count) for t in self._topics.values()]
        return BagMetadata(
            duration_ns=duration, starting_time_ns=start, message_count=self._message_count,
            topics=topics, relative_file_paths=[self.relative_file_path],
            files=[FileInformation(self.relative_file_path, start, duration,
                                   self._message_count)],
            custom_data=dict(self._custom_data))

    @property
    def closed(self):
        """True once :meth:`close` has run."""
        return self._closed

    def __enter__(self):
        """Return the writer itself."""
        return self

    def __exit__(self, exc_type, exc, traceback):
        """Close the bag, also when the block raised (what was written is kept)."""
        self.close()
        return False
