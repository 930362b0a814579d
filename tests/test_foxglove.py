"""
The Foxglove bridge with a real WebSocket client speaking the Foxglove protocol (foxglove.sdk.v1).

A ``foxglove_bridge`` process serves a composed lockstep run; a client subscribes to /joint_states
and decodes what it receives with mcap_ros2's decoder from the advertised ``ros2msg`` schema,
while a second client subscribes and never reads. The bridge holds no subscription before a client
asks, the run gives the offline engine's numbers, the decoded states are the run's, and a
``controller_host`` process's parameters are read and set through the bridge.
"""

import asyncio
import json
import re
import struct
import threading
import time

from conftest import NodeProcess, short
from cyl_control.controllers import make_controller
from cyl_control.engine import run_offline
from cyl_control.graph import Graph
from cyl_msgs_util import qos
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
import websockets

MESSAGE_DATA, TIME = 0x01, 0x02  #: opcodes of the server's binary messages


def wait_for(condition, what: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f'timed out waiting for {what}'
        time.sleep(0.05)


class Client:
    """A Foxglove WebSocket client: the advertised channels, JSON replies and binary messages."""

    def __init__(self, connection):
        self.connection, self.channels, self.replies = connection, {}, []

    async def receive(self, timeout: float = 30.0):
        """Return the next binary message (opcode, bytes), keeping text ones on the way."""
        while True:
            message = await asyncio.wait_for(self.connection.recv(), timeout)
            if isinstance(message, bytes):
                return message[0], message[1:]
            reply = json.loads(message)
            if reply['op'] == 'advertise':
                self.channels.update({c['topic']: c for c in reply['channels']})
            self.replies.append(reply)

    async def until(self, condition, timeout: float = 60.0):
        """Receive until ``condition()``; return the binary messages received meanwhile."""
        received, deadline = [], time.monotonic() + timeout
        while not condition():
            assert time.monotonic() < deadline, self.replies[-3:]
            try:
                received.append(await self.receive(timeout=1.0))
            except TimeoutError:
                pass
        return received

    async def send(self, **message):
        await self.connection.send(json.dumps(message))

    def reply(self, reply_id: str):
        return next((r for r in self.replies if r.get('id') == reply_id), None)


def bridge_port(bridge: NodeProcess) -> int:
    wait_for(lambda: 'serving ws://' in bridge.log.read_text(), bridge.output())
    return int(re.search(r'serving ws://127\.0\.0\.1:(\d+)', bridge.log.read_text()).group(1))


def test_a_client_receives_decodable_states_and_sets_a_gain_while_a_stalled_one_holds_nothing(
    paper, ros_domain, tmp_path
):
    scenario = short(paper, 1.0)
    bridge = NodeProcess(tmp_path, 'cyl_msgs_util', 'foxglove_bridge', '--ros-args', '-p',
                         'port:=0')
    host = NodeProcess(tmp_path, 'cyl_control', 'controller_host')
    try:
        port = bridge_port(bridge)
        with Graph(scenario, 'robust', domain_id=ros_domain) as graph:
            record, decoded, times = asyncio.run(
                serve_run(graph, f'ws://127.0.0.1:{port}', bridge))
    finally:
        host.stop()
        bridge.stop()
    offline = run_offline(scenario, make_controller('robust', scenario))
    assert record.metrics() == offline.metrics()  # a stalled client stalled nothing
    assert len(decoded) >= 100, bridge.output()
    for stamp, position in decoded:
        tick = stamp // scenario.period_ns
        assert stamp == tick * scenario.period_ns
        assert np.array_equal(position, record.q[tick])
    assert times and max(times) <= scenario.num_ticks * scenario.period_ns


async def serve_run(graph, url: str, bridge: NodeProcess):
    """Watch ``graph`` run through the bridge at ``url``; return its record, states, times."""
    with pytest.raises(websockets.InvalidStatus):  # the protocol before foxglove.sdk.v1
        await websockets.connect(url, subprotocols=['foxglove.websocket.v1'])
    async with websockets.connect(url, subprotocols=['foxglove.sdk.v1']) as reader, \
            websockets.connect(url, subprotocols=['foxglove.sdk.v1']) as stalled:
        client, idle = Client(reader), Client(stalled)
        await client.until(lambda: qos.JOINT_STATES in client.channels)
        info = client.replies[0]
        assert info['op'] == 'serverInfo' and info['supportedEncodings'] == ['cdr']
        assert {'time', 'parameters'} <= set(info['capabilities'])
        channel = client.channels[qos.JOINT_STATES]
        assert (channel['encoding'], channel['schemaEncoding']) == ('cdr', 'ros2msg')
        assert 'foxglove_bridge' not in subscribers(graph)  # no client yet: no subscription
        await idle.until(lambda: qos.JOINT_STATES in idle.channels)
        await idle.send(op='subscribe', subscriptions=[{'id': 7, 'channelId': channel['id']}])
        await client.send(op='subscribe', subscriptions=[{'id': 1, 'channelId': channel['id']}])
        deadline = time.monotonic() + 60
        while 'foxglove_bridge' not in subscribers(graph):
            assert time.monotonic() < deadline, bridge.output()
            graph.executor.spin_once(timeout_sec=0.05)
        await set_a_gain(client)

        done = {}
        runner = threading.Thread(target=lambda: done.update(record=graph.run(timeout=120)))
        runner.start()
        received = await client.until(lambda: not runner.is_alive())
        runner.join()
        end = time.monotonic() + 1.0
        received += await client.until(lambda: time.monotonic() > end)  # what is on its way
    decoder = DecoderFactory().decoder_for('cdr', Schema(
        id=1, name=channel['schemaName'], encoding='ros2msg', data=channel['schema'].encode()))
    states, times = [], []
    for opcode, payload in received:
        if opcode == MESSAGE_DATA and struct.unpack_from('<I', payload)[0] == 1:
            msg = decoder(payload[12:])
            states.append((msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec,
                           np.array(msg.position)))
        elif opcode == TIME:
            times.append(struct.unpack_from('<Q', payload)[0])
    return done['record'], states, times


def subscribers(graph) -> set:
    """Return the names of the nodes subscribed to the graph's /joint_states."""
    return {i.node_name for i in graph.plant.get_subscriptions_info_by_topic(qos.JOINT_STATES)}


async def set_a_gain(client: Client) -> None:
    """Read the host's controller, set pid.kp through the bridge, and be refused a negative one."""
    names = ['/controller_host.controller', '/controller_host.pid.kp']
    await client.send(op='getParameters', parameterNames=names, id='get')
    await client.until(lambda: client.reply('get'))
    assert {p['name']: p['value'] for p in client.reply('get')['parameters']} == {
        names[0]: 'robust', names[1]: 20.0
    }
    for reply_id, value, expected in (('set', 40.0, 40.0), ('refused', -1.0, 40.0)):
        await client.send(op='setParameters', id=reply_id,
                          parameters=[{'name': names[1], 'value': value}])
        await client.until(lambda: client.reply(reply_id))
        assert client.reply(reply_id)['parameters'] == [
            {'name': names[1], 'value': expected, 'type': 'float64'}
        ]
