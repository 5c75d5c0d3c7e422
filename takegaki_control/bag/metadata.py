"""The rosbag2 ``metadata.yaml`` of a bag directory (Jazzy, version 9).

:class:`BagMetadata` mirrors ``rosbag2_storage::BagMetadata``. ``to_yaml``
writes it the way rosbag2's ``MetadataIo`` does (yaml-cpp block style: the
same keys, order, nesting and scalar forms, no trailing newline), so
``ros2 bag info``/``play`` read it; ``from_yaml`` reads versions 4 to 9.
"""

import dataclasses
import json
import os
import re

from takegaki_control.bag.qos import parse_offered_qos_profiles, QosProfile
from takegaki_control.bag.qos import qos_profiles_yaml_lines
from takegaki_control.errors import ConfigError
import yaml

METADATA_FILENAME = 'metadata.yaml'
METADATA_VERSION = 9
ROS_DISTRO = 'jazzy'

_PLAIN_RE = re.compile(r'^[A-Za-z0-9_/][A-Za-z0-9_/.\-]*$')
_YAML_SPECIAL = re.compile(
    r'^(?:~|null|Null|NULL|true|True|TRUE|false|False|FALSE|yes|Yes|YES|no|No|NO|'
    r'on|On|ON|off|Off|OFF|y|Y|n|N|[-+]?(?:\.[0-9]+|[0-9][0-9_]*(?:\.[0-9_]*)?)'
    r'(?:[eE][-+]?[0-9]+)?|0x[0-9a-fA-F]+|0o[0-7]+|\.inf|\.nan)$')


def _scalar(text):
    """Emit a string scalar plain when unambiguous, else double-quoted."""
    text = str(text)
    if _PLAIN_RE.match(text) and not _YAML_SPECIAL.match(text):
        return text
    return json.dumps(text, ensure_ascii=False)


@dataclasses.dataclass
class TopicInformation:
    """One entry of ``topics_with_message_count``.

    Attributes:
        name: Topic name.
        type_name: Message type (``pkg/msg/Name``), ``type`` in ``metadata.yaml``.
        serialization_format: ``cdr``.
        offered_qos_profiles: List of :class:`~takegaki_control.bag.qos.QosProfile`.
        type_description_hash: ``RIHS01_...`` or ``''``.
        message_count: Messages recorded on the topic.
    """

    name: str
    type_name: str
    serialization_format: str = 'cdr'
    offered_qos_profiles: list = dataclasses.field(default_factory=list)
    type_description_hash: str = ''
    message_count: int = 0


@dataclasses.dataclass
class FileInformation:
    """One entry of ``files``.

    Attributes:
        path: File name relative to the bag directory.
        starting_time_ns: Log time of the earliest message (ns since epoch).
        duration_ns: Latest minus earliest log time (ns).
        message_count: Messages in the file.
    """

    path: str
    starting_time_ns: int = 0
    duration_ns: int = 0
    message_count: int = 0


@dataclasses.dataclass
class BagMetadata:
    """The content of ``rosbag2_bagfile_information``.

    Attributes:
        version: Metadata version (9 for Jazzy).
        storage_identifier: ``mcap``.
        duration_ns: Latest minus earliest log time over the bag (ns).
        starting_time_ns: Earliest log time (ns since epoch).
        message_count: Messages in the bag.
        topics: List of :class:`TopicInformation`.
        compression_format: File/message compression (``''``: none; MCAP chunk
            compression is internal to the storage and not reported here).
        compression_mode: ``''``, ``FILE`` or ``MESSAGE``.
        relative_file_paths: Storage files, relative to the bag directory.
        files: List of :class:`FileInformation`.
        custom_data: String-to-string map.
        ros_distro: ROS distribution that wrote the bag.
    """

    version: int = METADATA_VERSION
    storage_identifier: str = 'mcap'
    duration_ns: int = 0
    starting_time_ns: int = 0
    message_count: int = 0
    topics: list = dataclasses.field(default_factory=list)
    compression_format: str = ''
    compression_mode: str = ''
    relative_file_paths: list = dataclasses.field(default_factory=list)
    files: list = dataclasses.field(default_factory=list)
    custom_data: dict = dataclasses.field(default_factory=dict)
    ros_distro: str = ROS_DISTRO

    def topic(self, name):
        """Return the :class:`TopicInformation` of a topic, or None."""
        for info in self.topics:
            if info.name == name:
                return info
        return None

    @property
    def topic_message_counts(self):
        """Dict topic name -> message count."""
        return {info.name: info.message_count for info in self.topics}

    def to_yaml(self):
        """Return the ``metadata.yaml`` text, formatted as rosbag2 Jazzy writes it."""
        out = ['rosbag2_bagfile_information:',
               f'  version: {int(self.version)}',
               f'  storage_identifier: {_scalar(self.storage_identifier)}',
               '  duration:',
               f'    nanoseconds: {int(self.duration_ns)}',
               '  starting_time:',
               f'    nanoseconds_since_epoch: {int(self.starting_time_ns)}',
               f'  message_count: {int(self.message_count)}']
        if self.topics:
            out.append('  topics_with_message_count:')
            for info in self.topics:
                out.append('    - topic_metadata:')
                out.append(f'        name: {_scalar(info.name)}')
                out.append(f'        type: {_scalar(info.type_name)}')
                out.append(f'        serialization_format: {_scalar(info.serialization_format)}')
                if info.offered_qos_profiles:
                    out.append('        offered_qos_profiles:')
                    out.extend(qos_profiles_yaml_lines(info.offered_qos_profiles, indent=10))
                else:
                    out.append('        offered_qos_profiles: []')
                out.append(f'        type_description_hash: {_scalar(info.type_description_hash)}')
                out.append(f'      message_count: {int(info.message_count)}')
        else:
            out.append('  topics_with_message_count: []')
        out.append(f'  compression_format: {_scalar(self.compression_format)}')
        out.append(f'  compression_mode: {_scalar(self.compression_mode)}')
        if self.relative_file_paths:
            out.append('  relative_file_paths:')
            out.extend(f'    - {_scalar(path)}' for path in self.relative_file_paths)
        else:
            out.append('  relative_file_paths: []')
        if self.files:
            out.append('  files:')
            for info in self.files:
                out.append(f'    - path: {_scalar(info.path)}')
                out.append('      starting_time:')
                out.append(f'        nanoseconds_since_epoch: {int(info.starting_time_ns)}')
                out.append('      duration:')
                out.append(f'        nanoseconds: {int(info.duration_ns)}')
                out.append(f'      message_count: {int(info.message_count)}')
        else:
            out.append('  files: []')
        if self.custom_data:
            out.append('  custom_data:')
            out.extend(f'    {_scalar(key)}: {_scalar(value)}'
                       for key, value in self.custom_data.items())
        else:
            out.append('  custom_data: ~')
        out.append(f'  ros_distro: {_scalar(self.ros_distro)}')
        return '\n'.join(out)

    def to_dict(self):
        """Return the metadata as the plain nested dict of ``metadata.yaml``."""
        return yaml.safe_load(self.to_yaml())

    @classmethod
    def from_yaml(cls, text):
        """Parse ``metadata.yaml`` text (versions 4 to 9).

        Raises:
            ConfigError: not a rosbag2 metadata file.
        """
        try:
            document = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ConfigError('metadata.yaml', text[:80], f'not valid YAML: {exc}')
        if not isinstance(document, dict) or not isinstance(
                document.get('rosbag2_bagfile_information'), dict):
            raise ConfigError('metadata.yaml', text[:80],
                              'expected a rosbag2_bagfile_information map')
        info = document['rosbag2_bagfile_information']
        try:
            version = int(info['version'])
            topics = []
            for entry in info.get('topics_with_message_count') or []:
                topic = entry['topic_metadata']
                qos = topic.get('offered_qos_profiles', [])
                if isinstance(qos, str):
                    profiles = parse_offered_qos_profiles(qos)
                else:
                    profiles = [QosProfile.from_dict(item) for item in qos or []]
                topics.append(TopicInformation(
                    name=str(topic['name']), type_name=str(topic['type']),
                    serialization_format=str(topic.get('serialization_format', 'cdr')),
                    offered_qos_profiles=profiles,
                    type_description_hash=str(topic.get('type_description_hash') or ''),
                    message_count=int(entry.get('message_count', 0))))
            files = [FileInformation(
                path=str(entry['path']),
                starting_time_ns=int(entry['starting_time']['nanoseconds_since_epoch']),
                duration_ns=int(entry['duration']['nanoseconds']),
                message_count=int(entry['message_count'])) for entry in info.get('files') or []]
            return cls(
                version=version,
                storage_identifier=str(info['storage_identifier']),
                duration_ns=int(info['duration']['nanoseconds']),
                starting_time_ns=int(info['starting_time']['nanoseconds_since_epoch']),
                message_count=int(info['message_count']),
                topics=topics,
                compression_format=str(info.get('compression_format') or ''),
                compression_mode=str(info.get('compression_mode') or ''),
                relative_file_paths=[str(p) for p in info.get('relative_file_paths') or []],
                files=files,
                custom_data={str(k): str(v) for k, v in (info.get('custom_data') or {}).items()},
                ros_distro=str(info.get('ros_distro') or ''))
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError('metadata.yaml', text[:80], f'missing or malformed field: {exc}')

    @classmethod
    def load(cls, bag_dir):
        """Read ``<bag_dir>/metadata.yaml``.

        Raises:
            ConfigError: the file is missing or malformed.
        """
        path = os.path.join(os.fspath(bag_dir), METADATA_FILENAME)
        try:
            with open(path, encoding='utf-8') as stream:
                text = stream.read()
        except FileNotFoundError:
            raise ConfigError('bag_dir', os.fspath(bag_dir),
                              'no metadata.yaml (a killed recording? use recover_bag)')
        return cls.from_yaml(text)

    def save(self, bag_dir):
        """Write ``<bag_dir>/metadata.yaml`` atomically (temporary file, then rename)."""
        path = os.path.join(os.fspath(bag_dir), METADATA_FILENAME)
        temporary = path + '.tmp'
        with open(temporary, 'w', encoding='utf-8') as stream:
            stream.write(self.to_yaml())
        os.replace(temporary, path)
        return path
