"""
Rebuild a killed recorder's bag, as ``ros2 bag reindex`` does: MCAP summary and metadata.yaml.

A recorder killed by SIGKILL leaves ``<bag>/<bag>_0.mcap`` without summary, footer or
``metadata.yaml``: rosbags' readers and the mcap seeking reader refuse it. ``reindex`` reads the
file's complete records (as ``bag_reader`` recovers them), writes them again through
``bag_writer.BagWriter`` (same channels, offered QoS, log times and chunk compression, with
summary, indexes and the ``rosbag2`` metadata record) in a scratch directory inside the bag,
then replaces the file and writes ``metadata.yaml``. Until that replacement the original file is
untouched, so an interrupted reindex loses nothing. ``custom_data`` is kept when the bag still has
it (an old ``metadata.yaml`` or the file's ``rosbag2`` metadata record); a killed recorder wrote
neither.
"""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import struct

from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
import yaml

from .bag_writer import BagWriter, OfferedQos


SCRATCH = '.reindex'  # scratch directory inside the bag


def _duration_ns(value: dict) -> int:
    return value['sec'] * 1_000_000_000 + value['nsec']


def offered_qos(profiles_yaml: str | None) -> OfferedQos:
    """
    Return the first profile of a channel's ``offered_qos_profiles`` YAML as an OfferedQos.

    The default OfferedQos when the channel has none.
    """
    profiles = yaml.safe_load(profiles_yaml) if profiles_yaml else None
    if not profiles:
        return OfferedQos()
    try:
        return _qos_of(profiles[0])
    except (KeyError, TypeError, ValueError) as error:
        raise ValueError(f'unreadable offered_qos_profiles ({error})') from None


def _qos_of(profile: dict) -> OfferedQos:
    return OfferedQos(
        depth=profile['depth'],
        history=profile['history'],
        reliability=profile['reliability'],
        durability=profile['durability'],
        deadline_ns=_duration_ns(profile['deadline']),
        lifespan_ns=_duration_ns(profile['lifespan']),
        liveliness=profile['liveliness'],
        liveliness_lease_duration_ns=_duration_ns(profile['liveliness_lease_duration']),
        avoid_ros_namespace_conventions=profile['avoid_ros_namespace_conventions'],
    )


def _complete_records(file: Path, emit_chunks: bool = False):
    """Yield the file's records up to the first incomplete one (cut anywhere)."""
    with open(file, 'rb') as stream:
        try:
            yield from StreamReader(stream, emit_chunks=emit_chunks).records
        except (EndOfFile, McapError, struct.error):
            return


def _chunk_compression(file: Path) -> str:
    """Return the compression of the file's first chunk, as a bag_writer.COMPRESSIONS key."""
    for record in _complete_records(file, emit_chunks=True):
        if isinstance(record, Chunk):
            return record.compression or 'none'
    return 'zstd'


def _custom_data(bag: Path, metadata_record: Metadata | None) -> dict:
    """Return the bag's custom_data: from its metadata.yaml, else its rosbag2 metadata record."""
    sources = []
    if (bag / 'metadata.yaml').is_file():
        sources.append((bag / 'metadata.yaml').read_text(encoding='utf-8'))
    if metadata_record is not None:
        sources.append(metadata_record.metadata.get('serialized_metadata', ''))
    for text in sources:
        try:
            information = yaml.safe_load(text)
            if 'rosbag2_bagfile_information' in information:  # metadata.yaml, not the record
                information = information['rosbag2_bagfile_information']
            return dict(information.get('custom_data') or {})
        except (yaml.YAMLError, AttributeError, TypeError):
            continue
    return {}


def _mcap_file(bag: Path) -> Path:
    if not bag.is_dir():
        raise ValueError(f'{bag} is not a bag directory')
    files = sorted(bag.glob('*.mcap'))
    if len(files) != 1:
        raise ValueError(f'{bag}: expected one .mcap file, found {len(files)}')
    return files[0]


def _rosbag2_record(file: Path) -> Metadata | None:
    for record in _complete_records(file):
        if isinstance(record, Metadata) and record.name == 'rosbag2':
            return record
    return None


def reindex(path) -> int:
    """
    Rebuild the bag directory ``path`` (module docstring); return the number of messages kept.

    ValueError when ``path`` is not a directory with one ``.mcap`` file, LookupError for a
    message type outside the Jazzy type store.
    """
    bag = Path(path)
    file = _mcap_file(bag)
    scratch = bag / SCRATCH
    shutil.rmtree(scratch, ignore_errors=True)
    staged = scratch / bag.resolve().name  # BagWriter names its file <directory name>_0.mcap
    custom_data = _custom_data(bag, _rosbag2_record(file))
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    count = 0
    writer = BagWriter(
        staged,
        compression=_chunk_compression(file),
        custom_data=custom_data,
        flush_period=float('inf'),  # chunks by size only: the file is written at once
    )
    with writer:
        for record in _complete_records(file):
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel) and record.id not in channels:
                channels[record.id] = record
                writer.add_topic(
                    record.topic,
                    schemas[record.schema_id].name,
                    offered_qos(record.metadata.get('offered_qos_profiles')),
                )
            elif isinstance(record, Message):
                writer.write(channels[record.channel_id].topic, record.data, record.log_time)
                count += 1
    rebuilt = bag / f'{bag.resolve().name}_0.mcap'
    os.replace(staged / rebuilt.name, rebuilt)
    if file != rebuilt:
        file.unlink()
    os.replace(staged / 'metadata.yaml', bag / 'metadata.yaml')
    shutil.rmtree(scratch)
    return count
