"""
``recorder``: records topics into a rosbag2 MCAP bag (``bag_writer``).

Topics are recorded as received and never deserialised.

What lands in the bag:
- the message bytes exactly as they arrived: a ``raw=True`` subscription takes the CDR payload off
  the wire (encapsulation header included, no padding junk: unlike
  ``rclpy.serialization.serialize_message``, whose buffer is the rmw size estimate with
  uninitialised alignment and trailing bytes), so rosbags' ``deserialize_cdr``, which refuses
  trailing bytes, reads them;
- log time = receive time on the system clock [ns since the epoch], never simulation time. A
  lockstep run publishes many messages per /clock tick faster than real time, so sim-time log times
  would tie; header stamps are not readable without deserialising. /clock is recorded like any
  topic, so a replay that follows log time (``player_node``, ``ros2 bag play``) republishes the
  run's simulation time with its original wall timing.

Of the workbench topics whose messages have a header (states, commands, desired) only those of the
recorder's run (``run_id``, their header.frame_id) are recorded; another run's are counted in
``foreign`` and left out, so a bag never mixes two runs. The workbench topics have fixed types and
the QoS of ``cyl_msgs_util.qos``; any other topic is
subscribed once a publisher has appeared on it (graph polled every ``DISCOVERY_PERIOD`` s), with
rosbag2's QoS rule.

What a SIGKILL can lose is bounded: the open MCAP chunk goes to the file once its first message is
``flush_period`` s old (checked at every write and, when idle, by a timer). Messages the recorder
does not write are counted as dropped, per topic: those DDS reports lost (the ``message_lost``
event, as rosbag2 counts them) and those received after a write error. Counts and drops go to
/diagnostics once a second and into the final log line.
"""

from __future__ import annotations

import functools
import signal
import time

from cyl_msgs_util import qos
from cyl_msgs_util.bag_reader import message_class
from cyl_msgs_util.bag_writer import (
    BagWriter,
    DEFAULT_CHUNK_SIZE,
    DEFAULT_FLUSH_PERIOD,
    OfferedQos,
)
from cyl_msgs_util.interface import header_of
from cyl_msgs_util.node_support import (
    ConfigurationError,
    declare_run_id,
    declare_settings,
    Diagnostics,
    end,
    resolved_topics,
    run_node,
)
from cyl_msgs_util.parameters import package_schema
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future


#: Message type and publisher QoS of the workbench's own topics.
WORKBENCH_TOPICS = {
    qos.JOINT_STATES: ('sensor_msgs/msg/JointState', qos.CONTROL_QOS),
    qos.DESIRED: ('trajectory_msgs/msg/JointTrajectory', qos.DESIRED_QOS),
    qos.JOINT_COMMANDS: ('sensor_msgs/msg/JointState', qos.CONTROL_QOS),
    qos.CLOCK: ('rosgraph_msgs/msg/Clock', qos.CLOCK_QOS),
}
DEFAULT_TOPICS = list(WORKBENCH_TOPICS)
#: the workbench topics whose messages carry their run's id as header.frame_id
RUN_TOPICS = frozenset({qos.JOINT_STATES, qos.DESIRED, qos.JOINT_COMMANDS})
#: QoS for any other topic; reliability and durability are then adapted to the publishers
#: (``adapted_qos``).
OTHER_TOPIC_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
#: Subscription history [messages per topic]. Depth is not part of QoS matching, so it is the
#: recorder's own: with KEEP_LAST the reader drops the oldest untaken sample when its history is
#: full, even when reliable (a 100-deep history kept 100 to 320 of a 3000-message burst published
#: in process). Fast DDS allocates history samples as they fill: 10 000 cost a few MB here.
RECEIVE_DEPTH = 10_000
DISCOVERY_PERIOD = 0.1  # s of wall time between graph polls for topics outside the workbench
STATUS_PERIOD = 1.0  # s of wall time between /diagnostics reports
RECORDER_PARAMETERS = package_schema('cyl_msgs_util', 'recorder')
EXIT_WRITE_ERROR = 1


def topic_qos(topic: str) -> QoSProfile:
    """
    Return the QoS publishers of ``topic`` offer in the workbench.

    Other topics get ``OTHER_TOPIC_QOS``.
    """
    return WORKBENCH_TOPICS.get(topic, (None, OTHER_TOPIC_QOS))[1]


def receiving_qos(profile: QoSProfile) -> QoSProfile:
    """``profile``'s reliability and durability with a ``RECEIVE_DEPTH``-deep history."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=RECEIVE_DEPTH,
        reliability=profile.reliability,
        durability=profile.durability,
    )


def adapted_qos(publishers) -> QoSProfile:
    """
    ``OTHER_TOPIC_QOS`` made compatible with every publisher (``TopicEndpointInfo`` list).

    rosbag2's rule (rosbag2_transport qos.cpp, ``adapt_request_to_offers``): reliable only if every
    publisher offers reliable, transient local only if every publisher offers it (then their stored
    messages arrive too).
    """
    offered = [publisher.qos_profile for publisher in publishers]
    reliable = all(profile.reliability == ReliabilityPolicy.RELIABLE for profile in offered)
    transient_local = all(
        profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for profile in offered
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=OTHER_TOPIC_QOS.depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL
        if transient_local
        else DurabilityPolicy.VOLATILE,
    )


class RecorderNode(Node):
    """
    Thin shell around ``bag_writer.BagWriter``: one raw subscription per topic, one bag per node.

    ``counts`` holds the messages written per topic, ``dropped`` those not written (module
    docstring), ``foreign`` those of another run left out. ``destroy_node`` (or ``close``)
    finalises the bag. A write error (disk full) is logged and ends the node: ``finished``
    completes with ``EXIT_WRITE_ERROR``.

    The workbench topics are subscribed with /joint_states last; with ``match_timeout`` it waits
    for a publisher of each other run topic recorded to match first (up to that long, then warns),
    so a plant that waits for the recorder among its /joint_states subscribers
    (``wait_for_subscribers``) starts once the recorder can take every command and desired window.
    """

    def __init__(self, **node_options):
        super().__init__('recorder', **node_options)
        settings = declare_settings(
            self,
            RECORDER_PARAMETERS,
            topics=DEFAULT_TOPICS,
            output=time.strftime('bags/run_%Y%m%d_%H%M%S'),
            chunk_size=DEFAULT_CHUNK_SIZE,
            flush_period=DEFAULT_FLUSH_PERIOD,
        )
        self.output = settings.output
        self.run_id = declare_run_id(self)
        try:
            custom_data = dict(pair.split('=', 1) for pair in settings.custom_data if pair)
        except ValueError:
            raise ConfigurationError(
                'parameter custom_data: entries must be KEY=VALUE, got '
                f'{list(settings.custom_data)!r}'
            ) from None
        topics = resolved_topics(self, settings.topics)
        if not topics:
            raise ConfigurationError('parameter topics: no topic to record')
        try:
            self.writer = BagWriter(
                self.output,
                compression=settings.compression,
                chunk_size=settings.chunk_size,
                custom_data=custom_data,
                flush_period=settings.flush_period,
            )
        except OSError as error:
            raise ConfigurationError(
                f'parameter output: cannot record to {error.filename or self.output}: '
                f'{error.strerror or error}'
            ) from None
        self.counts: dict[str, int] = {}
        self.dropped: dict[str, int] = {}
        self.foreign: dict[str, int] = {}
        self.closed = False
        self.failure: str | None = None  #: why recording stopped with an error
        self.finished = Future()  #: completes when recording ends (result: the exit status)
        self.undiscovered = [topic for topic in topics if topic not in WORKBENCH_TOPICS]
        steady = Clock(clock_type=ClockType.STEADY_TIME)  # wall time, whatever use_sim_time says
        self.create_timer(settings.flush_period / 2, self.flush_due, clock=steady)
        self.diagnostics = Diagnostics(self, self.run_id)
        self.create_timer(STATUS_PERIOD, self.report_status, clock=steady)
        self.subscriptions_by_topic = {}
        for topic in topics:
            if topic in WORKBENCH_TOPICS and topic != qos.JOINT_STATES:
                self.subscribe_workbench(topic)
        if qos.JOINT_STATES in topics:
            self.match_timeout = settings.match_timeout
            self.match_deadline = time.monotonic() + settings.match_timeout
            self.match_timer = self.create_timer(
                DISCOVERY_PERIOD, self.subscribe_states_once_matched, clock=steady
            )
            self.subscribe_states_once_matched()
        if self.undiscovered:
            # Wall clock: with use_sim_time, a node timer would not fire before /clock arrives.
            self.discovery_timer = self.create_timer(
                DISCOVERY_PERIOD, self.discover_topics, clock=steady
            )
            self.discover_topics()
        self.get_logger().info(
            f'recording {", ".join(topics)} to {self.output} ({settings.compression})'
        )

    def subscribe_workbench(self, topic: str) -> None:
        """Subscribe to the workbench topic ``topic`` with its QoS."""
        type_name, profile = WORKBENCH_TOPICS[topic]
        self.subscribe(topic, type_name, profile, OfferedQos.from_rclpy(profile))

    def subscribe_states_once_matched(self) -> None:
        """Subscribe to /joint_states once the other run topics have a matched publisher."""
        unmatched = [
            topic
            for topic, subscription in self.subscriptions_by_topic.items()
            if topic in RUN_TOPICS and subscription.get_publisher_count() == 0
        ]
        if unmatched and time.monotonic() < self.match_deadline:
            return
        if unmatched and self.match_timeout > 0:
            self.get_logger().warn(
                f'no publisher of {", ".join(unmatched)} matched within match_timeout: '
                f'recording {qos.JOINT_STATES} anyway'
            )
        self.match_timer.cancel()
        self.subscribe_workbench(qos.JOINT_STATES)

    def subscribe(
        self, topic: str, type_name: str, profile: QoSProfile, offered: OfferedQos
    ) -> None:
        """Add ``topic`` to the bag and subscribe to its serialised messages."""
        msg_type = message_class(type_name)  # first: a type not installed here adds no channel
        self.writer.add_topic(topic, type_name, offered)
        self.counts[topic] = self.dropped[topic] = 0
        self.subscriptions_by_topic[topic] = self.create_subscription(
            msg_type,
            topic,
            functools.partial(self.on_message, topic),
            receiving_qos(profile),
            raw=True,
            event_callbacks=SubscriptionEventCallbacks(
                message_lost=functools.partial(self.on_lost, topic)
            ),
        )

    def discover_topics(self) -> None:
        """Subscribe to requested non-workbench topics that have a publisher of one type."""
        advertised = dict(self.get_topic_names_and_types())
        for topic in [topic for topic in self.undiscovered if topic in advertised]:
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # only subscribers so far: no offered QoS to adapt to
            if len(advertised[topic]) != 1:
                self.get_logger().warning(
                    f'not recording {topic}: several types {advertised[topic]}', once=True
                )
                continue
            self.undiscovered.remove(topic)
            try:
                self.subscribe(
                    topic,
                    advertised[topic][0],
                    adapted_qos(publishers),
                    OfferedQos.from_rclpy(publishers[0].qos_profile),
                )
            except (
                ImportError,
                AttributeError,
                LookupError,
            ) as error:  # message type not installed here
                self.get_logger().error(f'not recording {topic}: {error}')
        if not self.undiscovered:
            self.discovery_timer.cancel()

    def on_lost(self, topic: str, status) -> None:
        """Count the messages of ``topic`` DDS reports lost (QoSMessageLostInfo)."""
        self.dropped[topic] += status.total_count_change

    def on_message(self, topic: str, serialized: bytes) -> None:
        if self.finished.done():
            self.dropped[topic] += 1  # after a write error, or once stopping
            return
        if topic in RUN_TOPICS and not self.of_this_run(serialized):
            self.foreign[topic] = self.foreign.get(topic, 0) + 1
            return
        try:
            # time.time_ns() reads CLOCK_REALTIME, rcl's RCL_SYSTEM_TIME: what rosbag2 logs without
            # --use-sim-time. (Jazzy rclpy's EventsExecutor fails with SystemError on callbacks
            # taking MessageInfo, so the rmw reception timestamp is not available here.)
            self.writer.write(topic, serialized, time.time_ns())
        except OSError as error:
            self.dropped[topic] += 1
            self.fail(f'cannot write bag {self.output}: {error}; recording stopped')
            return
        self.counts[topic] += 1

    def flush_due(self) -> None:
        """Write the open chunk to the file once it is flush_period old (timer: when idle)."""
        if self.finished.done():
            return
        try:
            self.writer.flush_due()
        except OSError as error:
            self.fail(f'cannot write bag {self.output}: {error}; recording stopped')

    def of_this_run(self, serialized: bytes) -> bool:
        """Return whether a serialized workbench message carries this recorder's run id."""
        try:
            return header_of(serialized)[1] == self.run_id
        except ValueError:
            return False

    def summary(self) -> str:
        """Return what was recorded, dropped and left out (another run's), in one line."""
        return (
            f'recorded {sum(self.counts.values())} messages to {self.output}: '
            + ', '.join(f'{topic} {count}' for topic, count in self.counts.items())
            + f'; dropped {sum(self.dropped.values())}'
            + ''.join(f', {topic} {count}' for topic, count in self.dropped.items() if count)
            + ''.join(
                f'; left out {count} {topic} messages of another run'
                for topic, count in self.foreign.items()
            )
        )

    def report_status(self) -> None:
        """Publish the recorder's counts and drops on /diagnostics."""
        dropped = sum(self.dropped.values())
        level, message = (
            (Diagnostics.ERROR, 'recording stopped')
            if self.finished.done()
            else (Diagnostics.WARN, f'{dropped} messages dropped')
            if dropped
            else (Diagnostics.OK, 'recording')
        )
        self.diagnostics.report(
            level,
            message,
            output=self.output,
            **{f'recorded {topic}': count for topic, count in self.counts.items()},
            **{f'dropped {topic}': count for topic, count in self.dropped.items()},
        )

    def fail(self, reason: str) -> None:
        """
        Log ``reason`` as an error, stop recording and end the node.

        The node ends with a non-zero exit status; ``failure`` keeps the first reason.
        """
        self.failure = self.failure or reason
        self.get_logger().error(reason)
        end(self.finished, EXIT_WRITE_ERROR)

    def close(self) -> None:
        """
        Finalise the bag (MCAP summary and footer, then metadata.yaml) and stop recording.

        Idempotent: closing a closed recorder does nothing.
        """
        if self.closed:
            return
        self.closed = True
        try:
            self.writer.close()
        except OSError as error:
            self.fail(f'cannot finalise bag {self.output}: {error}')
        end(self.finished)
        dropped = any(self.dropped.values())
        (self.get_logger().warning if dropped else self.get_logger().info)(self.summary())

    def destroy_node(self):
        self.close()
        return super().destroy_node()


def main(args=None):
    """
    Run the ``recorder`` executable: record until SIGINT or SIGTERM, finalise the bag, exit 0.

    Exit status 2 for a configuration error (unwritable ``output``), 1 after a write error.
    """

    def recorder(**node_options):
        node = RecorderNode(**node_options)

        def stop(signum, frame):
            # Only end the run: run_node's spin loop returns within 0.1 s and destroys the node,
            # which closes the bag.
            end(node.finished)

        # Replaces the handlers rclpy.init installed: they shut the context down and, for SIGINT,
        # go on to Python's KeyboardInterrupt, which can strike in the middle of a bag write.
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, stop)
        return node

    raise SystemExit(run_node(recorder, args))


if __name__ == '__main__':
    main()
