"""
The far end of ``make bench``'s cross-process ping-pong: echo every JointState on /bench/ping.

``pong.py DOMAIN KIND``: KIND ``typed`` republishes the message it takes, ``raw`` the serialized
bytes (a raw subscription). Runs until SIGINT or SIGTERM.
"""

import signal
import sys

from cyl_msgs_util import qos
import rclpy
from rclpy.context import Context
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState


def main() -> None:
    """Echo /bench/ping onto /bench/pong in domain ``argv[1]`` until stopped."""
    domain, kind = int(sys.argv[1]), sys.argv[2]
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = Node('pong', context=context)
    echo = node.create_publisher(JointState, '/bench/pong', qos.CONTROL_QOS)
    node.create_subscription(
        JointState, '/bench/ping', echo.publish, qos.CONTROL_QOS, raw=kind == 'raw'
    )
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    signal.signal(signal.SIGTERM, lambda *_: context.try_shutdown())
    try:
        while context.ok():  # spin_once: EventsExecutor.spin() took no message here
            executor.spin_once(timeout_sec=0.5)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        context.try_shutdown()


if __name__ == '__main__':
    main()
