"""
``player``: republishes a bag's messages with their recorded timing.

The messages are republished as stored and never deserialised. They go out in log-time order,
message k at ``start + (log_time_k - log_time_0) / rate`` of wall time, on a ``TICK_PERIOD`` wall
timer (so within about one tick of that). The recorder's log time is the receive time on the system
clock, and /clock is republished like any topic: nodes with ``use_sim_time`` follow the bag's
simulation time, paced as it was recorded. Header stamps are left as recorded.

Publishers use the types stored in the bag and the QoS of ``recorder_node.topic_qos``; they are
created before the first message and ``start_delay`` s of wall time pass before it, for subscribers
to discover them. The bag is read through once before that (``bag_reader`` checks its CRCs and
chunks): a corrupt bag is refused before any message goes out.
"""

from __future__ import annotations

import time

from cyl_msgs_util.bag_reader import bag_info, BagError, message_class, read_bag
from cyl_msgs_util.node_support import (
    ConfigurationError,
    declare_settings,
    end,
    init,
    keep_discovery_on_this_host,
    resolved_topics,
    run_node,
    spin_until,
)
from cyl_msgs_util.parameters import package_schema
from cyl_msgs_util.recorder_node import topic_qos
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future


TICK_PERIOD = 0.001  # s of wall time between checks for due messages
PLAYER_PARAMETERS = package_schema('cyl_msgs_util', 'player')
START_DELAY = PLAYER_PARAMETERS['start_delay'].default  #: default wait for the first message [s]


class PlayerNode(Node):
    """
    Thin shell around ``bag_reader.read_bag``: one publisher per recorded topic.

    Each topic's raw bytes are republished. ``counts`` holds the messages published per topic;
    ``finished`` completes after the last one (unless ``loop``).
    """

    def __init__(self, **node_options):
        super().__init__('player', **node_options)
        self.settings = settings = declare_settings(self, PLAYER_PARAMETERS)
        if not settings.bag:
            raise ConfigurationError('parameter bag: no bag given')
        try:
            recorded = bag_info(settings.bag)['topics']
            for _ in read_bag(settings.bag):  # CRCs and chunks checked before the first message
                pass
        except OSError as error:  # no such bag
            message = f'parameter bag: cannot read {settings.bag}: {error}'
            raise ConfigurationError(message) from None
        except BagError as error:  # names the file and what is wrong with it
            raise ConfigurationError(f'parameter bag: {error}') from None
        requested = resolved_topics(self, settings.topics or ())
        selected = requested or list(recorded)
        missing = [topic for topic in selected if topic not in recorded]
        if missing:
            self.get_logger().warning(f'not in {settings.bag}: {", ".join(missing)}')
        self.topics = [topic for topic in selected if topic in recorded]
        self.publishers_by_topic = {}
        for topic in self.topics:
            type_name = recorded[topic]['type']
            try:
                msg_type = message_class(type_name)
            except (ImportError, AttributeError, ValueError) as error:
                raise ConfigurationError(
                    f'bag {settings.bag}: topic {topic}: message type {type_name!r} is not '
                    f'installed ({error})'
                ) from None
            self.publishers_by_topic[topic] = self.create_publisher(
                msg_type, topic, topic_qos(topic)
            )
        self.counts = dict.fromkeys(self.topics, 0)
        self.finished = Future()  #: completes after the last message (result: the exit status)
        if sum(recorded[topic]['message_count'] for topic in self.topics) == 0:
            self.get_logger().warning(f'nothing to replay in {settings.bag}')
            end(self.finished)
            return
        self.start(time.monotonic_ns() + round(settings.start_delay * 1e9))
        # Wall clock: the player publishes /clock itself, so a timer on simulation time would never
        # fire.
        self.timer = self.create_timer(
            TICK_PERIOD, self.publish_due, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self.get_logger().info(
            f'replaying {", ".join(self.topics)} from {settings.bag} at rate {settings.rate:g}'
        )

    def start(self, wall_start_ns: int) -> None:
        """
        Play the bag from its first message, which is due at ``wall_start_ns``.

        ``wall_start_ns`` is a time.monotonic_ns time.
        """
        self.messages = read_bag(self.settings.bag, self.topics)
        self.pending = next(self.messages)
        self.bag_start_ns = self.pending.log_time_ns
        self.wall_start_ns = wall_start_ns

    def publish_due(self) -> None:
        """
        Publish every message whose log-time offset, divided by ``rate``, has elapsed.

        The offset is compared with the time elapsed on the wall clock.
        """
        now_ns = time.monotonic_ns()
        bag_elapsed_ns = (now_ns - self.wall_start_ns) * self.settings.rate
        while (
            self.pending is not None
            and self.pending.log_time_ns - self.bag_start_ns <= bag_elapsed_ns
        ):
            # Publisher.publish takes bytes as a serialised message
            # (rcl_publish_serialized_message).
            self.publishers_by_topic[self.pending.topic].publish(self.pending.raw)
            self.counts[self.pending.topic] += 1
            self.pending = next(self.messages, None)
        if self.pending is not None:
            return
        if self.settings.loop:
            self.start(now_ns)
        else:
            self.timer.cancel()
            end(self.finished)
            self.get_logger().info(
                f'replayed {sum(self.counts.values())} messages from {self.settings.bag}'
            )


def replay(bag, rate: float = 1.0, topics=None, context: Context | None = None) -> dict[str, int]:
    """
    Play ``bag`` once at ``rate``; return the messages published per topic.

    ``topics``: None for all.

    ``context``: an initialised rclpy Context to publish in; None creates one (domain
    ``ROS_DOMAIN_ID``) for the replay and shuts it down after. Raises ConfigurationError for an
    unreadable bag.
    """
    owned = context is None
    if owned:
        keep_discovery_on_this_host()
        context = Context()
        init(None, context=context)
    overrides = [Parameter('bag', value=str(bag)), Parameter('rate', value=float(rate))]
    if topics:
        overrides.append(Parameter('topics', value=list(topics)))
    node = executor = None
    try:
        node = PlayerNode(context=context, parameter_overrides=overrides)
        executor = EventsExecutor(context=context)
        executor.add_node(node)
        spin_until(executor, node.finished, period=0.1)
        return dict(node.counts)
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        if owned:
            context.try_shutdown()


def main(args=None):
    raise SystemExit(run_node(PlayerNode, args))


if __name__ == '__main__':
    main()
