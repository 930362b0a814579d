"""Write rosbag2-compatible (Jazzy, metadata version 9) MCAP bag directories without ROS.

A bag is a directory ``<path>/`` holding ``<basename>_0.mcap`` and, once closed,
``metadata.yaml``. Messages are given already CDR-serialised (e.g. from
``rclpy.serialization.serialize_message``); nothing is deserialised here.
"""

from __future__ import annotations

import dataclasses
import errno
import io
import os
from pathlib import Path

import yaml
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from .msg_definitions import full_definition, split_type_name, type_hash

METADATA_VERSION = 9  # rosbag2 Jazzy BagMetadata::version
ROS_DISTRO = 'jazzy'
LIBRARY = f'cyl_msgs_util.bag_writer; {LIBRARY_IDENTIFIER}'
DEFAULT_CHUNK_SIZE = 1024 * 1024  # bytes of uncompressed records per MCAP chunk

# rmw's RMW_DURATION_INFINITE (INT64_MAX ns), which rosbag2 writes as
# {sec: 9223372036, nsec: 854775807}.
INFINITE_DURATION_NS = 2**63 - 1

_COMPRESSIONS = {
    'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4, 'none': CompressionType.NONE}
# Policy names as rmw's qos_string_conversions spells them (rosbag2 >= metadata v9 writes names).
_POLICY_NAMES = {
    'history': ('keep_last', 'keep_all', 'system_default', 'unknown'),
    'reliability': ('reliable', 'best_effort', 'system_default', 'best_available', 'unknown'),
    'durability': ('volatile', 'transient_local', 'system_default', 'best_available', 'unknown'),
    'liveliness': ('automatic', 'manual_by_topic', 'system_default', 'best_available', 'unknown'),
}


@dataclasses.dataclass(frozen=True)
class OfferedQos:
    """One offered QoS profile of a topic's publisher, recorded as rosbag2 records it.

    Durations are in nanoseconds; ``INFINITE_DURATION_NS`` means "not set" (infinite).
    """

    depth: int = 10
    history: str = 'keep_last'
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline_ns: int = INFINITE_DURATION_NS
    lifespan_ns: int = INFINITE_DURATION_NS
    liveliness: str = 'automatic'
    liveliness_lease_duration_ns: int = INFINITE_DURATION_NS
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self):
        for policy, names in _POLICY_NAMES.items():
            value = getattr(self, policy)
            if value not in names:
                raise ValueError(f'QoS {policy} must be one of {names}, not {value!r}')
        if self.depth < 0:
            raise ValueError(f'QoS depth must be >= 0, not {self.depth}')

    @classmethod
    def from_rclpy(cls, profile) -> OfferedQos:
        """The profile of an ``rclpy.qos.QoSProfile``, read by attribute (rclpy is not imported).

        Taken as given: a profile built in code has ``system_default`` liveliness and 0 ns
        (unspecified) durations, where a profile rosbag2 reads from the graph shows the rmw's
        resolved ``automatic`` and infinite ones; both replay the same.
        """
        return cls(
            depth=profile.depth,
            history=profile.history.name.lower(),
            reliability=profile.reliability.name.lower(),
            durability=profile.durability.name.lower(),
            deadline_ns=profile.deadline.nanoseconds,
            lifespan_ns=profile.lifespan.nanoseconds,
            liveliness=profile.liveliness.name.lower(),
            liveliness_lease_duration_ns=profile.liveliness_lease_duration.nanoseconds,
            avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions)

    def as_rosbag2_dict(self) -> dict:
        """The profile laid out as rosbag2_storage's YAML convert<Rosbag2QoS>::encode does."""
        def duration(ns: int) -> dict:
            return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}
        return {
            'history': self.history,
            'depth': self.depth,
            'reliability': self.reliability,
            'durability': self.durability,
            'deadline': duration(self.deadline_ns),
            'lifespan': duration(self.lifespan_ns),
            'liveliness': self.liveliness,
            'liveliness_lease_duration': duration(self.liveliness_lease_duration_ns),
            'avoid_ros_namespace_conventions': self.avoid_ros_namespace_conventions,
        }


@dataclasses.dataclass
class _Topic:
    type_name: str
    qos: OfferedQos
    type_hash: str
    channel_id: int
    message_count: int = 0


class _FlushEveryWrite(io.BufferedWriter):
    """Buffered file that hands each write to the OS at once.

    mcap's Writer writes to its stream only when a chunk is complete (and for the header,
    metadata and summary), so this costs a few syscalls per chunk while leaving every finished
    chunk in the file if the process dies later, even by SIGKILL (no fsync: not power-loss safe).
    """

    def write(self, data) -> int:
        written = super().write(data)
        self.flush()
        return written


def _dump_yaml(data) -> str:
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False)


class BagWriter:
    """rosbag2 MCAP bag writer: ``add_topic`` then ``write`` serialised messages, then ``close``.

    ``path`` is the bag directory; it is created, and must not exist as a non-empty directory.
    ``compression`` (``'zstd'``, ``'lz4'`` or ``'none'``) applies per MCAP chunk of
    ``chunk_size`` bytes of uncompressed records; chunks reach the file as they fill.
    Summary, statistics, message and chunk indexes are always written (older Jazzy MCAP
    readers fail without message indexes).
    """

    def __init__(self, path, compression: str = 'zstd', chunk_size: int = DEFAULT_CHUNK_SIZE,
                 custom_data: dict | None = None):
        """``custom_data``: string pairs kept in the bag metadata's ``custom_data`` (rosbag2's
        ``--custom-data KEY=VALUE``), e.g. what the run was."""
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()} or None
        if compression not in _COMPRESSIONS:
            raise ValueError(
                f'compression must be one of {sorted(_COMPRESSIONS)}, not {compression!r}')
        if chunk_size <= 0:
            raise ValueError(f'chunk_size must be > 0 bytes, not {chunk_size}')
        self.path = Path(path)
        self._create_empty_directory()
        # rosbag2 names the first (and, unsplit, only) file <bag directory name>_0.mcap.
        self.mcap_path = self.path / f'{self.path.resolve().name}_0.mcap'
        self._file = _FlushEveryWrite(open(self.mcap_path, 'xb', buffering=0))
        self._mcap = Writer(
            self._file, chunk_size=chunk_size, compression=_COMPRESSIONS[compression])
        self._mcap.start(profile='ros2', library=LIBRARY)
        self._topics: dict[str, _Topic] = {}
        self._schema_ids: dict[str, int] = {}
        self._first_log_time_ns: int | None = None
        self._last_log_time_ns: int | None = None
        self._closed = False

    def _create_empty_directory(self) -> None:
        if self.path.exists():
            if not self.path.is_dir():
                raise FileExistsError(
                    errno.EEXIST, 'bag path exists and is not a directory', str(self.path))
            if any(self.path.iterdir()):
                raise FileExistsError(
                    errno.EEXIST, 'bag directory exists and is not empty', str(self.path))
            return
        try:
            self.path.mkdir(parents=True)
        except OSError as error:
            # OSError(errno, ...) keeps the subclass (NotADirectoryError, PermissionError, ...).
            raise OSError(error.errno, f'cannot create bag directory ({error.strerror})',
                          str(self.path)) from error

    def add_topic(self, name: str, type_name: str, qos: OfferedQos = OfferedQos()) -> None:
        """Declare topic ``name`` of message type ``type_name`` (``'pkg/msg/Type'``).

        Registers the type's full ``ros2msg`` definition as MCAP schema (once per type) and a
        ``cdr`` channel whose metadata holds ``offered_qos_profiles`` and ``topic_type_hash``,
        as rosbag2_storage_mcap's create_topic does. Re-adding an identical topic is a no-op.
        """
        self._check_open()
        package, message = split_type_name(type_name)
        type_name = f'{package}/msg/{message}'
        if name in self._topics:
            known = self._topics[name]
            if (known.type_name, known.qos) != (type_name, qos):
                raise ValueError(f'topic {name!r} already added to {self.path} '
                                 f'as {known.type_name} with {known.qos}')
            return
        if type_name not in self._schema_ids:
            self._schema_ids[type_name] = self._mcap.register_schema(
                name=type_name, encoding='ros2msg',
                data=full_definition(type_name).encode('utf-8'))
        topic_hash = type_hash(type_name)
        channel_id = self._mcap.register_channel(
            topic=name,
            message_encoding='cdr',
            schema_id=self._schema_ids[type_name],
            metadata={
                # rosbag2 stores YAML::Dump of the profile list here, without a trailing newline.
                'offered_qos_profiles': _dump_yaml([qos.as_rosbag2_dict()]).rstrip('\n'),
                'topic_type_hash': topic_hash,
            })
        self._topics[name] = _Topic(type_name, qos, topic_hash, channel_id)

    def write(self, topic: str, serialized: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one CDR-serialised message of ``topic``.

        ``log_time_ns`` is the receive time (rosbag2's recv_timestamp) in ns since the epoch of
        the clock recorded; ``publish_time_ns`` (send_timestamp) defaults to ``log_time_ns``.
        """
        self._check_open()
        if topic not in self._topics:
            raise ValueError(
                f'unknown topic {topic!r} for bag {self.path}; call add_topic() first')
        if log_time_ns < 0:
            raise ValueError(f'log_time_ns must be >= 0, not {log_time_ns}')
        record = self._topics[topic]
        self._mcap.add_message(
            channel_id=record.channel_id,
            log_time=log_time_ns,
            data=bytes(serialized),
            publish_time=log_time_ns if publish_time_ns is None else publish_time_ns)
        record.message_count += 1
        if self._first_log_time_ns is None or log_time_ns < self._first_log_time_ns:
            self._first_log_time_ns = log_time_ns
        if self._last_log_time_ns is None or log_time_ns > self._last_log_time_ns:
            self._last_log_time_ns = log_time_ns

    def close(self) -> None:
        """Finish the MCAP file (rosbag2 metadata record, summary, footer); write metadata.yaml.

        Safe to call more than once.
        """
        if self._closed:
            return
        self._closed = True
        metadata = self.metadata()
        # As rosbag2_storage_mcap's update_metadata: Metadata record 'rosbag2', key
        # 'serialized_metadata' = YAML of the BagMetadata node itself, without the
        # 'rosbag2_bagfile_information' wrapper of metadata.yaml (its reader decodes it bare).
        self._mcap.add_metadata('rosbag2', {'serialized_metadata': _dump_yaml(metadata)})
        self._mcap.finish()
        self._file.close()
        staged = self.path / 'metadata.yaml.tmp'
        staged.write_text(_dump_yaml({'rosbag2_bagfile_information': metadata}), encoding='utf-8')
        os.replace(staged, self.path / 'metadata.yaml')

    def metadata(self) -> dict:
        """rosbag2 BagMetadata (v9) of what was written so far; times in ns, keys as rosbag2."""
        start_ns = self._first_log_time_ns or 0
        duration_ns = (self._last_log_time_ns or 0) - start_ns
        message_count = sum(topic.message_count for topic in self._topics.values())
        file_name = self.mcap_path.name
        return {
            'version': METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration_ns},
            'starting_time': {'nanoseconds_since_epoch': start_ns},
            'message_count': message_count,
            'topics_with_message_count': [
                {
                    'topic_metadata': {
                        'name': name,
                        'type': topic.type_name,
                        'serialization_format': 'cdr',
                        'offered_qos_profiles': [topic.qos.as_rosbag2_dict()],
                        'type_description_hash': topic.type_hash,
                    },
                    'message_count': topic.message_count,
                }
                for name, topic in self._topics.items()
            ],
            # rosbag2 file/message compression is not used: MCAP chunk compression is internal
            # to the storage plugin, and rosbag2 then leaves both fields empty.
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [file_name],
            'files': [{
                'path': file_name,
                'starting_time': {'nanoseconds_since_epoch': start_ns},
                'duration': {'nanoseconds': duration_ns},
                'message_count': message_count,
            }],
            'custom_data': self.custom_data,
            'ros_distro': ROS_DISTRO,
        }

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f'bag {self.path} is closed')

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
