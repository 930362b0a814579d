"""
Read rosbag2 MCAP bags (a bag directory or one ``.mcap`` file) with the mcap library.

Truncated files — a writer killed before writing the summary and footer — are read by a
linear scan of their complete records; a ``UserWarning`` tells how many messages survived.
``read_messages`` deserialises with rosbags' Jazzy type store: no ROS package is imported.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
import functools
import heapq
import importlib
import os
from pathlib import Path
import struct
from typing import NamedTuple
import warnings

from mcap.exceptions import EndOfFile, McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.typesys import get_typestore, Stores
import yaml


# Every complete MCAP file ends with the 8-byte magic after its Footer record (MCAP spec).
MCAP_MAGIC = b'\x89MCAP0\r\n'


class TruncatedBagWarning(UserWarning):
    """An MCAP file had no footer (its writer died); only its complete records were read."""


class BagMessage(NamedTuple):
    """One stored message: its topic, type (``'pkg/msg/Type'``), log time in ns and CDR bytes."""

    topic: str
    type_name: str
    log_time_ns: int
    raw: bytes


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
    metadata_file = path / 'metadata.yaml'
    if metadata_file.is_file():
        metadata = yaml.safe_load(metadata_file.read_text(encoding='utf-8'))
        relative_paths = metadata['rosbag2_bagfile_information']['relative_file_paths']
        files = [path / Path(relative).name for relative in relative_paths]
    else:
        files = sorted(path.glob('*.mcap'))
    if not files:
        raise FileNotFoundError(f'no .mcap file in bag directory {path}')
    return files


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
    """Messages of the file's complete records, in log-time order (ties keep file order)."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[BagMessage] = []
    with open(file, 'rb') as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    channel = channels[record.channel_id]
                    if topics is None or channel.topic in topics:
                        type_name = _type_name(schemas.get(channel.schema_id))
                        messages.append(
                            BagMessage(channel.topic, type_name, record.log_time, record.data)
                        )
        except (EndOfFile, McapError, struct.error):
            pass  # the first incomplete record (cut anywhere, even in its header): all before kept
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
    with open(file, 'rb') as stream:
        reader = SeekingReader(stream)
        messages = reader.iter_messages(topics=topics, log_time_order=ordered)
        for schema, channel, message in messages:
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


def read_messages(path, topics: Iterable[str] | None = None) -> Iterator[tuple[str, object, int]]:
    """
    Yield ``(topic, message, log_time_ns)`` of ``read_bag``, each message deserialised.

    Each message is deserialised by rosbags (``Typestore.deserialize_cdr``) into its Jazzy type
    store class.

    The bytes must be a CDR payload as it travels (what the recorder stores), not
    ``rclpy.serialization.serialize_message`` output, whose trailing padding (12 bytes per
    JointTrajectory point) deserialize_cdr refuses with a ``SerdeError``.
    """
    typestore = jazzy_typestore()
    for message in read_bag(path, topics):
        value = typestore.deserialize_cdr(message.raw, message.type_name)
        yield message.topic, value, message.log_time_ns


def _summarise_file(file: Path) -> dict:
    """Per-file counts and log times: from the summary's Statistics record, else by a scan."""
    complete = _is_complete(file)
    if complete:
        with open(file, 'rb') as stream:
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
