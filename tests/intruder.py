"""
A hostile publisher for the isolation tests: ``python intruder.py RATE``, in ROS_DOMAIN_ID.

Publishes, as fast as ``RATE`` per second each: /joint_commands that answer exactly the newest
state seen on /joint_states (of any run) with random torques, spoofed /joint_states at that stamp,
and a /desired window now and then, all as run ``intruder``. Prints the messages sent so far every
second, until SIGINT or SIGTERM.
"""

import random
import signal
import sys
import time

from cyl_msgs_util import qos
from cyl_msgs_util.conversions import desired_window_msg, joint_state_msg
from cyl_msgs_util.interface import header_of
import numpy as np
import rclpy
from rclpy.experimental.events_executor import EventsExecutor
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory


def main(rate: float) -> None:
    rclpy.init()
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    node = rclpy.create_node('intruder')
    newest = [0]

    def on_state(data: bytes) -> None:
        stamp, run_id = header_of(data)
        if run_id != 'intruder':
            newest[0] = max(newest[0], stamp)

    node.create_subscription(JointState, qos.JOINT_STATES, on_state, qos.CONTROL_QOS, raw=True)
    commands = node.create_publisher(JointState, qos.JOINT_COMMANDS, qos.CONTROL_QOS)
    states = node.create_publisher(JointState, qos.JOINT_STATES, qos.CONTROL_QOS)
    desired = node.create_publisher(JointTrajectory, qos.DESIRED, qos.DESIRED_QOS)
    zeros = np.zeros(3)
    executor = EventsExecutor()
    executor.add_node(node)
    rng, sent, start, reported = random.Random(1), 0, time.monotonic(), 0.0
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.001)
            stamp = newest[0]
            while sent < rate * (time.monotonic() - start):
                effort = [rng.uniform(-400, 400) for _ in range(3)]
                commands.publish(joint_state_msg(stamp, effort=effort, run_id='intruder'))
                states.publish(joint_state_msg(stamp, [5.0, 9.0, 9.0], zeros, run_id='intruder'))
                if sent % 100 == 0:
                    window = [(zeros, zeros, zeros)] * 50
                    desired.publish(desired_window_msg(stamp, 1_000_000, window, 'intruder'))
                sent += 1
            if time.monotonic() - reported >= 1.0:
                reported = time.monotonic()
                print(f'sent {sent}', flush=True)
    except Exception:  # noqa: BLE001 - shut down by a signal while publishing
        pass
    print(f'sent {sent}', flush=True)


if __name__ == '__main__':
    main(float(sys.argv[1]))
