"""
Tests of the recorder and player nodes.

Nothing lost, every compression, replay timing, signals, SIGKILL (bounded loss, reindex), drop
counts, bad output, disk full.

Each test has its own DDS domain (``ros_domain``) and rclpy context; recorders under test run in
process, or as ``python -m cyl_msgs_util.recorder_node`` subprocesses where signals and exit
statuses are the point.
"""

from contextlib import contextmanager
import math
import os
import resource
import signal
import statistics
import struct
import subprocess
import sys
import threading
import time
import warnings

from conftest import assert_same_fields, wire_cdr
from cyl_control.cli import main as cyl
from cyl_control.graph import isolated_context
from cyl_msgs_util import qos
from cyl_msgs_util.bag_reader import bag_info, read_bag, read_messages, TruncatedBagWarning
from cyl_msgs_util.bag_writer import BagWriter
from cyl_msgs_util.conversions import clock_msg, desired_window_msg, joint_state_msg, stamp_to_ns
from cyl_msgs_util.node_support import ConfigurationError
from cyl_msgs_util.player_node import PlayerNode, replay, START_DELAY
from cyl_msgs_util.recorder_node import DEFAULT_TOPICS, RecorderNode
from mcap.reader import make_reader
import numpy as np
import pytest
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import get_typestore, Stores
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory
import yaml


PERIOD_NS = 1_000_000  # simulated time between the test's samples [ns]
TIMEOUT = 20.0  # s of wall time for anything awaited


class Graph:
    """An EventsExecutor on one context, the nodes added to it, and a way to spin it meanwhile."""

    def __init__(self, context):
        self.context = context
        self.executor = EventsExecutor(context=context)
        self.nodes = []

    def add(self, node_class, *args, **parameters):
        node = node_class(
            *args,
            context=self.context,
            parameter_overrides=[
                Parameter(name, value=value) for name, value in parameters.items()
            ],
        )
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def remove(self, node) -> None:
        self.executor.remove_node(node)
        self.nodes.remove(node)
        node.destroy_node()

    def spin_until(self, condition, timeout=TIMEOUT) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            assert time.monotonic() < deadline, 'timed out'
            self.executor.spin_once(timeout_sec=0.01)

    @contextmanager
    def spinning(self):
        """
        Spin in a background thread for the duration of the block.

        The test thread publishes meanwhile.
        """
        stop = threading.Event()

        def spin():
            while not stop.is_set():
                self.executor.spin_once(timeout_sec=0.01)

        thread = threading.Thread(target=spin)
        thread.start()
        try:
            yield
        finally:
            stop.set()
            thread.join()


@pytest.fixture(autouse=True)
def ros_log_dir(tmp_path, monkeypatch):
    """Send the rcl log files of this test's processes to its temporary directory."""
    monkeypatch.setenv('ROS_LOG_DIR', str(tmp_path / 'log'))


@pytest.fixture
def graph(ros_domain):
    with isolated_context(ros_domain) as context:
        graph = Graph(context)
        try:
            yield graph
        finally:
            graph.executor.shutdown()
            for node in graph.nodes:
                node.destroy_node()


def state(k: int) -> JointState:
    """Sample k of the test's joint states, stamped k ms, every field varying with k."""
    return joint_state_msg(
        k * PERIOD_NS,
        position=[math.sin(k), 0.3 + 1e-6 * k, 0.5],
        velocity=[math.cos(k), -0.1, 1e-3 * k],
        effort=[0.1 * k, -2.5, 1e-300],
    )


class Source:
    """
    The test's publishers of /joint_states and /clock, with the workbench's QoS.

    ``history``: publisher history depth [messages] for subscribers in another process. Reliable
    delivery can only repair what the publisher still holds: beyond that many samples, a recorder
    process descheduled at full speed, or one still matching the publisher when publishing starts,
    loses samples (a 100-deep history lost blocks of hundreds at 4000 samples/s on a busy machine).
    """

    def __init__(self, context, history=None):
        def profile(workbench):
            return (
                workbench
                if history is None
                else QoSProfile(
                    depth=history,
                    reliability=workbench.reliability,
                    durability=workbench.durability,
                )
            )

        self.node = Node('source', context=context)
        self.states = self.node.create_publisher(
            JointState, qos.JOINT_STATES, profile(qos.CONTROL_QOS)
        )
        self.clock = self.node.create_publisher(Clock, qos.CLOCK, profile(qos.CLOCK_QOS))
        self.sent = 0

    def matched(self) -> bool:
        return self.states.get_subscription_count() > 0 and self.clock.get_subscription_count() > 0

    def wait_for_match(self) -> None:
        deadline = time.monotonic() + TIMEOUT
        while not self.matched():
            assert time.monotonic() < deadline, 'no recorder subscribed'
            time.sleep(0.01)

    def publish(self, count: int, interval: float = 0.0) -> None:
        """
        Publish the next ``count`` samples (state and clock), ``interval`` s apart.

        An ``interval`` of 0 publishes at full speed.
        """
        for k in range(self.sent, self.sent + count):
            self.states.publish(state(k))
            self.clock.publish(clock_msg(k * PERIOD_NS))
            if interval:
                time.sleep(interval)
        self.sent += count


def record(graph, output, count, interval=0.0, **parameters) -> RecorderNode:
    """Record ``count`` samples from a Source with an in-process recorder; return it closed."""
    recorder = graph.add(RecorderNode, output=str(output), **parameters)
    source = Source(graph.context)
    graph.nodes.append(source.node)
    graph.spin_until(source.matched)
    with graph.spinning():
        source.publish(count, interval)
        deadline = time.monotonic() + TIMEOUT
        while (
            min(recorder.counts[qos.JOINT_STATES], recorder.counts[qos.CLOCK]) < count
            and time.monotonic() < deadline
        ):
            time.sleep(0.01)
    recorder.close()
    return recorder


def stamps(bag, topic):
    """Header (or clock) stamps [ns] of ``topic``'s messages in ``bag``, in order."""
    return [
        stamp_to_ns(message.clock if topic == qos.CLOCK else message.header.stamp)
        for _, message, _ in read_messages(bag, [topic])
    ]


def assert_same_messages(expected, decoded):
    """
    Assert that ``decoded`` has the fields of rclpy messages ``expected``.

    ``decoded`` are the rosbags messages read back.
    """
    assert len(decoded) == len(expected)
    for index, (want, got) in enumerate(zip(expected, decoded)):
        assert_same_fields(want, got, f'message {index}')


def metadata_counts(bag):
    metadata = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return {
        entry['topic_metadata']['name']: entry['message_count']
        for entry in metadata['topics_with_message_count']
    }


def window(k: int) -> JointTrajectory:
    """/desired window k: 3 + k % 4 points, the first stamped k ms."""
    return desired_window_msg(
        k * PERIOD_NS,
        PERIOD_NS,
        [(np.full(3, 0.1 * k), np.arange(3.0), np.ones(3) * i) for i in range(3 + k % 4)],
    )


def test_recorder_loses_nothing_at_full_speed(graph, tmp_path):
    count, windows = 3000, 20
    before_ns = time.time_ns()
    desired = graph.add(Node, 'trajectory').create_publisher(
        JointTrajectory, qos.DESIRED, qos.DESIRED_QOS
    )
    for k in range(windows):  # before the recorder exists: transient local keeps the last 4 for it
        desired.publish(window(k))
    recorder = record(graph, tmp_path / 'bag', count)
    after_ns = time.time_ns()
    assert recorder.counts == {
        qos.JOINT_STATES: count,
        qos.DESIRED: 4,
        qos.JOINT_COMMANDS: 0,
        qos.CLOCK: count,
    }

    recorded = {topic: [] for topic in DEFAULT_TOPICS}
    for topic, message, log_time_ns in read_messages(tmp_path / 'bag'):
        recorded[topic].append(message)
        assert before_ns <= log_time_ns <= after_ns  # receive time on the system clock
    assert_same_messages([state(k) for k in range(count)], recorded[qos.JOINT_STATES])
    assert_same_messages([clock_msg(k * PERIOD_NS) for k in range(count)], recorded[qos.CLOCK])
    assert_same_messages([window(k) for k in range(windows - 4, windows)], recorded[qos.DESIRED])

    # The stored bytes are exact CDR payloads: rosbags' deserialize_cdr accepts no trailing bytes,
    # which serialize_message leaves in a JointTrajectory (12 per point).
    (desired_raw, *_) = [message.raw for message in read_bag(tmp_path / 'bag', [qos.DESIRED])]
    assert len(desired_raw) < len(serialize_message(window(windows - 4)))
    typestore = get_typestore(Stores.ROS2_JAZZY)
    with RosbagsReader(tmp_path / 'bag') as reader:
        decoded = {topic: [] for topic in DEFAULT_TOPICS}
        for connection, _, raw in reader.messages():
            decoded[connection.topic].append(typestore.deserialize_cdr(raw, connection.msgtype))
    for k, (want, got) in enumerate(
        zip(recorded[qos.JOINT_STATES], decoded[qos.JOINT_STATES], strict=True)
    ):
        assert (got.header.stamp.sec, got.header.stamp.nanosec) == (
            want.header.stamp.sec,
            want.header.stamp.nanosec,
        )
        assert got.name == list(want.name)
        assert [got.position.tolist(), got.velocity.tolist(), got.effort.tolist()] == [
            want.position.tolist(),
            want.velocity.tolist(),
            want.effort.tolist(),
        ], k
    assert [stamp_to_ns(message.clock) for message in decoded[qos.CLOCK]] == [
        k * PERIOD_NS for k in range(count)
    ]
    for want, got in zip(recorded[qos.DESIRED], decoded[qos.DESIRED], strict=True):
        assert [point.positions.tolist() for point in got.points] == [
            list(point.positions) for point in want.points
        ]


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_every_compression_gives_a_readable_bag_with_matching_metadata(
    graph, tmp_path, compression
):
    count = 500
    recorder = record(graph, tmp_path / 'bag', count, compression=compression, chunk_size=8 * 1024)
    counts = metadata_counts(tmp_path / 'bag')
    assert counts == recorder.counts
    assert counts == {
        topic: entry['message_count']
        for topic, entry in bag_info(tmp_path / 'bag')['topics'].items()
    }
    assert counts[qos.JOINT_STATES] == counts[qos.CLOCK] == count
    with RosbagsReader(tmp_path / 'bag') as reader:
        assert reader.message_count == 2 * count
    assert stamps(tmp_path / 'bag', qos.JOINT_STATES) == [k * PERIOD_NS for k in range(count)]
    with open(tmp_path / 'bag' / 'bag_0.mcap', 'rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    assert len(chunks) > 1
    assert {chunk.compression for chunk in chunks} == {
        '' if compression == 'none' else compression
    }


def test_player_republishes_every_message_in_order_with_its_timing_and_stamps(graph, tmp_path):
    count, interval, rate = 200, 0.005, 10.0
    record(graph, tmp_path / 'bag', count, interval=interval)
    graph.remove(next(node for node in graph.nodes if isinstance(node, RecorderNode)))
    stored = [(message.topic, message.log_time_ns) for message in read_bag(tmp_path / 'bag')]

    received = []
    listener = graph.add(Node, 'listener', use_sim_time=True)
    for msg_type, topic, profile in (
        (JointState, qos.JOINT_STATES, qos.CONTROL_QOS),
        (Clock, qos.CLOCK, qos.CLOCK_QOS),
    ):
        listener.create_subscription(
            msg_type,
            topic,
            lambda message, topic=topic: received.append((topic, message, time.monotonic_ns())),
            profile,
        )
    player = graph.add(PlayerNode, bag=str(tmp_path / 'bag'), rate=rate, start_delay=0.1)
    graph.spin_until(player.finished.done)
    graph.spin_until(lambda: len(received) == len(stored), timeout=2.0)

    assert player.counts == {
        qos.JOINT_STATES: count,
        qos.DESIRED: 0,
        qos.JOINT_COMMANDS: 0,
        qos.CLOCK: count,
    }
    assert [topic for topic, _, _ in received] == [topic for topic, _ in stored]
    assert [
        stamp_to_ns(message.header.stamp)
        for topic, message, _ in received
        if topic == qos.JOINT_STATES
    ] == [k * PERIOD_NS for k in range(count)]
    # Wall time between messages: the recorded one divided by rate (about 50 ms from the first
    # to the last), within the 1 ms player tick. A scheduling pause of the machine delays the
    # messages due meanwhile (they then go out at once) and a late first message shifts the rest:
    # so most, not all, keep their time about the typical offset.
    lateness = [
        (received[index][2] - received[0][2]) - (stored[index][1] - stored[0][1]) / rate
        for index in range(len(stored))
    ]
    typical = statistics.median(lateness)
    on_time = sum(abs(late - typical) < 5e6 for late in lateness)
    assert on_time >= 0.8 * len(lateness), sorted(lateness)
    # A node on simulation time follows the bag's /clock (its time source has a subscription of its
    # own).
    graph.spin_until(
        lambda: listener.get_clock().now().nanoseconds == (count - 1) * PERIOD_NS, timeout=1.0
    )


def test_replay_publishes_the_selected_topics_once(graph, tmp_path):
    with BagWriter(tmp_path / 'bag', compression='none') as writer:
        writer.add_topic(qos.CLOCK, 'rosgraph_msgs/msg/Clock')
        writer.add_topic(qos.JOINT_STATES, 'sensor_msgs/msg/JointState')
        for k in range(100):  # 1 s at 100 Hz of log time
            log_time_ns = 1_700_000_000_000_000_000 + k * 10_000_000
            writer.write(qos.CLOCK, wire_cdr(clock_msg(k * PERIOD_NS)), log_time_ns)
            writer.write(qos.JOINT_STATES, wire_cdr(state(k)), log_time_ns)
    received = {qos.CLOCK: [], qos.JOINT_STATES: []}
    listener = graph.add(Node, 'listener')
    listener.create_subscription(Clock, qos.CLOCK, received[qos.CLOCK].append, qos.CLOCK_QOS)
    listener.create_subscription(
        JointState, qos.JOINT_STATES, received[qos.JOINT_STATES].append, qos.CONTROL_QOS
    )
    rate = 5.0
    with graph.spinning():
        started = time.monotonic()
        counts = replay(tmp_path / 'bag', rate=rate, topics=[qos.CLOCK], context=graph.context)
        elapsed = time.monotonic() - started
        time.sleep(0.05)
    assert counts == {qos.CLOCK: 100}
    assert [stamp_to_ns(message.clock) for message in received[qos.CLOCK]] == [
        k * PERIOD_NS for k in range(100)
    ]
    assert received[qos.JOINT_STATES] == []
    expected = START_DELAY + 0.99 / rate  # 0.99 s of log time from the first message to the last
    assert expected - 0.01 < elapsed < expected + 0.5


def test_other_topics_are_recorded_once_discovered_with_the_offered_qos(graph, tmp_path):
    recorder = graph.add(RecorderNode, output=str(tmp_path / 'bag'), topics=['chatter', qos.CLOCK])
    talker = graph.add(Node, 'talker')
    best_effort = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
    publisher = talker.create_publisher(String, '/chatter', best_effort)
    graph.spin_until(
        lambda: publisher.get_subscription_count() > 0
    )  # best effort matches best effort
    with graph.spinning():
        for k in range(50):
            publisher.publish(String(data=f'message {k}'))
            time.sleep(0.001)
        deadline = time.monotonic() + TIMEOUT
        while recorder.counts['/chatter'] < 50 and time.monotonic() < deadline:
            time.sleep(0.01)
    recorder.close()
    assert recorder.counts == {qos.CLOCK: 0, '/chatter': 50}
    assert [message.data for _, message, _ in read_messages(tmp_path / 'bag', ['/chatter'])] == [
        f'message {k}' for k in range(50)
    ]
    with open(tmp_path / 'bag' / 'bag_0.mcap', 'rb') as stream:
        channels = {
            channel.topic: channel
            for channel in make_reader(stream).get_summary().channels.values()
        }
    (offered,) = yaml.safe_load(channels['/chatter'].metadata['offered_qos_profiles'])
    assert (offered['reliability'], offered['durability']) == ('best_effort', 'volatile')


def start_recorder(output, *arguments, **popen_options):
    """
    Start a recorder executable (``python -m``) on ROS_DOMAIN_ID.

    Its output and log are merged into its stdout.
    """
    return subprocess.Popen(
        [
            sys.executable,
            '-m',
            'cyl_msgs_util.recorder_node',
            '--ros-args',
            '-p',
            f'output:={output}',
            *arguments,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        **popen_options,
    )


@contextmanager
def recorder_process(output, *arguments, **popen_options):
    """
    Yield a started recorder process and a Source in this process that it has matched.

    The process ends after.
    """
    process = start_recorder(output, *arguments, **popen_options)
    try:
        with isolated_context(int(os.environ['ROS_DOMAIN_ID'])) as context:
            source = Source(context, history=10_000)
            source.wait_for_match()
            yield process, source
            source.node.destroy_node()
    finally:
        if process.poll() is None:
            process.kill()
        process.wait()


def wait_for_chunks(bag, messages: int) -> int:
    """
    Wait until a running recorder's complete chunks hold ``messages``; return how many they hold.

    Samples the recorder missed while matching the publisher are resent on its next heartbeat (up
    to seconds).
    """
    deadline = time.monotonic() + TIMEOUT
    while True:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', TruncatedBagWarning)
            try:
                stored = sum(1 for _ in read_bag(bag))
            except (
                struct.error
            ):  # read_bag's recovery fails on a record cut short: a write seen half done
                stored = 0
        if stored >= messages or time.monotonic() > deadline:
            return stored
        time.sleep(0.05)


def assert_gap_free_prefix(bag, sent):
    """
    Assert each topic's recorded stamps are the first n of the ``sent`` samples, n > 0.

    Return the messages stored.
    """
    total = 0
    for topic in (qos.JOINT_STATES, qos.CLOCK):
        recorded = stamps(bag, topic)
        assert 0 < len(recorded) <= sent and recorded == [
            k * PERIOD_NS for k in range(len(recorded))
        ], topic
        total += len(recorded)
    return total


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_signal_finalises_the_bag_and_exits_0(ros_domain, tmp_path, signum):
    bag, count, chunk_size = tmp_path / 'bag', 1000, 4096
    with recorder_process(bag, '-p', f'chunk_size:={chunk_size}') as (process, source):
        source.publish(count)
        stored = wait_for_chunks(bag, 2 * count - chunk_size // 40)
        publishing = threading.Thread(target=source.publish, args=(300, 0.001))
        publishing.start()
        time.sleep(0.1)
        process.send_signal(signum)  # while the source publishes
        output, _ = process.communicate(timeout=TIMEOUT)
        publishing.join()
    assert process.returncode == 0, output
    with warnings.catch_warnings():
        warnings.simplefilter(
            'error', TruncatedBagWarning
        )  # complete MCAP file: summary and footer
        counts = metadata_counts(bag)
        total = assert_gap_free_prefix(bag, source.sent)
    assert sum(counts.values()) == total == bag_info(bag)['message_count'] >= stored
    assert counts[qos.JOINT_STATES] >= count and counts[qos.CLOCK] >= count
    assert f'recorded {total} messages to {bag}' in output


def test_sigkill_leaves_the_bag_readable_up_to_its_last_complete_chunk(ros_domain, tmp_path):
    bag, count, chunk_size = tmp_path / 'bag', 1000, 4096
    with recorder_process(bag, '-p', 'compression:=lz4', '-p', f'chunk_size:={chunk_size}') as (
        process,
        source,
    ):
        source.publish(count)
        stored = wait_for_chunks(bag, 2 * count - chunk_size // 40)
        process.send_signal(signal.SIGKILL)
        process.wait()
    assert not (bag / 'metadata.yaml').exists()
    with pytest.warns(TruncatedBagWarning, match='truncated'):
        total = assert_gap_free_prefix(bag, count)
    # Only the open chunk is lost: 4 KiB of records, each more than 40 bytes (MCAP Message header
    # 31 bytes).
    assert total >= stored >= 2 * count - chunk_size // 40


def test_unwritable_output_exits_2_with_one_line_naming_it(ros_domain, tmp_path):
    regular_file = tmp_path / 'file'
    regular_file.write_text('not a directory')
    process = start_recorder(regular_file / 'bag')
    output, _ = process.communicate(timeout=TIMEOUT)
    assert process.returncode == 2, output
    (line,) = [line for line in output.splitlines() if 'error' in line.lower()]
    assert str(regular_file / 'bag') in line and 'Traceback' not in output


def test_non_empty_output_directory_is_a_configuration_error(graph, tmp_path):
    (tmp_path / 'bag').mkdir()
    (tmp_path / 'bag' / 'metadata.yaml').write_text('old bag')
    with pytest.raises(ConfigurationError, match=f'output.*{tmp_path / "bag"}.*not empty'):
        graph.add(RecorderNode, output=str(tmp_path / 'bag'))


def test_write_error_is_logged_and_ends_the_recorder_with_status_1(ros_domain, tmp_path):
    limit = (
        1024 * 1024
    )  # bytes per file the recorder may write (RLIMIT_FSIZE; Python ignores SIGXFSZ)
    bag = tmp_path / 'bag'

    def limit_file_size():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    with recorder_process(
        bag, '-p', 'compression:=none', '-p', 'chunk_size:=65536', preexec_fn=limit_file_size
    ) as (process, source):
        while process.poll() is None and source.sent < 100_000:
            source.publish(1000)
        output, _ = process.communicate(timeout=TIMEOUT)
    assert process.returncode == 1, output
    assert f'cannot write bag {bag}' in output and 'recording stopped' in output
    # the final line counts what was received and not written (at least the failed write)
    (summary,) = [line for line in output.splitlines() if f'messages to {bag}' in line]
    assert int(summary.split('; dropped ')[1].split(',')[0]) >= 1, summary


def test_recorder_reports_its_counts_and_drops_on_diagnostics(graph, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray

    reports = []
    listener = graph.add(Node, 'listener')
    listener.create_subscription(DiagnosticArray, qos.DIAGNOSTICS, reports.append, 10)
    recorder = graph.add(RecorderNode, output=str(tmp_path / 'bag'))
    source = Source(graph.context)
    graph.nodes.append(source.node)
    graph.spin_until(source.matched)
    with graph.spinning():
        source.publish(200)
    graph.spin_until(lambda: recorder.counts[qos.JOINT_STATES] == 200)

    def values():
        statuses = [s for array in reports for s in array.status if s.name == '/recorder']
        return {kv.key: kv.value for kv in statuses[-1].values} if statuses else {}

    graph.spin_until(lambda: values().get(f'recorded {qos.JOINT_STATES}') == '200')
    assert values()[f'dropped {qos.JOINT_STATES}'] == '0'
    assert values()['output'] == str(tmp_path / 'bag')


def assert_whole(bag, messages):
    """Assert that rosbags' AnyReader, the mcap seeking reader and bag_reader read ``messages``."""
    with AnyReader([bag]) as reader:
        assert reader.message_count == messages
        assert sum(1 for _ in reader.messages()) == messages
    with open(bag / 'bag_0.mcap', 'rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary.statistics.message_count == messages and summary.chunk_indexes
    with warnings.catch_warnings():
        warnings.simplefilter('error', TruncatedBagWarning)
        assert sum(metadata_counts(bag).values()) == sum(1 for _ in read_bag(bag)) == messages


def test_sigkill_of_an_idle_recorder_loses_nothing_and_reindex_makes_the_bag_whole(
    ros_domain, tmp_path, capsys
):
    # 2000 messages (about 100 KB) never fill the default 1 MiB chunk: flush_period writes it.
    bag, count = tmp_path / 'bag', 1000
    with recorder_process(bag, '-p', 'custom_data:=[run=idle]') as (process, source):
        source.publish(count)
        stored = wait_for_chunks(bag, 2 * count)
        process.send_signal(signal.SIGKILL)
        process.wait()
    assert stored == 2 * count
    assert not (bag / 'metadata.yaml').exists()
    with pytest.raises(FileNotFoundError, match='metadata'):
        AnyReader([bag]).open()  # rosbags cannot read a killed bag
    assert cyl(['reindex', str(bag)]) == 0
    assert f'reindexed {bag}: {2 * count} messages' in capsys.readouterr().out
    assert_whole(bag, 2 * count)
    assert_gap_free_prefix(bag, count)
    assert sorted(p.name for p in bag.iterdir()) == ['bag_0.mcap', 'metadata.yaml']


def test_sigkill_under_load_loses_at_most_about_a_flush_period(ros_domain, tmp_path):
    bag, rate_hz, flush_period = tmp_path / 'bag', 1000, 0.5
    with recorder_process(bag, '-p', f'flush_period:={flush_period}') as (process, source):
        publishing = threading.Thread(target=source.publish, args=(4 * rate_hz, 1 / rate_hz))
        publishing.start()
        while source.sent < 2 * rate_hz:  # at least 2 s of publishing, whatever the speed
            time.sleep(0.01)
        process.send_signal(signal.SIGKILL)
        killed_ns = time.time_ns()
        process.wait()
        publishing.join()
    with pytest.warns(TruncatedBagWarning):
        assert_gap_free_prefix(bag, source.sent)
        last_logged_ns = max(message.log_time_ns for message in read_bag(bag))
    lost = (killed_ns - last_logged_ns) / 1e9
    print(f'SIGKILL lost the last {lost:.3f} s of received data')
    assert lost < 2 * flush_period + 0.5  # the open chunk, at most flush_period old, and a timer
    assert cyl(['reindex', str(bag)]) == 0
    with AnyReader([bag]) as reader:
        assert reader.message_count == sum(1 for _ in read_bag(bag)) > 0


def test_reindex_keeps_a_finalised_bag_and_its_custom_data(graph, tmp_path):
    bag = tmp_path / 'bag'
    record(graph, bag, 300, compression='lz4', chunk_size=4096, custom_data=['run="a"'])
    before = list(read_bag(bag))
    assert cyl(['reindex', str(bag)]) == 0
    assert list(read_bag(bag)) == before
    assert_whole(bag, len(before))
    information = yaml.safe_load((bag / 'metadata.yaml').read_text())
    assert information['rosbag2_bagfile_information']['custom_data'] == {'run': '"a"'}
    with open(bag / 'bag_0.mcap', 'rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    assert {chunk.compression for chunk in chunks} == {'lz4'}  # as recorded


def test_reindex_refuses_what_is_not_a_bag_in_one_line(tmp_path, capsys):
    (tmp_path / 'empty').mkdir()
    assert cyl(['reindex', str(tmp_path / 'empty')]) == 2
    assert capsys.readouterr().err.strip() == (
        f'cyl: error: {tmp_path / "empty"}: expected one .mcap file, found 0'
    )


def test_a_recorder_of_a_run_leaves_another_run_s_messages_out_and_counts_them(graph, tmp_path):
    recorder = graph.add(RecorderNode, output=str(tmp_path / 'bag'), run_id='mine')
    node = graph.add(Node, 'two_runs')
    states = node.create_publisher(JointState, qos.JOINT_STATES, qos.CONTROL_QOS)
    commands = node.create_publisher(JointState, qos.JOINT_COMMANDS, qos.CONTROL_QOS)
    graph.spin_until(lambda: states.get_subscription_count() and commands.get_subscription_count())
    for k in range(200):
        run_id = 'mine' if k % 2 else 'other'
        states.publish(joint_state_msg(k * PERIOD_NS, [0.1] * 3, [0.0] * 3, run_id=run_id))
        commands.publish(joint_state_msg(k * PERIOD_NS, effort=[1.0] * 3, run_id=run_id))
    graph.spin_until(lambda: recorder.counts[qos.JOINT_STATES] + recorder.counts[
        qos.JOINT_COMMANDS] + sum(recorder.foreign.values()) == 400)
    recorder.close()
    assert recorder.foreign == {qos.JOINT_STATES: 100, qos.JOINT_COMMANDS: 100}
    for topic in (qos.JOINT_STATES, qos.JOINT_COMMANDS):
        frames = [message.header.frame_id for _, message, _ in read_messages(tmp_path / 'bag',
                                                                             [topic])]
        assert frames == ['mine'] * 100
        assert stamps(tmp_path / 'bag', topic) == [k * PERIOD_NS for k in range(1, 200, 2)]


def test_with_match_timeout_states_are_subscribed_once_commands_and_windows_match(
        graph, tmp_path):
    """The recorder takes /joint_states only after /joint_commands and /desired matched it."""
    from trajectory_msgs.msg import JointTrajectory

    recorder = graph.add(RecorderNode, output=str(tmp_path / 'bag'), match_timeout=60.0)
    probe = Node('probe', context=graph.context)
    graph.nodes.append(probe)
    states = probe.create_publisher(JointState, qos.JOINT_STATES, qos.CONTROL_QOS)
    graph.spin_until(lambda: recorder.subscriptions_by_topic.keys() >= {
        qos.JOINT_COMMANDS, qos.DESIRED})
    for _ in range(50):  # 0.5 s with neither publisher: /joint_states stays unsubscribed
        graph.executor.spin_once(timeout_sec=0.01)
    assert qos.JOINT_STATES not in recorder.subscriptions_by_topic
    probe.create_publisher(JointState, qos.JOINT_COMMANDS, qos.CONTROL_QOS)
    for _ in range(50):
        graph.executor.spin_once(timeout_sec=0.01)
    assert qos.JOINT_STATES not in recorder.subscriptions_by_topic  # /desired still unmatched
    probe.create_publisher(JointTrajectory, qos.DESIRED, qos.DESIRED_QOS)
    graph.spin_until(lambda: states.get_subscription_count() == 1)
    recorder.close()


def test_match_timeout_ends_the_wait_with_a_warning(graph, tmp_path):
    recorder = graph.add(RecorderNode, output=str(tmp_path / 'bag'), match_timeout=0.3)
    started = time.monotonic()
    graph.spin_until(lambda: qos.JOINT_STATES in recorder.subscriptions_by_topic)
    assert time.monotonic() - started >= 0.3
    recorder.close()
