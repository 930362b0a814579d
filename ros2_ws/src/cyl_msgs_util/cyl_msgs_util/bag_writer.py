"""
Write rosbag2 (Jazzy, metadata version 9) MCAP bag directories without ROS.

A bag is a directory ``<path>/`` holding ``<basename>_0.mcap`` and, once closed,
``metadata.yaml``. Messages are given already CDR-serialised (as a raw subscription receives
them); nothing is deserialised here.

rosbags' ``rosbag2.Writer`` does the rosbag2 layer: connections, message counts and times,
``metadata.yaml``, ``custom_data``, offered QoS profiles, and each type's ``ros2msg``
definition and RIHS01 hash from its Jazzy type store. Its MCAP storage is replaced by
``McapChunkStorage`` (on the mcap library) because, measured in ``bench/bag_stack.py``
(rosbags 0.11.9, ``bench/notes.md``), the library's own would change the bags: chunks are
fixed at 1 MiB (a SIGKILL lost the open chunk, 5 000 of 25 000 messages, and the recorder's
``chunk_size`` could not shrink that), zstd is its only chunk compression (no ``lz4``),
channels lack rosbag2's ``topic_type_hash`` metadata, and the file is ``<basename>.mcap``.
It was faster (about 1.4x messages per CPU second) and the same size. rosbags' Writer also
writes its own name as ``ros_distro``, which ``close`` sets back to ``jazzy``.
"""

from __future__ import annotations

from dataclasses import dataclass
import errno
import functools
import io
import os
from pathlib import Path
import time

from mcap.writer import CompressionType, LIBRARY_IDENTIFIER
from mcap.writer import Writer as McapWriter
from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Rosbag2Writer
import yaml

from .bag_reader import jazzy_typestore


METADATA_VERSION = 9  # rosbag2 Jazzy BagMetadata::version
ROS_DISTRO = 'jazzy'
LIBRARY = f'cyl_msgs_util.bag_writer; {LIBRARY_IDENTIFIER}'
DEFAULT_CHUNK_SIZE = 1024 * 1024  # bytes of uncompressed records per MCAP chunk
#: wall time after which an open chunk with messages is closed (written to the file) [s]: what
#: a SIGKILL can lose, however slowly the chunk fills
DEFAULT_FLUSH_PERIOD = 0.5

# rmw's RMW_DURATION_INFINITE (INT64_MAX ns), which rosbag2 writes as
# {sec: 9223372036, nsec: 854775807}.
INFINITE_DURATION_NS = 2**63 - 1

COMPRESSIONS = {
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
    'none': CompressionType.NONE,
}
# The rosbags enum of each QoS policy, whose member names are rmw's policy names upper-cased.
_POLICY_ENUMS = {
    'history': QosHistory,
    'reliability': QosReliability,
    'durability': QosDurability,
    'liveliness': QosLiveliness,
}


@dataclass(frozen=True)
class OfferedQos:
    """
    One offered QoS profile of a topic's publisher, recorded as rosbag2 records it.

    Policies are rmw's lower-case names (``'keep_last'``, ``'best_effort'``, ...); durations
    are in nanoseconds; ``INFINITE_DURATION_NS`` means "not set" (infinite).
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
        for policy, enum in _POLICY_ENUMS.items():
            value = getattr(self, policy)
            names = [member.name.lower() for member in enum]
            if value not in names:
                raise ValueError(f'QoS {policy} must be one of {names}, not {value!r}')
        if self.depth < 0:
            raise ValueError(f'QoS depth must be >= 0, not {self.depth}')

    @classmethod
    def from_rclpy(cls, profile) -> OfferedQos:
        """
        Return the profile of an ``rclpy.qos.QoSProfile``, read by attribute.

        rclpy is not imported. Taken as given: a profile built in code has ``system_default``
        liveliness and 0 ns (unspecified) durations, where a profile rosbag2 reads from the graph
        shows the rmw's resolved ``automatic`` and infinite ones; both replay the same.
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
            avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
        )

    def as_rosbags_qos(self) -> Qos:
        """Return the profile as rosbags' ``Qos``, which its writer lays out as rosbag2 does."""

        def duration(ns: int) -> QosTime:
            return QosTime(*divmod(ns, 1_000_000_000))

        def policy(name: str):
            return _POLICY_ENUMS[name][getattr(self, name).upper()]

        return Qos(
            history=policy('history'),
            depth=self.depth,
            reliability=policy('reliability'),
            durability=policy('durability'),
            deadline=duration(self.deadline_ns),
            lifespan=duration(self.lifespan_ns),
            liveliness=policy('liveliness'),
            liveliness_lease_duration=duration(self.liveliness_lease_duration_ns),
            avoid_ros_namespace_conventions=self.avoid_ros_namespace_conventions,
        )


class _FlushEveryWrite(io.BufferedWriter):
    """
    Buffered file that hands each write to the OS at once.

    mcap's Writer writes to its stream only when a chunk is complete (and for the header,
    metadata and summary), so this costs a few syscalls per chunk while leaving every finished
    chunk in the file if the process dies later, even by SIGKILL (no fsync: not power-loss safe).
    """

    def write(self, data) -> int:
        written = super().write(data)
        self.flush()
        return written


def _with_ros_distro(bag_metadata: dict) -> dict:
    """
    Return the rosbags rosbag2 BagMetadata with rosbag2 Jazzy's ``ros_distro``.

    rosbags writes its own name there.
    """
    return bag_metadata | {'ros_distro': ROS_DISTRO}


def _dump_yaml(data) -> str:
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False)


class McapChunkStorage:
    """
    Storage plugin of rosbags' ``rosbag2.Writer``: one ``<basename>_0.mcap`` file.

    The file lies in the bag directory, as rosbag2_storage_mcap writes it.

    ``compression`` (a ``COMPRESSIONS`` key) applies per chunk of ``chunk_size`` bytes of
    uncompressed records; chunks reach the file as they fill, or once their first message is
    ``flush_period`` s (monotonic wall time) old: checked at each write and by ``flush_due``, which
    a writer that may fall idle calls periodically. Summary, statistics, message and chunk indexes
    are always written (older Jazzy MCAP readers fail without message indexes), and so are the
    CRCs of every chunk, of the data section and of the summary (``bag_reader`` checks them).
    ``compression_mode`` is rosbags' rosbag2-level mode, which ``BagWriter`` never sets.
    """

    def __init__(
        self,
        path: Path,
        compression_mode,
        *,
        compression: str,
        chunk_size: int,
        flush_period: float,
    ):
        # rosbag2 names the first (and, unsplit, only) file <bag directory name>_0.mcap.
        self.path = path / f'{path.resolve().name}_0.mcap'
        self._file = _FlushEveryWrite(open(self.path, 'xb', buffering=0))
        self._mcap = McapWriter(
            self._file,
            chunk_size=chunk_size,
            compression=COMPRESSIONS[compression],
            enable_data_crcs=True,
        )
        self._mcap.start(profile='ros2', library=LIBRARY)
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[int, int] = {}
        self._flush_period = flush_period
        self._chunk_opened: float | None = None  # monotonic time of the open chunk's 1st message

    def add_msgtype(self, connection: Connection) -> None:
        """Register the connection's type and full definition as MCAP schema."""
        self._schema_ids[connection.msgtype] = self._mcap.register_schema(
            name=connection.msgtype,
            encoding='ros2msg',
            data=connection.msgdef.data.encode('utf-8'),
        )

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        """
        Register the channel of ``connection``, as rosbag2_storage_mcap's create_topic does.

        The channel's metadata holds the YAML ``offered_qos_profiles`` and the type's RIHS01
        ``topic_type_hash``.
        """
        self._channel_ids[connection.id] = self._mcap.register_channel(
            topic=connection.topic,
            message_encoding=connection.ext.serialization_format,
            schema_id=self._schema_ids[connection.msgtype],
            metadata={
                'offered_qos_profiles': offered_qos_profiles,
                'topic_type_hash': connection.digest,
            },
        )

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        """One message; ``timestamp`` [ns] is both its log and its publish time."""
        self._mcap.add_message(
            channel_id=self._channel_ids[connection.id],
            log_time=timestamp,
            data=bytes(data),
            publish_time=timestamp,
        )
        if self._chunk_opened is None:
            self._chunk_opened = time.monotonic()
        self.flush_due()

    def flush_due(self) -> None:
        """Write the open chunk to the file if its first message is flush_period old."""
        if (
            self._chunk_opened is not None
            and time.monotonic() - self._chunk_opened >= self._flush_period
        ):
            self._chunk_opened = None
            self._mcap.flush()  # mcap: finishes the open chunk, if it has messages

    def close(self, version: int, metadata: str) -> None:
        """
        Finish the file: rosbag2_storage_mcap's Metadata record ``rosbag2``, summary and footer.

        The record's key ``serialized_metadata`` holds the YAML BagMetadata ``metadata``; summary
        and footer follow it.
        """
        bag_metadata = _with_ros_distro(yaml.safe_load(metadata))
        self._mcap.add_metadata('rosbag2', {'serialized_metadata': _dump_yaml(bag_metadata)})
        self._mcap.finish()
        self._file.close()

    def abort(self) -> None:
        """Close the file as it is (no summary, no footer)."""
        self._file.close()


class BagWriter:
    """
    rosbag2 MCAP bag writer: ``add_topic`` then ``write`` serialised messages, then ``close``.

    ``path`` is the bag directory; it is created, and must not exist as a non-empty directory.
    ``compression`` (``'zstd'``, ``'lz4'`` or ``'none'``), ``chunk_size`` [bytes] and
    ``flush_period`` [s] are those of ``McapChunkStorage``. ``custom_data``: string pairs kept in
    the bag metadata's ``custom_data`` (rosbag2's ``--custom-data KEY=VALUE``), e.g. what the run
    was.
    """

    def __init__(
        self,
        path,
        compression: str = 'zstd',
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        custom_data: dict | None = None,
        flush_period: float = DEFAULT_FLUSH_PERIOD,
    ):
        if compression not in COMPRESSIONS:
            raise ValueError(
                f'compression must be one of {sorted(COMPRESSIONS)}, not {compression!r}'
            )
        if chunk_size <= 0:
            raise ValueError(f'chunk_size must be > 0 bytes, not {chunk_size}')
        if not flush_period > 0:
            raise ValueError(f'flush_period must be > 0 s, not {flush_period}')
        self.path = Path(path)
        self._remove_empty_directory()
        self._bag = Rosbag2Writer(
            self.path, version=METADATA_VERSION, storage_plugin=StoragePlugin.MCAP
        )
        self._bag.STORAGE_PLUGINS = {
            StoragePlugin.MCAP: functools.partial(
                McapChunkStorage,
                compression=compression,
                chunk_size=chunk_size,
                flush_period=flush_period,
            )
        }
        for key, value in (custom_data or {}).items():
            self._bag.set_custom_data(str(key), str(value))
        try:
            self._bag.open()
        except OSError as error:
            # OSError(errno, ...) keeps the subclass (NotADirectoryError, PermissionError, ...).
            raise OSError(
                error.errno,
                f'cannot create bag ({error.strerror})',
                error.filename or str(self.path),
            ) from error
        self._topics: dict[str, tuple[Connection, OfferedQos]] = {}
        self._closed = False

    def _remove_empty_directory(self) -> None:
        """
        Refuse a path that is a file or a non-empty directory; remove an empty directory.

        rosbags' writer then creates the directory again (it refuses any existing path).
        """
        if not self.path.exists():
            return
        if not self.path.is_dir():
            raise FileExistsError(
                errno.EEXIST, 'bag path exists and is not a directory', str(self.path)
            )
        if any(self.path.iterdir()):
            raise FileExistsError(
                errno.EEXIST, 'bag directory exists and is not empty', str(self.path)
            )
        self.path.rmdir()

    def add_topic(self, name: str, type_name: str, qos: OfferedQos = OfferedQos()) -> None:
        """
        Declare topic ``name`` of message type ``type_name`` (``'pkg/msg/Type'``).

        Its definition and hash come from rosbags' Jazzy type store: LookupError for a type
        that is not in it. Re-adding an identical topic is a no-op.
        """
        self._check_open()
        if name in self._topics:
            connection, known_qos = self._topics[name]
            if (connection.msgtype, known_qos) != (type_name, qos):
                raise ValueError(
                    f'topic {name!r} already added to {self.path} as {connection.msgtype} with '
                    f'{known_qos}'
                )
            return
        typestore = jazzy_typestore()
        if type_name not in typestore.fielddefs:
            raise LookupError(f'message type {type_name!r} is not in the Jazzy type store')
        connection = self._bag.add_connection(
            name, type_name, typestore=typestore, offered_qos_profiles=[qos.as_rosbags_qos()]
        )
        self._topics[name] = (connection, qos)

    def write(self, topic: str, serialized: bytes, log_time_ns: int) -> None:
        """
        Append one CDR-serialised message of ``topic``.

        ``log_time_ns`` is the receive time (rosbag2's recv_timestamp) in ns since the epoch of
        the clock recorded; it is the publish time (send_timestamp) too.
        """
        self._check_open()
        if topic not in self._topics:
            raise ValueError(
                f'unknown topic {topic!r} for bag {self.path}; call add_topic() first'
            )
        if log_time_ns < 0:
            raise ValueError(f'log_time_ns must be >= 0, not {log_time_ns}')
        self._bag.write(self._topics[topic][0], log_time_ns, serialized)

    def flush_due(self) -> None:
        """Write the open chunk to the file if it is ``flush_period`` old (call it when idle)."""
        if not self._closed:
            self._bag.storage.flush_due()

    def close(self) -> None:
        """
        Finish the MCAP file (rosbag2 metadata record, summary, footer); write metadata.yaml.

        Safe to call more than once.
        """
        if self._closed:
            return
        self._closed = True
        self._bag.close()
        metadata_file = self._bag.metapath
        written = yaml.safe_load(metadata_file.read_text(encoding='utf-8'))
        information = _with_ros_distro(written['rosbag2_bagfile_information'])
        staged = metadata_file.with_suffix('.yaml.tmp')
        staged.write_text(
            _dump_yaml({'rosbag2_bagfile_information': information}), encoding='utf-8'
        )
        os.replace(staged, metadata_file)

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f'bag {self.path} is closed')

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
