"""
Read rosbag2 MCAP bags (a bag directory or one ``.mcap`` file) with the mcap library.

A file that ends with the MCAP magic is read only when its footer, its summary and data section
CRCs (where its writer stored them; ``bag_writer`` stores both) and each chunk's CRC match.
Truncated files — a writer killed before writing the summary and footer — are read by a
linear scan of their complete records; a ``UserWarning`` tells how many messages survived.
Anything else that does not read as written (a bad CRC, an undecodable chunk, a record that does
not parse, a metadata.yaml that is not rosbag2's, a message that is not CDR of its type) is a
``BagError`` of one line naming the file and what is wrong: a corrupt bag is refused, never read in
part. ``read_messages`` deserialises with rosbags' Jazzy type store: no ROS package is imported.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
import contextlib
import functools
import heapq
import importlib
import os
from pathlib import Path
import struct
from typing import NamedTuple
import warnings
import zlib

from cyl_msgs_util import bounded_yaml
from mcap.exceptions import InvalidMagic, McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.serde import SerdeError
from rosbags.typesys import get_typestore, Stores, TypesysError
import yaml
import zstandard


# Every complete MCAP file ends with the 8-byte magic after its Footer record (MCAP spec).
MCAP_MAGIC = b'\x89MCAP0\r\n'
_FOOTER = struct.Struct('<BQQQI')  # opcode, length, summary_start, summary_offset_start, crc
_DATA_END = struct.Struct('<BQI')  # opcode, length, data_section_crc
_CRC_BLOCK = 1 << 20  # bytes read at a time for a CRC
#: What the mcap, zstd and lz4 (RuntimeError) layers raise on bytes that are not what they claim.
_CORRUPTION = (
    McapError, ValueError, KeyError, IndexError, OverflowError, RuntimeError, struct.error,
    zstandard.ZstdError,
)
#: What rosbags' deserialize_cdr raises on bytes that are not CDR of the type.
_UNDECODABLE = (SerdeError, TypesysError, ValueError, KeyError, IndexError, struct.error)


class BagError(ValueError):
    """A bag that cannot be read as written; the one-line message names the file and the fault."""


class TruncatedBagWarning(UserWarning):
    """An MCAP file had no footer (its writer died); only its complete records were read."""


class BagMessage(NamedTuple):
    """One stored message: its topic, type (``'pkg/msg/Type'``), log time in ns and CDR bytes."""

    topic: str
    type_name: str
    log_time_ns: int
    raw: bytes


def bag_metadata(path) -> dict | None:
    """
    Return the ``rosbag2_bagfile_information`` of a bag directory's metadata.yaml.

    None for a lone ``.mcap`` or a directory without metadata.yaml. The file is read within
    ``bounded_yaml``'s limits; BagError when it is not YAML or holds no such mapping.
    """
    file = Path(path) / 'metadata.yaml'
    if not file.is_file():
        return None
    try:
        data = bounded_yaml.read(file)
    except (OSError, ValueError, yaml.YAMLError) as error:
        reason = ' '.join(str(error).split())  # PyYAML's message spans lines
        raise BagError(f'{file}: unreadable bag metadata: {reason}') from None
    information = data.get('rosbag2_bagfile_information') if isinstance(data, dict) else None
    if not isinstance(information, dict):
        raise BagError(f'{file}: not rosbag2 metadata (no rosbag2_bagfile_information mapping)')
    return information


def mcap_files(path) -> list[Path]:
    """
    Return the ``.mcap`` files of a bag: ``path`` itself, or a bag directory's files in order.

    A directory's files come from its metadata.yaml ``relative_file_paths`` when present (rosbag2
    writes it on close), else from the ``*.mcap`` files in it, sorted by name.
    """
    path = Path(path)
    if not path.is_dir():
        if not path.is_file():
            raise FileNotFoundError(f'no bag at {path}')
        return [path]
    metadata = bag_metadata(path)
    if metadata is None:
        files = sorted(path.glob('*.mcap'))
    else:
        relative_paths = metadata.get('relative_file_paths')
        if not isinstance(relative_paths, list) or not all(
                isinstance(relative, str) for relative in relative_paths):
            raise BagError(
                f'{path / "metadata.yaml"}: relative_file_paths must be a list of file names, '
                f'got {relative_paths!r}'
            )
        files = [path / Path(relative).name for relative in relative_paths]
        missing = [file.name for file in files if not file.is_file()]
        if missing:
            raise BagError(f'{path / "metadata.yaml"}: lists {", ".join(missing)}, not in {path}')
    if not files:
        raise FileNotFoundError(f'no .mcap file in bag directory {path}')
    return files


class _Bounded:
    """
    A seekable binary file whose reads end at its size.

    A corrupt record length then reads what the file holds instead of allocating the length.
    """

    def __init__(self, stream, size: int):
        self._stream, self.size = stream, size

    def read(self, length: int = -1) -> bytes:
        left = self.size - self._stream.tell()
        return self._stream.read(left if length < 0 else max(0, min(length, left)))

    def seek(self, offset: int, whence: int = os.SEEK_SET) -> int:
        return self._stream.seek(offset, whence)

    def tell(self) -> int:
        return self._stream.tell()

    def seekable(self) -> bool:
        return True


def _crc(stream: _Bounded, start: int, end: int) -> int:
    """CRC-32 of the bytes [start, end) of ``stream``."""
    stream.seek(start)
    crc = 0
    while start < end:
        block = stream.read(min(_CRC_BLOCK, end - start))
        crc, start = zlib.crc32(block, crc), start + len(block)
    return crc


def _check_crcs(stream: _Bounded) -> None:
    """
    Check the footer of a complete MCAP file and its summary and data section CRCs.

    A CRC of 0 was not computed by the writer and is not checked. McapError names the fault.
    """
    footer_at = stream.size - len(MCAP_MAGIC) - _FOOTER.size
    stream.seek(footer_at)
    opcode, length, summary_start, _, summary_crc = _FOOTER.unpack(stream.read(_FOOTER.size))
    summary_at = summary_start or footer_at
    data_end_at = summary_at - _DATA_END.size
    if (opcode, length) != (Opcode.FOOTER, _FOOTER.size - 9) or not (
            len(MCAP_MAGIC) <= data_end_at and summary_at <= footer_at):
        raise McapError('no valid footer before the closing magic')
    if summary_crc and _crc(stream, summary_at, footer_at + _FOOTER.size - 4) != summary_crc:
        raise McapError('summary CRC mismatch')
    stream.seek(data_end_at)
    opcode, length, data_crc = _DATA_END.unpack(stream.read(_DATA_END.size))
    if (opcode, length) != (Opcode.DATA_END, _DATA_END.size - 9):
        raise McapError('no DataEnd record before the summary')
    if data_crc and _crc(stream, 0, data_end_at) != data_crc:
        raise McapError('data section CRC mismatch')


def _corrupt(file: Path, error: Exception) -> BagError:
    reason = str(error) if isinstance(error, McapError) else f'{type(error).__name__}: {error}'
    return BagError(f'{file}: corrupt MCAP file: {reason}')


@contextlib.contextmanager
def _checked(file: Path) -> Iterator[_Bounded]:
    """Open a complete MCAP file whose footer and CRCs match; its read errors become BagError."""
    with open(file, 'rb') as raw:
        stream = _Bounded(raw, os.fstat(raw.fileno()).st_size)
        try:
            _check_crcs(stream)
            stream.seek(0)
            yield stream
        except _CORRUPTION as error:
            raise _corrupt(file, error) from None


def _is_complete(file: Path) -> bool:
    """Whether the file ends with the closing magic, i.e. its writer finished it."""
    with open(file, 'rb') as stream:
        if stream.seek(0, os.SEEK_END) < 2 * len(MCAP_MAGIC):
            return False
        stream.seek(-len(MCAP_MAGIC), os.SEEK_END)
        return stream.read() == MCAP_MAGIC


def _type_name(schema: Schema | None) -> str:
    return '' if schema is None else schema.name  # schema id 0: a channel without schema


def _scan_complete_records(file: Path, topics: set[str] | None) -> list[BagMessage]:
    """
    Return the messages of the file's complete records, in log-time order (ties keep file order).

    The scan ends at the first record the file ends in (cut anywhere, even in its header or
    magic); a record before that which does not read (bad CRC, unknown channel, ...) is a
    BagError, as is a whole magic that is not MCAP's.
    """
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[BagMessage] = []
    with open(file, 'rb') as raw:
        stream = _Bounded(raw, os.fstat(raw.fileno()).st_size)
        try:
            for record in StreamReader(stream, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    if record.channel_id not in channels:
                        raise McapError(f'message on undefined channel {record.channel_id}')
                    channel = channels[record.channel_id]
                    if topics is None or channel.topic in topics:
                        type_name = _type_name(schemas.get(channel.schema_id))
                        messages.append(
                            BagMessage(channel.topic, type_name, record.log_time, record.data)
                        )
        except _CORRUPTION as error:
            if isinstance(error, InvalidMagic) or stream.tell() < stream.size:
                raise _corrupt(file, error) from None
    messages.sort(key=lambda message: message.log_time_ns)  # stable: ties keep file order
    return messages


def _file_messages(file: Path, topics: set[str] | None, ordered: bool) -> Iterator[BagMessage]:
    if not _is_complete(file):
        recovered = _scan_complete_records(file, topics)
        warnings.warn(
            f'{file}: MCAP file is truncated (no footer: was its writer killed?); recovered '
            f'{len(recovered)} messages from its complete records',
            TruncatedBagWarning,
        )
        yield from recovered
        return
    with _checked(file) as stream:
        reader = SeekingReader(stream, validate_crcs=True)
        for schema, channel, message in reader.iter_messages(
                topics=topics, log_time_order=ordered):
            yield BagMessage(channel.topic, _type_name(schema), message.log_time, message.data)


def read_bag(path, topics: Iterable[str] | None = None, ordered: bool = True
             ) -> Iterator[BagMessage]:
    """
    Yield ``(topic, type_name, log_time_ns, raw_bytes)`` of a bag in log-time order.

    ``path`` is a bag directory or a single ``.mcap`` file; ``topics`` limits the output to
    those topic names. A truncated file is recovered with a TruncatedBagWarning. ``ordered``
    False yields the files' messages as stored (the order they were written in, a recorder's
    receive order), without the log-time merge: about 2x faster for a reader that needs no order.
    """
    selected = None if topics is None else set(topics)
    streams = [_file_messages(file, selected, ordered) for file in mcap_files(path)]
    if not ordered:
        for stream in streams:
            yield from stream
        return
    yield from heapq.merge(*streams, key=lambda message: message.log_time_ns)


def message_class(type_name: str):
    """Return the generated Python class of ``'pkg/msg/Type'``."""
    try:
        from rosidl_runtime_py.utilities import get_message
    except ImportError:
        # rosidl_runtime_py is not on PyPI; it resolves names the same way.
        package, interface, name = type_name.split('/')
        return getattr(importlib.import_module(f'{package}.{interface}'), name)
    return get_message(type_name)


@functools.lru_cache(maxsize=1)
def jazzy_typestore():
    """
    Return the rosbags type store of the ROS 2 Jazzy message types.

    The store is built once (about 0.1 s).
    """
    return get_typestore(Stores.ROS2_JAZZY)


def decode(message: BagMessage, bag):
    """
    Return ``message`` deserialised by rosbags into its Jazzy type store class.

    The bytes must be a CDR payload as it travels (what the recorder stores), not
    ``rclpy.serialization.serialize_message`` output, whose trailing padding (12 bytes per
    JointTrajectory point) deserialize_cdr refuses. BagError, naming ``bag`` (where the message
    was read), its topic and log time, for bytes that are not CDR of the message's type.
    """
    try:
        return jazzy_typestore().deserialize_cdr(message.raw, message.type_name)
    except _UNDECODABLE as error:
        raise BagError(
            f'{bag}: {message.topic} message at log time {message.log_time_ns} ns is not CDR of '
            f'{message.type_name or "a known type"}: {type(error).__name__}: {error}'
        ) from None


def read_messages(path, topics: Iterable[str] | None = None) -> Iterator[tuple[str, object, int]]:
    """Yield ``(topic, message, log_time_ns)`` of ``read_bag``, each message ``decode``-d."""
    for message in read_bag(path, topics):
        yield message.topic, decode(message, path), message.log_time_ns


def _summarise_file(file: Path) -> dict:
    """Per-file counts and log times: from the summary's Statistics record, else by a scan."""
    complete = _is_complete(file)
    if complete:
        with _checked(file) as stream:
            summary = SeekingReader(stream).get_summary()
        if summary is not None and summary.statistics is not None:
            statistics = summary.statistics
            topics = {
                channel.topic: {
                    'type': _type_name(summary.schemas.get(channel.schema_id)),
                    'message_count': statistics.channel_message_counts.get(channel_id, 0),
                }
                for channel_id, channel in summary.channels.items()
            }
            return {
                'topics': topics,
                'message_count': statistics.message_count,
                'start_ns': statistics.message_start_time,
                'end_ns': statistics.message_end_time,
                'truncated': False,
            }
    messages = _scan_complete_records(file, None)
    topics = {}
    for message in messages:
        entry = topics.setdefault(message.topic, {'type': message.type_name, 'message_count': 0})
        entry['message_count'] += 1
    return {
        'topics': topics,
        'message_count': len(messages),
        'start_ns': messages[0].log_time_ns if messages else 0,
        'end_ns': messages[-1].log_time_ns if messages else 0,
        'truncated': not complete,
    }


def bag_info(path) -> dict:
    """
    Summary of a bag directory or ``.mcap`` file.

    Returns ``{'files': [str], 'message_count': int, 'start_ns': int, 'end_ns': int,
    'duration_ns': int, 'topics': {name: {'type': str, 'message_count': int}},
    'truncated': bool}``; times are log times in ns; ``truncated`` is true when a file had
    no footer, in which case its complete records were counted.
    """
    files = mcap_files(path)
    per_file = [_summarise_file(file) for file in files]
    topics: dict[str, dict] = {}
    for summary in per_file:
        for name, entry in summary['topics'].items():
            merged = topics.setdefault(name, {'type': entry['type'], 'message_count': 0})
            merged['message_count'] += entry['message_count']
    with_messages = [summary for summary in per_file if summary['message_count']]
    start_ns = min((summary['start_ns'] for summary in with_messages), default=0)
    end_ns = max((summary['end_ns'] for summary in with_messages), default=0)
    return {
        'files': [str(file) for file in files],
        'message_count': sum(summary['message_count'] for summary in per_file),
        'start_ns': start_ns,
        'end_ns': end_ns,
        'duration_ns': end_ns - start_ns,
        'topics': topics,
        'truncated': any(summary['truncated'] for summary in per_file),
    }
