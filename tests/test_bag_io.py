"""Bag I/O round trips: cyl_msgs_util writes, and its reader, rosbags and mcap_ros2 read back."""

import json
import math
import os
from pathlib import Path
import re
import signal
import struct
import subprocess
import sys
import warnings

from builtin_interfaces.msg import Duration, Time
from conftest import assert_same_fields, wire_cdr
from cyl_msgs_util import bag_writer
from cyl_msgs_util.bag_reader import (
    bag_info,
    BagError,
    jazzy_typestore,
    MCAP_MAGIC,
    read_bag,
    read_messages,
    TruncatedBagWarning,
)
from cyl_msgs_util.bag_writer import BagWriter, OfferedQos
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest
from rclpy.duration import Duration as RclpyDuration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import get_types_from_msg
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
import yaml


RATE_HZ = 1000
DURATION_S = 3
START_NS = 1_700_000_000 * 1_000_000_000
JOINTS = ['theta', 'z', 'r']  # base rotation (rad), lift (m), radial reach (m)
TOPIC_TYPES = {
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/arm_controller/joint_trajectory': 'trajectory_msgs/msg/JointTrajectory',
    '/clock': 'rosgraph_msgs/msg/Clock',
}
COMPRESSIONS = ['zstd', 'lz4', 'none']
TEST_CHUNK_SIZE = 128 * 1024  # bytes; several chunks per bag
# rosbag2 (rosbag2_cpp LocalMessageDefinitionSource::delimiter) introduces each nested
# definition by a line of exactly 80 '=' and a line 'MSG: <name>'
# (rosbag2 docs/message_definition_encoding.md).
DEFINITION_DELIMITER = '=' * 80


def installed_interface(type_name: str, suffix: str) -> Path:
    """``share/<pkg>/msg/<Type><suffix>`` as rosidl installed it into this environment."""
    package, _, name = type_name.split('/')
    return Path(sys.prefix) / 'share' / package / 'msg' / f'{name}{suffix}'


def rosidl_type_hash(type_name: str) -> str:
    """
    Return the RIHS01 hash rosidl generated for ``'pkg/msg/Type'``.

    The hash is read from its ``.json`` type description.
    """
    description = json.loads(installed_interface(type_name, '.json').read_text())
    (hash_string,) = [
        entry['hash_string']
        for entry in description['type_hashes']
        if entry['type_name'] == type_name
    ]
    return hash_string


def _stamp(time_ns: int) -> Time:
    return Time(sec=time_ns // 1_000_000_000, nanosec=time_ns % 1_000_000_000)


def _messages_at(step: int):
    """
    Return the three messages of one 1 ms step as (topic, message) pairs.

    The messages have varied field values.
    """
    time_ns = START_NS + step * 1_000_000
    phase = 2 * math.pi * step / RATE_HZ
    header = Header(stamp=_stamp(time_ns), frame_id='base_link')
    joint_state = JointState(
        header=header,
        name=JOINTS,
        position=[math.sin(phase), 0.3 + 0.1 * math.cos(phase), 0.5 + step * 1e-6],
        velocity=[math.cos(phase), -0.1 * math.sin(phase), 1e-3],
        effort=[0.1 * step, -2.5, 1e-300],
    )
    points = [
        JointTrajectoryPoint(
            positions=[math.sin(phase + k), 0.3, 0.5],
            velocities=[0.0, float(k), -1.0],
            accelerations=[],
            effort=[],
            time_from_start=Duration(sec=k, nanosec=(step * 1000 + k) % 1_000_000_000),
        )
        for k in range(1 + step % 3)
    ]
    trajectory = JointTrajectory(header=header, joint_names=JOINTS, points=points)
    return [
        ('/joint_states', joint_state),
        ('/arm_controller/joint_trajectory', trajectory),
        ('/clock', Clock(clock=_stamp(time_ns))),
    ]


@pytest.fixture(scope='module')
def originals():
    """All messages written: (topic, type_name, log_time_ns, message, cdr_bytes), in order."""
    records = []
    for step in range(RATE_HZ * DURATION_S):
        for topic, message in _messages_at(step):
            records.append(
                (
                    topic,
                    TOPIC_TYPES[topic],
                    START_NS + step * 1_000_000,
                    message,
                    wire_cdr(message),
                )
            )
    return records


def _write_bag(path, records, compression, chunk_size=TEST_CHUNK_SIZE):
    with BagWriter(path, compression=compression, chunk_size=chunk_size) as writer:
        for topic, type_name in TOPIC_TYPES.items():
            writer.add_topic(topic, type_name, OfferedQos(depth=100 if topic == '/clock' else 10))
        for topic, _, log_time_ns, _, raw in records:
            writer.write(topic, raw, log_time_ns)
    return path


@pytest.fixture(scope='module', params=COMPRESSIONS)
def bag(request, originals, tmp_path_factory):
    """Return a closed bag directory of all originals, one per compression: (compression, path)."""
    path = tmp_path_factory.mktemp(request.param) / 'cyl_run'
    return request.param, _write_bag(path, originals, request.param)


def _raw_records(records):
    return [(topic, type_name, time_ns, raw) for topic, type_name, time_ns, _, raw in records]


def _messages_by_topic(records):
    return _by_topic((topic, (time_ns, message)) for topic, _, time_ns, message, _ in records)


def _by_topic(items):
    grouped = {}
    for topic, value in items:
        grouped.setdefault(topic, []).append(value)
    return grouped


def test_own_reader_returns_written_bytes_in_log_time_order(bag, originals):
    _, path = bag
    expected = _raw_records(originals)
    assert [tuple(message) for message in read_bag(path)] == expected
    assert [tuple(message) for message in read_bag(path / 'cyl_run_0.mcap')] == expected
    only_clock = [message for message in expected if message[0] == '/clock']
    assert [tuple(message) for message in read_bag(path, topics=['/clock'])] == only_clock


def test_unordered_read_returns_the_messages_as_written(tmp_path, originals):
    # written out of log-time order: the unordered read keeps the written order, the ordered sorts
    later = next(i for i, record in enumerate(originals) if record[2] > originals[0][2])
    swapped = [originals[later], *originals[1:later], originals[0], *originals[later + 1:]]
    path = _write_bag(tmp_path / 'swapped', swapped, 'zstd')
    assert [tuple(message) for message in read_bag(path, ordered=False)] == _raw_records(swapped)
    assert [tuple(message) for message in read_bag(path)] == _raw_records(
        sorted(swapped, key=lambda record: record[2]))


def test_read_messages_deserialises_equal_messages(bag, originals):
    _, path = bag
    decoded = list(read_messages(path))
    assert len(decoded) == len(originals)
    for (topic, message, time_ns), original in zip(decoded, originals):
        assert (topic, time_ns, message.__msgtype__) == (original[0], original[2], original[1])
        assert_same_fields(original[3], message, topic)


def test_rosbags_reads_every_field(bag, originals):
    _, path = bag
    typestore = jazzy_typestore()
    with RosbagsReader(path) as reader:
        assert reader.message_count == len(originals)
        connections = {connection.topic: connection for connection in reader.connections}
        assert {topic: c.msgtype for topic, c in connections.items()} == TOPIC_TYPES
        for topic, connection in connections.items():
            assert connection.digest == rosidl_type_hash(TOPIC_TYPES[topic])
            (qos,) = connection.ext.offered_qos_profiles
            assert (qos.history.name, qos.reliability.name, qos.durability.name) == (
                'KEEP_LAST',
                'RELIABLE',
                'VOLATILE',
            )
            assert qos.depth == (100 if topic == '/clock' else 10)
        decoded = _by_topic(
            (connection.topic, (time_ns, typestore.deserialize_cdr(raw, connection.msgtype)))
            for connection, time_ns, raw in reader.messages()
        )
    expected = _messages_by_topic(originals)
    assert {topic: len(items) for topic, items in decoded.items()} == {
        topic: len(items) for topic, items in expected.items()
    }
    for topic, items in expected.items():
        for (want_ns, want), (got_ns, got) in zip(items, decoded[topic]):
            assert got_ns == want_ns
            assert_same_fields(want, got, topic)


def test_mcap_ros2_decodes_with_embedded_schema(bag, originals):
    compression, path = bag
    with open(path / 'cyl_run_0.mcap', 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        header, summary = reader.get_header(), reader.get_summary()
        decoded = _by_topic(
            (channel.topic, (message.log_time, schema, channel, value))
            for schema, channel, message, value in reader.iter_decoded_messages()
        )
    assert header.profile == 'ros2' and 'cyl_msgs_util' in header.library
    assert len(summary.chunk_indexes) > 1
    chunk_compression = {'none': '', 'zstd': 'zstd', 'lz4': 'lz4'}[compression]
    assert {index.compression for index in summary.chunk_indexes} == {chunk_compression}
    assert all(index.message_index_offsets for index in summary.chunk_indexes)
    for topic, items in _messages_by_topic(originals).items():
        assert len(decoded[topic]) == len(items)
        for (want_ns, want), (got_ns, schema, channel, got) in zip(items, decoded[topic]):
            assert got_ns == want_ns
            assert (schema.name, schema.encoding, channel.message_encoding) == (
                TOPIC_TYPES[topic],
                'ros2msg',
                'cdr',
            )
            assert_same_fields(want, got, topic)


def test_metadata_yaml_matches_file(bag, originals):
    _, path = bag
    metadata = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    with open(path / 'cyl_run_0.mcap', 'rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        (record,) = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
    statistics = summary.statistics
    counts_in_file = {
        summary.channels[channel_id].topic: count
        for channel_id, count in statistics.channel_message_counts.items()
    }
    first_ns, last_ns = originals[0][2], originals[-1][2]

    assert yaml.safe_load(record.metadata['serialized_metadata']) == metadata
    assert (metadata['version'], metadata['storage_identifier'], metadata['ros_distro']) == (
        9,
        'mcap',
        'jazzy',
    )
    assert metadata['relative_file_paths'] == ['cyl_run_0.mcap']
    assert metadata['message_count'] == statistics.message_count == len(originals)
    assert metadata['starting_time'] == {'nanoseconds_since_epoch': first_ns}
    assert metadata['duration'] == {'nanoseconds': last_ns - first_ns}
    assert (statistics.message_start_time, statistics.message_end_time) == (first_ns, last_ns)
    (file_info,) = metadata['files']
    assert file_info == {
        'path': 'cyl_run_0.mcap',
        'starting_time': metadata['starting_time'],
        'duration': metadata['duration'],
        'message_count': len(originals),
    }
    assert {
        t['topic_metadata']['name']: t['message_count']
        for t in metadata['topics_with_message_count']
    } == counts_in_file
    for topic_info in metadata['topics_with_message_count']:
        topic_metadata = topic_info['topic_metadata']
        assert topic_metadata['type'] == TOPIC_TYPES[topic_metadata['name']]
        assert topic_metadata['serialization_format'] == 'cdr'
        assert re.fullmatch(r'RIHS01_[0-9a-f]{64}', topic_metadata['type_description_hash'])
    for channel in summary.channels.values():
        (qos,) = yaml.safe_load(channel.metadata['offered_qos_profiles'])
        assert (qos['history'], qos['reliability'], qos['durability']) == (
            'keep_last',
            'reliable',
            'volatile',
        )
        assert channel.metadata['topic_type_hash'] == rosidl_type_hash(TOPIC_TYPES[channel.topic])

    info = bag_info(path)
    assert (info['message_count'], info['start_ns'], info['duration_ns'], info['truncated']) == (
        len(originals),
        first_ns,
        last_ns - first_ns,
        False,
    )
    assert info['topics'] == {
        topic: {'type': TOPIC_TYPES[topic], 'message_count': count}
        for topic, count in counts_in_file.items()
    }


def test_anyreader_reads_every_message_and_the_custom_data(tmp_path, originals):
    records = originals[:300]
    with BagWriter(tmp_path / 'bag', custom_data={'controller': '"pid"', 'k': 2}) as writer:
        for topic, type_name in TOPIC_TYPES.items():
            writer.add_topic(topic, type_name)
        for topic, _, log_time_ns, _, raw in records:
            writer.write(topic, raw, log_time_ns)
    with AnyReader([tmp_path / 'bag']) as reader:
        decoded = [
            (connection.topic, time_ns, reader.deserialize(raw, connection.msgtype))
            for connection, time_ns, raw in reader.messages()
        ]
    assert [(topic, time_ns) for topic, time_ns, _ in decoded] == [
        (topic, time_ns) for topic, _, time_ns, _, _ in records
    ]
    for (topic, _, message), original in zip(decoded, records):
        assert_same_fields(original[3], message, topic)
    metadata = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    assert metadata['rosbag2_bagfile_information']['custom_data'] == {
        'controller': '"pid"',
        'k': '2',
    }
    with RosbagsReader(tmp_path / 'bag') as reader:
        assert reader.ros_distro == 'jazzy'


def test_existing_empty_directory_receives_the_bag(tmp_path):
    (tmp_path / 'bag').mkdir()
    with BagWriter(tmp_path / 'bag') as writer:
        writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        writer.write('/clock', wire_cdr(Clock(clock=Time(sec=1))), 1_000_000_000)
    assert sorted(path.name for path in (tmp_path / 'bag').iterdir()) == [
        'bag_0.mcap',
        'metadata.yaml',
    ]
    assert bag_info(tmp_path / 'bag')['message_count'] == 1


def test_padded_serialize_message_output_is_refused_by_the_reader(tmp_path):
    """
    Check that the reader refuses the padded output of rclpy's serialize_message.

    read_messages takes CDR payloads as they travel (what the recorder stores): the trailing bytes
    of rclpy's serialize_message are an error, not silently skipped.
    """
    trajectory = JointTrajectory(
        joint_names=JOINTS, points=[JointTrajectoryPoint(positions=[0.0, 0.3, 0.5])] * 2
    )
    padded = serialize_message(trajectory)
    assert len(padded) > len(wire_cdr(trajectory)) + 3
    with BagWriter(tmp_path / 'bag') as writer:
        writer.add_topic('/desired', 'trajectory_msgs/msg/JointTrajectory')
        writer.write('/desired', padded, 0)
    refusal = (f'{tmp_path / "bag"}: /desired message at log time 0 ns is not CDR of '
               'trajectory_msgs/msg/JointTrajectory: SerdeError: CDR message size mismatch')
    with pytest.raises(BagError, match=re.escape(refusal)):
        list(read_messages(tmp_path / 'bag'))


def _schemas(path) -> dict:
    """{type name: ros2msg schema text} of a bag's MCAP file."""
    with open(next(Path(path).glob('*.mcap')), 'rb') as stream:
        schemas = make_reader(stream).get_summary().schemas.values()
    assert {schema.encoding for schema in schemas} == {'ros2msg'}
    return {schema.name: schema.data.decode() for schema in schemas}


def _definition_sections(definition: str) -> list:
    """(``'pkg/Type'`` or None for the type itself, text) of each part of a full definition."""
    parts = re.split(rf'^{DEFINITION_DELIMITER}\nMSG: (\S+)\n', definition, flags=re.MULTILINE)
    return [(None, parts[0])] + list(zip(parts[1::2], parts[2::2]))


def _message_types(fields):
    """Message types that parsed fields (rosbags' ``get_types_from_msg``) are, or are arrays of."""
    for _, (node, spec) in fields:
        if node.name == 'NAME':
            yield spec
        elif node.name in ('ARRAY', 'SEQUENCE') and spec[0][0].name == 'NAME':
            yield spec[0][1]


@pytest.fixture(scope='module')
def parameter_bag(tmp_path_factory):
    """Return a bag with one topic whose type nests bounded sequences of same-package types."""
    path = tmp_path_factory.mktemp('definitions') / 'bag'
    with BagWriter(path) as writer:
        writer.add_topic('/descriptor', 'rcl_interfaces/msg/ParameterDescriptor')
    return path


def test_schemas_are_full_definitions_of_the_installed_interfaces(bag, parameter_bag):
    schemas = _schemas(bag[1]) | _schemas(parameter_bag)
    assert set(schemas) == set(TOPIC_TYPES.values()) | {'rcl_interfaces/msg/ParameterDescriptor'}
    for type_name, definition in schemas.items():
        sections = _definition_sections(definition)
        names = [type_name] + [name.replace('/', '/msg/') for name, _ in sections[1:]]
        assert len(set(names)) == len(names), type_name  # each nested type once
        parsed, installed = {}, {}
        for name, (_, text) in zip(names, sections):
            parsed |= get_types_from_msg(text, name)
            installed |= get_types_from_msg(installed_interface(name, '.msg').read_text(), name)
        # Same fields, constants and nesting as rosidl's .msg files, and every nested type present.
        assert parsed == installed, type_name
        referenced = {nested for _, fields in parsed.values() for nested in _message_types(fields)}
        assert referenced <= set(parsed), type_name
    assert [name for name, _ in _definition_sections(schemas['sensor_msgs/msg/JointState'])] == [
        None,
        'std_msgs/Header',
        'builtin_interfaces/Time',
    ]
    descriptor = [
        name for name, _ in _definition_sections(schemas['rcl_interfaces/msg/ParameterDescriptor'])
    ]
    assert {'rcl_interfaces/FloatingPointRange', 'rcl_interfaces/IntegerRange'} <= set(descriptor)


def test_type_hashes_are_jazzy_rihs01(parameter_bag):
    # Value also reported by rclpy graph queries (TopicEndpointInfo.topic_type_hash) in Jazzy.
    joint_state = 'RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e'
    assert rosidl_type_hash('sensor_msgs/msg/JointState') == joint_state
    with RosbagsReader(parameter_bag) as reader:
        (connection,) = reader.connections
    assert connection.digest == rosidl_type_hash('rcl_interfaces/msg/ParameterDescriptor')


def test_truncated_bag_recovers_prefix_with_warning(originals, tmp_path):
    records = originals[:3000]
    complete = _write_bag(tmp_path / 'complete', records, 'zstd', chunk_size=8 * 1024)
    data = (complete / 'complete_0.mcap').read_bytes()
    killed = tmp_path / 'killed'  # as a killed writer leaves it: no metadata.yaml, cut file
    killed.mkdir()
    (killed / 'killed_0.mcap').write_bytes(data[: int(len(data) * 0.6)])
    expected = _raw_records(records)

    for path in (killed, killed / 'killed_0.mcap'):
        with pytest.warns(TruncatedBagWarning, match='truncated.*recovered') as caught:
            recovered = [tuple(message) for message in read_bag(path)]
        assert 0 < len(recovered) < len(records)
        assert recovered == expected[: len(recovered)]
        assert f'recovered {len(recovered)} messages' in str(caught[0].message)

    info = bag_info(killed)
    assert info['truncated'] and info['message_count'] == len(recovered)
    assert info['start_ns'] == records[0][2]


CHILD_WRITER = r"""
import struct, sys
from cyl_msgs_util.bag_writer import BagWriter
writer = BagWriter(sys.argv[1], compression='lz4', chunk_size=4096)
writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
for step in range(2_000_000):
    time_ns = step * 1_000_000
    # CDR little-endian encapsulation, then builtin_interfaces/Time {int32 sec, uint32 nanosec}
    cdr = b'\x00\x01\x00\x00' + struct.pack('<iI', *divmod(time_ns, 10**9))
    writer.write('/clock', cdr, time_ns)
    if step == 5000:
        print(step, flush=True)
"""


def test_killed_writer_leaves_complete_chunks_readable(tmp_path):
    environment = dict(os.environ, PYTHONPATH=str(Path(bag_writer.__file__).parents[1]))
    child = subprocess.Popen(
        [sys.executable, '-c', CHILD_WRITER, str(tmp_path / 'bag')],
        stdout=subprocess.PIPE,
        text=True,
        env=environment,
    )
    try:
        written_before_kill = int(child.stdout.readline())
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait()
    with pytest.warns(TruncatedBagWarning, match='truncated'):
        recovered = list(read_messages(tmp_path / 'bag'))
    # Only the open chunk (4 KiB, < 100 Clock records) may be lost.
    assert len(recovered) >= written_before_kill - 100
    for step, (topic, message, time_ns) in enumerate(recovered):
        assert (topic, time_ns) == ('/clock', step * 1_000_000)
        assert (message.clock.sec, message.clock.nanosec) == divmod(time_ns, 1_000_000_000)


def test_offered_qos_from_rclpy_profile_is_recorded_as_rosbag2_does(tmp_path):
    profile = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=4,
        reliability=ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
        deadline=RclpyDuration(seconds=1.5),
    )
    with BagWriter(tmp_path / 'bag') as writer:
        writer.add_topic('/from_rclpy', 'rosgraph_msgs/msg/Clock', OfferedQos.from_rclpy(profile))
        writer.add_topic('/default', 'rosgraph_msgs/msg/Clock')
    metadata = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    topics = metadata['rosbag2_bagfile_information']['topics_with_message_count']
    in_metadata = {
        entry['topic_metadata']['name']: entry['topic_metadata']['offered_qos_profiles']
        for entry in topics
    }
    with open(tmp_path / 'bag' / 'bag_0.mcap', 'rb') as stream:
        in_channels = {
            channel.topic: yaml.safe_load(channel.metadata['offered_qos_profiles'])
            for channel in make_reader(stream).get_summary().channels.values()
        }
    assert in_channels == in_metadata
    (recorded,) = in_metadata['/from_rclpy']
    assert recorded == {
        'history': 'keep_last',
        'depth': 4,
        'reliability': 'best_effort',
        'durability': 'transient_local',
        'deadline': {'sec': 1, 'nsec': 500_000_000},
        'lifespan': {'sec': 0, 'nsec': 0},
        'liveliness': 'system_default',
        'liveliness_lease_duration': {'sec': 0, 'nsec': 0},
        'avoid_ros_namespace_conventions': False,
    }
    assert in_metadata['/default'][0]['deadline'] == {'sec': 9223372036, 'nsec': 854775807}


def test_unwritable_bag_directory_fails_at_once(tmp_path):
    regular_file = tmp_path / 'not_a_directory'
    regular_file.write_text('x')
    with pytest.raises(OSError, match=re.escape(str(regular_file / 'bag'))):
        BagWriter(regular_file / 'bag')
    with pytest.raises(FileExistsError, match=re.escape(str(regular_file))):
        BagWriter(regular_file)


def test_non_empty_bag_directory_is_refused(tmp_path):
    (tmp_path / 'old_bag').mkdir()
    (tmp_path / 'old_bag' / 'metadata.yaml').write_text('x')
    with pytest.raises(FileExistsError, match='not empty.*old_bag'):
        BagWriter(tmp_path / 'old_bag')


def test_writer_rejects_misuse(tmp_path):
    writer = BagWriter(tmp_path / 'bag', compression='none')
    writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')  # identical: no-op
    with pytest.raises(ValueError, match='/clock'):
        writer.add_topic('/clock', 'sensor_msgs/msg/JointState')
    with pytest.raises(ValueError, match='unknown topic.*/joint_states'):
        writer.write('/joint_states', b'\x00\x01\x00\x00', 0)
    with pytest.raises(LookupError, match='NoSuchType'):
        writer.add_topic('/x', 'sensor_msgs/msg/NoSuchType')
    with pytest.raises(ValueError, match='compression'):
        BagWriter(tmp_path / 'other', compression='bz2')
    with pytest.raises(ValueError, match='reliability'):
        OfferedQos(reliability='sometimes')
    writer.close()
    writer.close()  # idempotent
    with pytest.raises(ValueError, match='closed'):
        writer.write('/clock', b'\x00\x01\x00\x00', 0)
    assert bag_info(tmp_path / 'bag')['message_count'] == 0


def test_truncation_anywhere_recovers_a_prefix(tmp_path):
    """
    Check that a bag cut at any byte reads back a prefix.

    The cut may fall inside a record header too, as a full disk may leave it.
    """
    from cyl_msgs_util.bag_reader import read_bag

    bag = tmp_path / 'bag'
    with BagWriter(bag, compression='lz4', chunk_size=2048) as writer:
        writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        for i in range(400):
            writer.write(
                '/clock', serialize_message(Clock(clock=Time(sec=0, nanosec=i * 1000))), i * 1000
            )
    data = next(bag.glob('*.mcap')).read_bytes()
    originals = [m.raw for m in read_bag(bag)]
    cut_file = tmp_path / 'cut.mcap'
    for cut in range(64, len(data) - 8, 97):
        cut_file.write_bytes(data[:cut])
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            recovered = [m.raw for m in read_bag(cut_file)]
        assert recovered == originals[: len(recovered)], cut


def _first_chunk(data: bytes) -> tuple:
    """Return (offset, length) of the first Chunk record of an MCAP file."""
    position = len(MCAP_MAGIC)
    while True:
        opcode, length = struct.unpack_from('<BQ', data, position)
        if opcode == Opcode.CHUNK:
            return position, 9 + length
        position += 9 + length


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_a_corrupt_chunk_is_refused_by_its_crc_without_a_data_section_crc(
        compression, tmp_path, originals):
    """
    Check that a chunk with a flipped byte is refused even when the data section CRC is 0.

    Other writers (and this one before it stored it) leave the data section CRC 0; each chunk's own
    CRC, or its decompression, still finds the fault, and the reader names the file.
    """
    bag = _write_bag(tmp_path / 'bag', originals[:200], compression)
    file = bag / 'bag_0.mcap'
    data = bytearray(file.read_bytes())
    footer = len(data) - len(MCAP_MAGIC) - 29
    summary_start = struct.unpack_from('<Q', data, footer + 9)[0]
    struct.pack_into('<I', data, summary_start - 4, 0)  # DataEnd: no data section CRC
    file.write_bytes(data)
    assert len(list(read_bag(bag))) == 200  # intact: read as before
    start, length = _first_chunk(data)
    data[start + length - 20] ^= 0x10  # in the chunk's (compressed) records
    file.write_bytes(data)
    for read in (read_bag, read_messages):
        with pytest.raises(BagError, match=f'^{re.escape(str(file))}: corrupt MCAP file: '):
            list(read(bag))
