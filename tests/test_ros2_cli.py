"""
The venv's ``ros2`` fallback against live nodes, in a domain of this module's own.

A ``controller_host`` process and an in-process ``talker`` (a JointState on /probe at 50 Hz, its
stamp counting the messages) make the graph; ``ros2 node/topic/param/bag`` run as a user types
them and their output is checked in ros2cli's shape.
"""

import re
import signal
import subprocess
import threading
import time

from conftest import next_domain, NodeProcess, VENV_BIN
from cyl_control.controllers.base import controller_schema
from cyl_control.graph import isolated_context
from cyl_msgs_util import qos
from cyl_msgs_util.bag_reader import read_bag
import pytest
import rclpy
from rclpy.experimental.events_executor import EventsExecutor
from sensor_msgs.msg import JointState
import yaml


SPIN = ['--spin-time', '3']  #: discovery time of each command, generous for a loaded machine
NODE_WAIT = ['--timeout', '20']  #: a param verb waits this long for its node to be discovered


class Talker:
    """Publishes /probe while ``talking`` is set; keeps the stamps heard on /probe in ``heard``."""

    def __init__(self, context):
        self.node = rclpy.create_node('talker', context=context)
        self.talking, self.sent, self.heard = threading.Event(), 0, []
        self.talking.set()
        self.publisher = self.node.create_publisher(JointState, '/probe', qos.CONTROL_QOS)
        self.node.create_subscription(
            JointState, '/probe', lambda msg: self.heard.append(msg.header.stamp.sec),
            qos.CONTROL_QOS
        )
        self.node.create_timer(0.02, self.publish)

    def publish(self):
        if self.talking.is_set():
            self.sent += 1
            self.publisher.publish(probe(self.sent))


def probe(count: int) -> JointState:
    """Return the talker's message number ``count``: stamp sec = count, positions from it."""
    msg = JointState(name=['joint1', 'joint2', 'joint3'], position=[count * 0.5, 0.25, -1.0])
    msg.header.stamp.sec, msg.header.frame_id = count, 'live'
    return msg


def wait_for(condition, what: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f'timed out waiting for {what}'
        time.sleep(0.05)


@pytest.fixture(scope='module')
def live(tmp_path_factory):
    """Yield the talker of a graph with a controller_host process, in a domain of its own."""
    with pytest.MonkeyPatch.context() as patch:
        domain = next_domain()
        patch.setenv('ROS_DOMAIN_ID', str(domain))
        patch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        host = NodeProcess(tmp_path_factory.mktemp('logs'), 'cyl_control', 'controller_host')
        with isolated_context(domain) as context:
            talker = Talker(context)
            stop = threading.Event()
            spinner = threading.Thread(target=spin, args=(talker.node, stop))
            spinner.start()
            try:
                wait_for(lambda: 'controller_host' in talker.node.get_node_names(), host.output())
                yield talker
            finally:
                stop.set()
                spinner.join()
                talker.node.destroy_node()
                host.stop()


def spin(node, stop: threading.Event) -> None:
    """Spin ``node`` on an executor of this thread's own until ``stop`` is set."""
    executor = EventsExecutor(context=node.context)
    executor.add_node(node)
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.1)
    executor.shutdown()


def ros2(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(VENV_BIN / 'ros2'), *args], capture_output=True, text=True, timeout=timeout
    )


def ros2_discovered(holds, *args: str) -> subprocess.CompletedProcess:
    """Run ``ros2 *args`` again (up to 5 times) until ``holds(output)``: discovery may lag."""
    for _ in range(5):
        proc = ros2(*args)
        if holds(proc.stdout):
            break
    return proc


def test_node_and_topic_list_and_info(live):
    expected_nodes = {'/controller_host', '/talker'}
    nodes = ros2_discovered(
        lambda out: expected_nodes <= set(out.splitlines()), 'node', 'list', *SPIN
    ).stdout.splitlines()
    assert expected_nodes <= set(nodes)
    assert not [name for name in nodes if name.startswith('/_')]  # hidden: its own node
    assert any(name.startswith('/_ros2cli_') for name in ros2('node', 'list', '-a').stdout.split())
    expected_topics = {
        '/probe [sensor_msgs/msg/JointState]',
        '/joint_commands [sensor_msgs/msg/JointState]',
        '/desired [trajectory_msgs/msg/JointTrajectory]',
    }
    topics = ros2_discovered(
        lambda out: expected_topics <= set(out.splitlines()), 'topic', 'list', '-t', *SPIN
    ).stdout.splitlines()
    assert expected_topics <= set(topics)
    info = 'Type: sensor_msgs/msg/JointState\nPublisher count: 1\nSubscription count: 0\n'
    assert ros2_discovered(
        lambda out: out == info, 'topic', 'info', '/joint_commands', *SPIN
    ).stdout == info
    talker = 'Publisher count: 1\n\nNode name: talker\nNode namespace: /\n'
    proc = ros2_discovered(lambda out: talker in out, 'topic', 'info', '-v', '/probe', *SPIN)
    verbose = proc.stdout
    assert talker in verbose, proc.stderr
    assert 'Endpoint type: PUBLISHER' in verbose and 'Reliability: RELIABLE' in verbose
    unknown = ros2('topic', 'info', '/nothing', *SPIN)
    assert (unknown.returncode, unknown.stderr) == (1, "Unknown topic '/nothing'\n")


def test_topic_echo_once_prints_one_message_as_yaml(live):
    proc = ros2('topic', 'echo', '/probe', '--once')
    assert proc.returncode == 0, proc.stderr
    document, rest = proc.stdout.split('---\n')
    assert rest == ''
    message = yaml.safe_load(document)
    sent = probe(message['header']['stamp']['sec'])
    assert message == {
        'header': {'stamp': {'sec': sent.header.stamp.sec, 'nanosec': 0}, 'frame_id': 'live'},
        'name': list(sent.name),
        'position': list(sent.position),
        'velocity': [],
        'effort': [],
    }
    cut = ros2('topic', 'echo', '/probe', '--once', '--truncate-length', '2').stdout
    assert yaml.safe_load(cut.split('---')[0])['name'] == ['jo...', 'jo...', '...']


def test_topic_hz_reports_rate_and_spread_until_interrupted(live, tmp_path):
    log = tmp_path / 'hz.log'
    with open(log, 'w') as out:
        hz = subprocess.Popen([str(VENV_BIN / 'ros2'), 'topic', 'hz', '/probe'], stdout=out)
    try:
        wait_for(lambda: log.read_text().count('\n') >= 2, 'a rate report')
    finally:
        hz.send_signal(signal.SIGINT)
        assert hz.wait(timeout=30) == 0
    rate, low, high, spread, window = re.match(
        r'average rate: (\S+)\n\tmin: (\S+)s max: (\S+)s std dev: (\S+)s window: (\d+)\n',
        log.read_text(),
    ).groups()
    # min and max are printed to the millisecond: 1 / rate lies between them to that rounding
    assert float(low) - 5e-4 <= 1 / float(rate) <= float(high) + 5e-4 and float(spread) >= 0
    assert int(window) >= 1


def test_param_list_get_set_describe_dump(live):
    node = '/controller_host'
    names = ros2_discovered(
        lambda out: '  controller' in out, 'param', 'list', node, *SPIN
    ).stdout.splitlines()
    assert {'  controller', '  robust.k', '  pid.kp', '  use_sim_time'} <= set(names)
    assert names == sorted(names)
    every = ros2_discovered(
        lambda out: f'{node}:\n  controller\n' in out,
        'param', 'list', '--filter', 'controller', *SPIN,
    ).stdout
    assert f'{node}:\n  controller\n' in every and '/talker:' not in every
    got = ros2('param', 'get', node, 'controller', *NODE_WAIT)
    assert got.stdout == 'String value is: robust\n', got.stderr
    set_pid = ros2('param', 'set', node, 'controller', 'pid', *NODE_WAIT)
    assert set_pid.stdout == 'Set parameter successful\n', set_pid.stderr
    assert ros2('param', 'get', node, 'controller', '--hide-type', *NODE_WAIT).stdout == 'pid\n'
    refused = ros2('param', 'set', node, 'controller', 'nope', *NODE_WAIT)
    assert refused.stderr.startswith('Setting parameter failed: controller must be one of')
    assert ros2('param', 'set', node, 'robust.k', '2.5', *NODE_WAIT).returncode == 0
    assert ros2('param', 'get', node, 'robust.k', *NODE_WAIT).stdout == 'Double value is: 2.5\n'
    description = controller_schema('robust')['k'].description
    assert ros2('param', 'describe', node, 'robust.k', *NODE_WAIT).stdout == (
        f'Parameter name: robust.k\n  Type: double\n  Description: {description}\n'
        '  Constraints:\n    Min value: 0.0\n    Max value: inf\n'
    )
    dump = ros2('param', 'dump', node, *NODE_WAIT).stdout
    dumped = yaml.safe_load(dump)[node]['ros__parameters']
    assert (dumped['controller'], dumped['robust']['k'], dumped['pid']['kp']) == ('pid', 2.5, 20.0)
    assert 'rho' not in dumped['robust']  # declared without a value: unset
    missing = ros2('param', 'get', '/nobody', 'x')
    assert (missing.returncode, missing.stderr) == (1, 'Node not found\n')


def test_bag_record_info_reindex_play(live, tmp_path):
    bag = tmp_path / 'probe_bag'
    log = tmp_path / 'record.log'
    with open(log, 'w') as out:
        recorder = subprocess.Popen(
            [str(VENV_BIN / 'ros2'), 'bag', 'record', '-o', str(bag), '/probe'],
            stdout=out, stderr=subprocess.STDOUT,
        )
    try:
        wait_for(lambda: live.publisher.get_subscription_count() == 2, log.read_text())
        start = live.sent
        wait_for(lambda: live.sent >= start + 30, '30 messages')
    finally:
        recorder.send_signal(signal.SIGINT)
        assert recorder.wait(timeout=30) == 0, log.read_text()
    stamps = [probe_stamp(message.raw) for message in read_bag(bag)]
    info = ros2('bag', 'info', str(bag)).stdout
    assert f'\nMessages:          {len(stamps)}\n' in info and len(stamps) >= 30
    assert (
        f'Topic information: Topic: /probe | Type: sensor_msgs/msg/JointState | Count: '
        f'{len(stamps)} | Serialization Format: cdr\n'
    ) in info
    assert info.startswith(f'\nFiles:             {bag.name}_0.mcap\nBag size:          ')
    (bag / 'metadata.yaml').unlink()
    assert ros2('bag', 'reindex', str(bag)).returncode == 0
    assert ros2('bag', 'info', str(bag)).stdout.split('Messages:')[1] == info.split('Messages:')[1]

    live.talking.clear()  # from now on /probe carries what the bag plays (and a late live one)
    time.sleep(0.5)
    live.heard.clear()
    # --delay: time for the talker to discover the player's publisher on a loaded machine
    play = ros2('bag', 'play', str(bag), '--rate', '4', '--delay', '5')
    assert play.returncode == 0, play.stderr

    def played():  # a live message sent after the recording has a later stamp
        return [stamp for stamp in live.heard if stamp <= stamps[-1]]

    wait_for(lambda: len(played()) >= len(stamps), f'{len(stamps)} played messages')
    assert played() == stamps
    live.talking.set()


def probe_stamp(data: bytes) -> int:
    """header.stamp.sec of a serialized JointState (CDR: 4 bytes of encapsulation, then int32)."""
    return int.from_bytes(data[4:8], 'little', signed=True)
