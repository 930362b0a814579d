"""
``foxglove_bridge``: the graph's topics and parameters, live in Foxglove.

A foxglove-sdk WebSocket server (protocol ``foxglove.sdk.v1``; ``address`` 127.0.0.1 and ``port``
8765 by default) advertises each topic of the graph whose type is in rosbags' Jazzy type store as
a channel with its ``ros2msg`` schema (the full definition, as the recorder stores it) and the
``cdr`` encoding. A topic is subscribed only while a client subscribes to its channel, and its
messages go to the server as received, raw bytes never deserialised, with the simulation time
(the last /clock) as log time; the server also broadcasts that time (Time capability). With no
client nothing is subscribed, so the bridge costs the graph nothing; its subscriptions are best
effort, so publishers never wait for it, and the server keeps ``send_buffer`` messages per client,
dropping a slow client's oldest, so a slow client never stalls the graph.

The nodes' parameters are exposed as ``/<node>.<parameter>`` (Parameters capability): a client
reads them and sets them through the nodes' parameter services, so a gain is changed from Foxglove
as with ``ros2 param set`` (a refused value keeps the old one).
"""

from __future__ import annotations

import threading
import time

from cyl_msgs_util.bag_reader import jazzy_typestore, message_class
from cyl_msgs_util.node_support import (
    ConfigurationError,
    declare_settings,
    resolved_topics,
    run_node,
)
from cyl_msgs_util.parameters import package_schema
import foxglove
from foxglove.websocket import Capability, ServerListener
from rcl_interfaces.msg import ParameterType
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter as RosParameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


BRIDGE_PARAMETERS = package_schema('cyl_msgs_util', 'foxglove_bridge')
CLOCK, CLOCK_TYPE = '/clock', 'rosgraph_msgs/msg/Clock'
DISCOVERY_PERIOD = 0.5  #: wall time between looks at the graph's topics [s]
SUBSCRIBE_PERIOD = 0.1  #: wall time between matching subscriptions to the clients' [s]
TIME_PERIOD = 0.02  #: least wall time between two time broadcasts [s]
SERVICE_TIMEOUT = 2.0  #: wall time for a node's parameter service to answer [s]
#: Best effort: a publisher never waits for the bridge; volatile matches every publisher.
BRIDGE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
FLOAT_HINTS = {
    ParameterType.PARAMETER_DOUBLE: foxglove.ParameterType.Float64,
    ParameterType.PARAMETER_DOUBLE_ARRAY: foxglove.ParameterType.Float64Array,
    ParameterType.PARAMETER_BYTE_ARRAY: foxglove.ParameterType.ByteArray,
}


def clock_ns(data: bytes) -> int:
    """Return the time of a serialized rosgraph_msgs/Clock [ns] (CDR: 4 header bytes, sec, ns)."""
    return int.from_bytes(data[4:8], 'little', signed=True) * 10**9 + int.from_bytes(
        data[8:12], 'little'
    )


def ros_value(value, type_id: int):
    """Return a client's parameter value as the Python value of the ROS type ``type_id``."""
    if type_id == ParameterType.PARAMETER_DOUBLE and isinstance(value, int):
        return float(value)
    if type_id == ParameterType.PARAMETER_DOUBLE_ARRAY:
        return [float(item) for item in value]
    return value


class NodeParameters:
    """
    The graph nodes' parameters, read and set through their parameter services.

    Calls come from the server's thread: they run on a node and executor of their own (a private
    context), one call at a time.
    """

    def __init__(self):
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('_foxglove_bridge_parameters', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.clients: dict[str, AsyncParameterClient] = {}
        self.lock = threading.Lock()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()

    def _call(self, node_name: str, method: str, *arguments):
        client = self.clients.get(node_name)
        if client is None:
            client = self.clients[node_name] = AsyncParameterClient(self.node, node_name)
        if not client.wait_for_services(timeout_sec=SERVICE_TIMEOUT):
            return None
        future = getattr(client, method)(*arguments)
        self.executor.spin_until_future_complete(future, timeout_sec=SERVICE_TIMEOUT)
        return future.result()

    def _nodes(self) -> list:
        self.executor.spin_once(timeout_sec=0)
        return sorted(
            f'{space.rstrip("/")}/{name}'
            for name, space in self.node.get_node_names_and_namespaces()
            if not name.startswith('_')
        )

    def _values(self, node_name: str, names=None) -> dict:
        """Return {parameter: ParameterValue} of a node (every one when ``names`` is None)."""
        if names is None:
            listed = self._call(node_name, 'list_parameters')
            names = [] if listed is None else sorted(listed.result.names)
        values = {}
        for name in names:  # one by one: rclpy answers a request naming an unset one with none
            response = self._call(node_name, 'get_parameters', [name])
            if response is not None and response.values:
                values[name] = response.values[0]
        return values

    def get(self, full_names) -> list:
        """Return foxglove Parameters ``/node.parameter`` (all when ``full_names`` is empty)."""
        with self.lock:
            nodes = self._nodes()  # another node's name is answered at once, with nothing
            wanted: dict[str, list | None] = {} if full_names else dict.fromkeys(nodes)
            for full_name in full_names:
                node_name, _, name = full_name.partition('.')
                if node_name in nodes:
                    wanted.setdefault(node_name, []).append(name)
            return [
                foxglove.Parameter(
                    f'{node_name}.{name}',
                    value=parameter_value_to_python(value),
                    type=FLOAT_HINTS.get(value.type),
                )
                for node_name, names in wanted.items()
                for name, value in self._values(node_name, names).items()
            ]

    def assign(self, parameters) -> list:
        """Set foxglove Parameters on their nodes; return their values after it."""
        with self.lock:
            for parameter in parameters:
                node_name, _, name = parameter.name.partition('.')
                current = self._values(node_name, [name]).get(name)
                if current is None or parameter.value is None:
                    continue
                value = ros_value(parameter.get_value(), current.type)
                self._call(
                    node_name,
                    'set_parameters',
                    [RosParameter(name, value=value).to_parameter_msg()],
                )
        return self.get([parameter.name for parameter in parameters])


class Listener(ServerListener):
    """Answers the clients' parameter requests."""

    def __init__(self, parameters: NodeParameters):
        self.parameters = parameters

    def on_get_parameters(self, client, param_names, request_id=None):
        return self.parameters.get(param_names)

    def on_set_parameters(self, client, parameters, request_id=None):
        return self.parameters.assign(parameters)


class FoxgloveBridgeNode(Node):
    """Serves the graph's topics (raw CDR) and parameters to Foxglove clients (see the module)."""

    def __init__(self, **node_options):
        super().__init__('foxglove_bridge', **node_options)
        self.settings = settings = declare_settings(self, BRIDGE_PARAMETERS)
        self.requested = resolved_topics(self, settings.topics or ())
        self.channels: dict[str, foxglove.Channel] = {}
        self.bridged: dict[str, object] = {}  # topic -> subscription, while a client listens
        self.sim_time_ns: int | None = None
        self.time_sent = 0.0
        self.parameters = NodeParameters()
        self.foxglove_context = foxglove.Context()
        try:
            self.server = foxglove.start_server(
                name='cyl workbench',
                host=settings.address,
                port=settings.port,
                capabilities=[Capability.Time, Capability.Parameters],
                server_listener=Listener(self.parameters),
                supported_encodings=['cdr'],
                context=self.foxglove_context,
                message_backlog_size=settings.send_buffer,
            )
        except RuntimeError as error:
            self.parameters.close()
            raise ConfigurationError(
                f'parameter port: cannot serve on {settings.address}:{settings.port}: {error}'
            ) from None
        self.port = self.server.port
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(DISCOVERY_PERIOD, self.advertise, clock=steady)
        self.create_timer(SUBSCRIBE_PERIOD, self.follow_clients, clock=steady)
        self.advertise()
        self.get_logger().info(
            f'serving ws://{settings.address}:{self.port} (Foxglove: Open connection, Foxglove '
            'WebSocket)'
        )

    def advertise(self) -> None:
        """Advertise a channel for each new topic of the graph (or of ``topics``) of known type."""
        known = jazzy_typestore()
        for topic, types in self.get_topic_names_and_types():
            wanted = topic in self.requested if self.requested else not topic.startswith('/_')
            if topic in self.channels or not wanted or len(types) != 1:
                continue
            if types[0] not in known.fielddefs:
                continue
            definition = known.generate_msgdef(types[0], ros_version=2)[0]
            self.channels[topic] = foxglove.Channel(
                topic,
                message_encoding='cdr',
                schema=foxglove.Schema(
                    name=types[0], encoding='ros2msg', data=definition.encode('utf-8')
                ),
                context=self.foxglove_context,
            )

    def follow_clients(self) -> None:
        """Subscribe the topics clients listen to (and /clock then), unsubscribe the others."""
        listened = {topic for topic, channel in self.channels.items() if channel.has_sinks()}
        if listened:
            listened.add(CLOCK)
        for topic in set(self.bridged) - listened:
            self.destroy_subscription(self.bridged.pop(topic))
        for topic in listened - set(self.bridged):
            channel = self.channels.get(topic)
            type_name = CLOCK_TYPE if channel is None else channel.schema_name()
            self.bridged[topic] = self.create_subscription(
                message_class(type_name),
                topic,
                lambda data, topic=topic: self.forward(topic, data),
                BRIDGE_QOS,
                raw=True,
            )

    def forward(self, topic: str, data: bytes) -> None:
        """Hand a topic's message to the server, stamped with the simulation time."""
        if topic == CLOCK:
            self.sim_time_ns = clock_ns(data)
            now = time.monotonic()
            if now - self.time_sent >= TIME_PERIOD:
                self.time_sent = now
                self.server.broadcast_time(self.sim_time_ns)
        channel = self.channels.get(topic)
        if channel is not None:
            channel.log(data, log_time=self.sim_time_ns if self.sim_time_ns else time.time_ns())

    def destroy_node(self):
        self.server.stop()
        self.parameters.close()
        return super().destroy_node()


def main(args=None):
    """Run the ``foxglove_bridge`` executable until SIGINT; exit 2 when it cannot listen."""
    raise SystemExit(run_node(FoxgloveBridgeNode, args))


if __name__ == '__main__':
    main()
