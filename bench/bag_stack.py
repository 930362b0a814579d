"""
Bag stack: ``cyl_msgs_util.bag_writer.BagWriter`` against rosbags' rosbag2 Writer (MCAP).

A realistic 10 s, 1 kHz recording: 10 000 /joint_states, 10 000 /joint_commands
(sensor_msgs/JointState), 10 000 /clock and 10 /desired windows (trajectory_msgs/JointTrajectory)
of 1 000 points, as exact CDR bytes (rosbags' serialiser; a raw subscription receives the same
length). For each writer and chunk compression it reports write throughput [messages/s, up to the
closed bag; median and best of the repeats, and per CPU second of the process, which a busy machine
disturbs less], bag directory size [bytes], the chunk compression and chunk count in the MCAP
summary, and what a SIGKILL leaves: a child process writes 25 000 of the 30 010 messages, waits and
is killed; the file is then read with the mcap library (seeking reader, then a linear record scan),
with rosbags' AnyReader and with ``cyl_msgs_util.bag_reader.read_bag``. Finally it times decoding
every message of the bag with rosbags' ``Typestore.deserialize_cdr`` and with
``rclpy.serialization.deserialize_message``.

Usage: ``.venv/bin/python bench/bag_stack.py [--repeats 3]``; prints a JSON document.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
import warnings

import numpy as np


RATE_HZ = 1000
DURATION_S = 10
WINDOWS = 10
WINDOW_POINTS = 1000
KILL_AFTER = 25_000  # messages written before the child is killed
JOINTS = ['joint1', 'joint2', 'joint3']
TOPIC_TYPES = {
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/joint_commands': 'sensor_msgs/msg/JointState',
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/desired': 'trajectory_msgs/msg/JointTrajectory',
}
# (writer, compression) pairs; rosbags' MCAP storage compresses chunks with zstd only
# (CompressionMode.STORAGE).
VARIANTS = [
    ('cyl', 'zstd'),
    ('cyl', 'lz4'),
    ('cyl', 'none'),
    ('rosbags', 'zstd'),
    ('rosbags', 'none'),
]


def recording() -> list[tuple[str, int, bytes]]:
    """(topic, log time [ns], CDR bytes) of the 10 s run, in log-time order."""
    from rosbags.typesys import get_typestore, Stores

    store = get_typestore(Stores.ROS2_JAZZY)
    types = store.types
    time_msg, header_msg = types['builtin_interfaces/msg/Time'], types['std_msgs/msg/Header']

    def stamp(ns):
        return time_msg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def joint_state(ns, position, velocity, effort):
        return types['sensor_msgs/msg/JointState'](
            header=header_msg(stamp=stamp(ns), frame_id=''),
            name=JOINTS,
            position=position,
            velocity=velocity,
            effort=effort,
        )

    def window(ns):
        point = types['trajectory_msgs/msg/JointTrajectoryPoint']
        duration = types['builtin_interfaces/msg/Duration']
        joints = np.arange(3.0)
        points = [
            point(
                positions=np.sin(joints + k * 1e-3),
                velocities=np.cos(joints + k),
                accelerations=np.full(3, -k * 1e-3),
                effort=np.zeros(0),
                time_from_start=duration(sec=k // 1000, nanosec=(k % 1000) * 1_000_000),
            )
            for k in range(WINDOW_POINTS)
        ]
        return types['trajectory_msgs/msg/JointTrajectory'](
            header=header_msg(stamp=stamp(ns), frame_id=''), joint_names=JOINTS, points=points
        )

    def serialize(topic, message) -> bytes:
        return bytes(store.serialize_cdr(message, TOPIC_TYPES[topic]))

    start_ns = 1_700_000_000 * 1_000_000_000
    period_ns = 1_000_000_000 // RATE_HZ
    empty = np.zeros(0)
    messages = []
    for k in range(RATE_HZ * DURATION_S):
        ns = start_ns + k * period_ns
        if k % (RATE_HZ * DURATION_S // WINDOWS) == 0:
            messages.append(('/desired', ns, serialize('/desired', window(ns))))
        q = np.array([np.sin(k * 1e-3), 0.3 + 1e-5 * k, 0.5])
        state = joint_state(ns, q, np.cos(q), np.array([0.1 * k, -2.5, 3.0]))
        command = joint_state(ns, empty, empty, np.array([1.0, 2.0, float(k)]))
        messages.append(('/joint_states', ns, serialize('/joint_states', state)))
        messages.append(('/joint_commands', ns + 1, serialize('/joint_commands', command)))
        clock = types['rosgraph_msgs/msg/Clock'](clock=stamp(k * period_ns))
        messages.append(('/clock', ns + 2, serialize('/clock', clock)))
    return messages


class CylWriter:
    """The project's writer behind the bench's three calls."""

    def __init__(self, path: Path, compression: str):
        from cyl_msgs_util.bag_writer import BagWriter

        self.writer = BagWriter(path, compression=compression)
        for topic, type_name in TOPIC_TYPES.items():
            self.writer.add_topic(topic, type_name)

    def write(self, topic: str, log_time_ns: int, raw: bytes) -> None:
        self.writer.write(topic, raw, log_time_ns)

    def close(self) -> None:
        self.writer.close()


class RosbagsWriter:
    """rosbags.rosbag2.Writer, version 9, MCAP storage, Jazzy type store definitions and hashes."""

    def __init__(self, path: Path, compression: str):
        from rosbags.interfaces import (
            Qos,
            QosDurability,
            QosHistory,
            QosLiveliness,
            QosReliability,
            QosTime,
        )
        from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
        from rosbags.typesys import get_typestore, Stores

        store = get_typestore(Stores.ROS2_JAZZY)
        infinite = QosTime(sec=9223372036, nsec=854775807)
        qos = Qos(
            QosHistory.KEEP_LAST,
            10,
            QosReliability.RELIABLE,
            QosDurability.VOLATILE,
            infinite,
            infinite,
            QosLiveliness.AUTOMATIC,
            infinite,
            False,
        )
        self.writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        if compression == 'zstd':
            self.writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self.writer.open()
        self.connections = {
            topic: self.writer.add_connection(
                topic, type_name, typestore=store, offered_qos_profiles=[qos]
            )
            for topic, type_name in TOPIC_TYPES.items()
        }

    def write(self, topic: str, log_time_ns: int, raw: bytes) -> None:
        self.writer.write(self.connections[topic], log_time_ns, raw)

    def close(self) -> None:
        self.writer.close()


WRITERS = {'cyl': CylWriter, 'rosbags': RosbagsWriter}


def directory_size(path: Path) -> int:
    return sum(file.stat().st_size for file in path.iterdir())


def chunk_summary(bag: Path) -> dict:
    """Chunk count and compressions from the MCAP summary of a closed bag."""
    from mcap.reader import make_reader

    (mcap_file,) = bag.glob('*.mcap')
    with open(mcap_file, 'rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    return {
        'chunks': len(chunks),
        'chunk_compression': sorted({chunk.compression or 'none' for chunk in chunks}),
        'mean_uncompressed_chunk_bytes': round(
            statistics.mean(chunk.uncompressed_size for chunk in chunks)
        ),
    }


def write_bag(writer_name: str, compression: str, path: Path, messages) -> tuple[float, float]:
    """
    Write ``messages`` into a new bag at ``path``; return the time it took.

    The time returned is (wall, process CPU) time [s] to the closed bag.
    """
    wall_start, cpu_start = time.perf_counter(), time.process_time()
    writer = WRITERS[writer_name](path, compression)
    for topic, ns, raw in messages:
        writer.write(topic, ns, raw)
    writer.close()
    return time.perf_counter() - wall_start, time.process_time() - cpu_start


def child_main(writer_name: str, compression: str, path: str) -> None:
    """In the killed child: write KILL_AFTER messages, report it, and wait to be killed."""
    writer = WRITERS[writer_name](Path(path), compression)
    for topic, ns, raw in recording()[:KILL_AFTER]:
        writer.write(topic, ns, raw)
    print(KILL_AFTER, flush=True)
    time.sleep(3600)


def read_killed(bag: Path) -> dict:
    """Messages each reader gets from a killed writer's bag, or the error it raised."""
    from cyl_msgs_util.bag_reader import read_bag
    from mcap.reader import make_reader
    from mcap.records import Message
    from mcap.stream_reader import StreamReader
    from rosbags.highlevel import AnyReader

    (mcap_file,) = bag.glob('*.mcap')
    result = {
        'file_bytes': mcap_file.stat().st_size,
        'metadata_yaml': (bag / 'metadata.yaml').exists(),
    }

    def attempt(name, count):
        try:
            result[name] = count()
        except Exception as error:  # the point: which readers fail, and how
            result[name] = f'{type(error).__name__}: {error}'[:160]

    def seeking():
        with open(mcap_file, 'rb') as stream:
            return sum(1 for _ in make_reader(stream).iter_messages())

    def linear_scan():
        count = 0
        with open(mcap_file, 'rb') as stream:
            try:
                for record in StreamReader(stream).records:
                    count += isinstance(record, Message)
            except Exception:  # the cut record ends the scan
                pass
        return count

    def any_reader():
        with AnyReader([bag]) as reader:
            return sum(1 for _ in reader.messages())

    def own_reader():
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            return sum(1 for _ in read_bag(bag))

    attempt('mcap_make_reader', seeking)
    attempt('mcap_stream_reader_scan', linear_scan)
    attempt('rosbags_anyreader', any_reader)
    attempt('cyl_read_bag', own_reader)
    return result


def kill_mid_write(writer_name: str, compression: str, path: Path) -> dict:
    child = subprocess.Popen(
        [sys.executable, __file__, '--child', writer_name, compression, str(path)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        written = int(child.stdout.readline())
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait()
    return {'written': written} | read_killed(path)


def decode_times(bag: Path) -> dict:
    """Seconds to decode every message of ``bag`` (read with read_bag) with each deserialiser."""
    from cyl_msgs_util.bag_reader import message_class, read_bag
    from rclpy.serialization import deserialize_message
    from rosbags.typesys import get_typestore, Stores

    messages = list(read_bag(bag))
    store = get_typestore(Stores.ROS2_JAZZY)
    classes = {name: message_class(name) for name in set(TOPIC_TYPES.values())}
    times = {}
    started = time.perf_counter()
    for message in messages:
        store.deserialize_cdr(message.raw, message.type_name)
    times['rosbags_deserialize_cdr_s'] = time.perf_counter() - started
    started = time.perf_counter()
    for message in messages:
        deserialize_message(message.raw, classes[message.type_name])
    times['rclpy_deserialize_message_s'] = time.perf_counter() - started
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument(
        '--child', nargs=3, metavar=('WRITER', 'COMPRESSION', 'PATH'), help=argparse.SUPPRESS
    )
    args = parser.parse_args()
    if args.child:
        child_main(*args.child)
        return
    messages = recording()
    results = {'messages': len(messages), 'cdr_bytes': sum(len(raw) for _, _, raw in messages)}
    with tempfile.TemporaryDirectory(prefix='cyl-bench-bags-') as tmp:
        tmp = Path(tmp)
        # Repeats alternate between the variants, so a busy spell of the machine spreads over all.
        seconds = {variant: [] for variant in VARIANTS}
        for repeat in range(args.repeats):
            for writer_name, compression in VARIANTS:
                bag = tmp / f'{writer_name}_{compression}_{repeat}'
                seconds[writer_name, compression].append(
                    write_bag(writer_name, compression, bag, messages)
                )
                if repeat < args.repeats - 1:
                    shutil.rmtree(bag)
        for (writer_name, compression), times in seconds.items():
            key = f'{writer_name}_{compression}'
            bag = tmp / f'{key}_{args.repeats - 1}'
            wall, cpu = zip(*times)
            count = len(messages)
            results[key] = {
                'messages_per_s_median': round(count / statistics.median(wall)),
                'messages_per_s_best': round(count / min(wall)),
                'messages_per_cpu_s_median': round(count / statistics.median(cpu)),
                'bag_bytes': directory_size(bag),
            } | chunk_summary(bag)
            killed = tmp / f'{key}_killed'
            results[key]['sigkill'] = kill_mid_write(writer_name, compression, killed)
            print(key, json.dumps(results[key]), file=sys.stderr, flush=True)
        results['decode'] = decode_times(tmp / f'cyl_zstd_{args.repeats - 1}')
    print(json.dumps(results, indent=2))


if __name__ == '__main__':
    main()
