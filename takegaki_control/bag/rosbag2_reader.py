"""Reading and recovering rosbag2 MCAP bags without ROS.

* :func:`read_bag` yields ``(topic, log_time_ns, message)`` with messages
  decoded by mcap_ros2 from the schema in the file (attribute access:
  ``msg.header.stamp.sec``, ``msg.position``).
* :func:`bag_info` parses ``metadata.yaml`` or, where it is lost, the copy
  rosbag2's MCAP storage keeps in the file (Metadata record ``rosbag2``).
* :func:`recover_bag` repairs a bag whose writer was killed: the MCAP file has
  no summary or footer (and possibly a half-written last chunk) and
  ``metadata.yaml`` is missing. Every complete record up to the truncation is
  kept (chunks are CRC-checked), the file is rewritten as a valid MCAP and
  ``metadata.yaml`` is regenerated from it. A closed bag that lost only its
  ``metadata.yaml`` gets back the one stored in its MCAP file.

mcap's own readers do not help with a truncated file: the seeking reader
needs the footer, and the stream reader raises on the partial last record
(or, for an uncompressed chunk cut short, may fail inside it), so the scan
here walks the records itself and stops at the first incomplete one.
"""

import glob
import io
import os
import struct

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, DataEnd, Message, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer
from mcap_ros2.decoder import DecoderFactory

from takegaki_control.bag.metadata import BagMetadata, FileInformation, METADATA_FILENAME
from takegaki_control.bag.metadata import TopicInformation
from takegaki_control.bag.qos import parse_offered_qos_profiles
from takegaki_control.bag.rosbag2_writer import LIBRARY, METADATA_RECORD, METADATA_RECORD_KEY
from takegaki_control.bag.rosbag2_writer import parse_serialized_metadata
from takegaki_control.errors import ConfigError

_MAGIC = b'\x89MCAP0\r\n'
_FOOTER_AND_MAGIC = 1 + 8 + 8 + 8 + 4 + 8


def bag_info(bag_dir):
    """Return the parsed ``metadata.yaml`` of a bag.

    Without ``metadata.yaml`` the metadata rosbag2 keeps in the MCAP file (the
    ``rosbag2`` Metadata record's ``serialized_metadata``, written at close)
    is returned, as rosbag2's MCAP storage reads it.

    Args:
        bag_dir: rosbag2 bag directory.

    Returns:
        :class:`~takegaki_control.bag.metadata.BagMetadata`.

    Raises:
        ConfigError: malformed ``metadata.yaml``, or none and no metadata in
            the MCAP files (a killed recording: use :func:`recover_bag`).
    """
    if not os.path.exists(os.path.join(os.fspath(bag_dir), METADATA_FILENAME)) and \
            os.path.isdir(bag_dir):
        embedded = embedded_metadata(bag_dir)
        if embedded is not None:
            return embedded
    return BagMetadata.load(bag_dir)


def embedded_metadata(bag_dir):
    """The bag's metadata stored in its last closed MCAP file, or None.

    rosbag2 (Jazzy) writes a Metadata record ``rosbag2`` whose key
    ``serialized_metadata`` holds the ``rosbag2_bagfile_information`` map as
    YAML; the last such record of the last file is the final one.

    Raises:
        ConfigError: the record holds no valid rosbag2 metadata.
    """
    paths = sorted(glob.glob(os.path.join(os.fspath(bag_dir), '*.mcap')), key=_split_index)
    for path in reversed(paths):
        if not has_summary(path):
            continue
        text = None
        with open(path, 'rb') as stream:
            for record in make_reader(stream).iter_metadata():
                if record.name == METADATA_RECORD and METADATA_RECORD_KEY in record.metadata:
                    text = record.metadata[METADATA_RECORD_KEY]
        if text:
            return parse_serialized_metadata(text)
    return None


def bag_files(bag_dir):
    """Return the MCAP files of a bag, in recording order.

    Taken from ``metadata.yaml`` when present, else every ``*.mcap`` in the
    directory sorted by split index.

    Raises:
        ConfigError: not a directory, or no MCAP file in it.
    """
    bag_dir = os.fspath(bag_dir)
    if not os.path.isdir(bag_dir):
        raise ConfigError('bag_dir', bag_dir, 'expected a rosbag2 bag directory')
    if os.path.exists(os.path.join(bag_dir, METADATA_FILENAME)):
        paths = [os.path.join(bag_dir, p) for p in bag_info(bag_dir).relative_file_paths]
    else:
        paths = sorted(glob.glob(os.path.join(bag_dir, '*.mcap')), key=_split_index)
    if not paths:
        raise ConfigError('bag_dir', bag_dir, 'holds no .mcap file')
    return paths


def _split_index(path):
    stem = os.path.basename(path)[:-len('.mcap')]
    head, _, index = stem.rpartition('_')
    return (int(index) if index.isdigit() else -1, path)


def has_summary(path):
    """Return True if an MCAP file ends with a footer and magic (was closed properly)."""
    try:
        with open(path, 'rb') as stream:
            size = os.fstat(stream.fileno()).st_size
            if size < len(_MAGIC) + _FOOTER_AND_MAGIC:
                return False
            stream.seek(-len(_MAGIC), io.SEEK_END)
            if stream.read(len(_MAGIC)) != _MAGIC:
                return False
            stream.seek(-_FOOTER_AND_MAGIC, io.SEEK_END)
            return stream.read(1)[0] == Opcode.FOOTER
    except OSError:
        return False


def read_bag(bag_dir, topics=None, raw=False):
    """Iterate over the messages of a bag.

    Args:
        bag_dir: rosbag2 bag directory.
        topics: Optional iterable of topic names to keep.
        raw: Yield the CDR ``bytes`` instead of decoded messages.

    Yields:
        ``(topic, log_time_ns, message)``, in log-time order within each file
        (file order for a file without a summary, i.e. one not yet recovered).

    Raises:
        ConfigError: not a bag.
    """
    topic_filter = None if topics is None else frozenset(
        [topics] if isinstance(topics, str) else topics)
    for path in bag_files(bag_dir):
        if has_summary(path):
            yield from _read_indexed(path, topic_filter, raw)
        else:
            yield from _read_scanned(path, topic_filter, raw)


def _read_indexed(path, topic_filter, raw):
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        if raw:
            for _, channel, message in reader.iter_messages(topics=topic_filter):
                yield channel.topic, message.log_time, message.data
        else:
            for _, channel, message, decoded in reader.iter_decoded_messages(
                    topics=topic_filter):
                yield channel.topic, message.log_time, decoded


def _read_scanned(path, topic_filter, raw):
    factory = DecoderFactory()
    decoders = {}
    scan = _Scan(path)
    for message in scan.messages():
        channel = scan.channels[message.channel_id]
        if topic_filter is not None and channel.topic not in topic_filter:
            continue
        if raw:
            yield channel.topic, message.log_time, message.data
            continue
        decoder = decoders.get(channel.id)
        if decoder is None:
            schema = scan.schemas.get(channel.schema_id)
            decoder = factory.decoder_for(channel.message_encoding, schema)
            if decoder is None:
                raise ConfigError('bag', path, f'cannot decode channel {channel.topic}')
            decoders[channel.id] = decoder
        yield channel.topic, message.log_time, decoder(message.data)


class _Scan:
    """Walks the records of a possibly truncated MCAP file.

    ``messages()`` yields every message of every complete record, in file
    order, filling ``schemas`` and ``channels`` as their records go by;
    ``truncated`` tells afterwards whether the walk stopped before the end of
    the data section (incomplete or corrupt record).
    """

    def __init__(self, path):
        self.path = path
        self.schemas = {}
        self.channels = {}
        self.truncated = False
        self.complete_chunks = 0

    def messages(self):
        with open(self.path, 'rb') as stream:
            size = os.fstat(stream.fileno()).st_size
            if stream.read(len(_MAGIC)) != _MAGIC:
                raise ConfigError('bag', self.path, 'not an MCAP file (bad magic)')
            position = len(_MAGIC)
            while True:
                if position + 9 > size:
                    self.truncated = True
                    return
                opcode, length = struct.unpack('<BQ', stream.read(9))
                end = position + 9 + length
                if end > size:
                    self.truncated = True
                    return
                body = stream.read(length)
                position = end
                try:
                    records = self._records(opcode, body)
                except Exception:  # CRC mismatch, bad compression, garbage: data ends here
                    self.truncated = True
                    return
                for record in records:
                    if isinstance(record, Schema):
                        self.schemas[record.id] = record
                    elif isinstance(record, Channel):
                        self.channels[record.id] = record
                    elif isinstance(record, Message):
                        if record.channel_id in self.channels:
                            yield record
                    elif isinstance(record, DataEnd):
                        return
                if opcode == Opcode.FOOTER:
                    return

    def _records(self, opcode, body):
        data = ReadDataStream(io.BytesIO(body))
        if opcode == Opcode.CHUNK:
            chunk = Chunk.read(data)
            records = breakup_chunk(chunk, validate_crc=True)
            self.complete_chunks += 1
            return records
        if opcode == Opcode.SCHEMA:
            return [Schema.read(data)]
        if opcode == Opcode.CHANNEL:
            return [Channel.read(data)]
        if opcode == Opcode.MESSAGE:
            return [Message.read(data, len(body))]
        if opcode == Opcode.DATA_END:
            return [DataEnd.read(data)]
        return []


def _metadata_from_files(bag_dir, paths, custom_data=None):
    """Build :class:`BagMetadata` from the summaries of closed MCAP files."""
    topics = {}
    files = []
    start_all = None
    end_all = None
    for path in paths:
        with open(path, 'rb') as stream:
            summary = make_reader(stream).get_summary()
        if summary is None or summary.statistics is None:
            raise ConfigError('bag', path, 'MCAP file has no statistics; recover it first')
        stats = summary.statistics
        count = stats.message_count
        start = stats.message_start_time if count else 0
        end = stats.message_end_time if count else 0
        files.append(FileInformation(os.path.relpath(path, bag_dir), start, end - start, count))
        if count:
            start_all = start if start_all is None else min(start_all, start)
            end_all = end if end_all is None else max(end_all, end)
        for channel_id, channel in summary.channels.items():
            schema = summary.schemas.get(channel.schema_id)
            info = topics.get(channel.topic)
            if info is None:
                info = topics[channel.topic] = TopicInformation(
                    name=channel.topic, type_name=schema.name if schema else '',
                    serialization_format=channel.message_encoding,
                    offered_qos_profiles=parse_offered_qos_profiles(
                        channel.metadata.get('offered_qos_profiles', '')),
                    type_description_hash=channel.metadata.get('topic_type_hash', ''))
            info.message_count += stats.channel_message_counts.get(channel_id, 0)
    total = sum(f.message_count for f in files)
    return BagMetadata(
        duration_ns=(end_all - start_all) if start_all is not None else 0,
        starting_time_ns=start_all or 0, message_count=total, topics=list(topics.values()),
        relative_file_paths=[f.path for f in files], files=files,
        custom_data=dict(custom_data or {}))


def _rewrite(path):
    """Rewrite a truncated MCAP file as a valid one; return the messages kept."""
    scan = _Scan(path)
    temporary = path + '.recovering'
    kept = 0
    with open(temporary, 'wb') as stream:
        writer = Writer(stream, chunk_size=1024 * 1024, compression=CompressionType.NONE)
        writer.start(profile='ros2', library=LIBRARY + ' (recovered)')
        schema_ids = {}
        channel_ids = {}

        def copied_channel(channel):
            new_channel = channel_ids.get(channel.id)
            if new_channel is None:
                schema = scan.schemas.get(channel.schema_id)
                new_schema = 0
                if schema is not None:
                    new_schema = schema_ids.get(schema.id)
                    if new_schema is None:
                        new_schema = schema_ids[schema.id] = writer.register_schema(
                            schema.name, schema.encoding, schema.data)
                new_channel = channel_ids[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, new_schema, dict(channel.metadata))
            return new_channel

        for message in scan.messages():
            writer.add_message(copied_channel(scan.channels[message.channel_id]),
                               message.log_time, message.data, message.publish_time,
                               message.sequence)
            kept += 1
        # Declared topics that never got a message still belong in the bag.
        for channel in scan.channels.values():
            copied_channel(channel)
        writer.finish()
    os.replace(temporary, path)
    return kept


def recover_bag(bag_dir):
    """Make a killed recording a valid bag again.

    Every MCAP file of the bag that lacks its summary is rewritten with all
    records that were completely written (a chunk cut short is dropped), then
    ``metadata.yaml`` is regenerated from the files (``custom_data`` of an
    existing ``metadata.yaml`` is kept). A bag that is already valid is left
    as it is, apart from a regenerated ``metadata.yaml``.

    Args:
        bag_dir: rosbag2 bag directory.

    Returns:
        Number of messages in the recovered bag.

    Raises:
        ConfigError: not a bag directory or no MCAP file in it.
    """
    bag_dir = os.fspath(bag_dir)
    custom_data = {}
    metadata_path = os.path.join(bag_dir, METADATA_FILENAME)
    if os.path.exists(metadata_path):
        try:
            custom_data = bag_info(bag_dir).custom_data
        except ConfigError:
            os.remove(metadata_path)
    elif os.path.isdir(bag_dir):
        embedded = embedded_metadata(bag_dir)
        files = bag_files(bag_dir)
        if embedded is not None and all(has_summary(path) for path in files) and sorted(
                embedded.relative_file_paths) == sorted(os.path.basename(p) for p in files):
            embedded.save(bag_dir)   # a closed bag that lost only its metadata.yaml
            return embedded.message_count
        custom_data = embedded.custom_data if embedded is not None else {}
    paths = [p for p in bag_files(bag_dir) if os.path.exists(p)]
    if not paths:
        raise ConfigError('bag_dir', bag_dir, 'holds no .mcap file')
    for path in paths:
        if not has_summary(path):
            _rewrite(path)
    metadata = _metadata_from_files(bag_dir, paths, custom_data)
    metadata.save(bag_dir)
    return metadata.message_count
