"""``trajectory``: publishes the desired q_d, dq_d, ddq_d on /desired as trajectory_msgs/JointTrajectory.

The desired does not depend on the state, so the node publishes it ahead in windows of ``window`` points, one
per control tick; a window starts when /clock reaches the middle of the previous one, so a controller never waits.
"""
from __future__ import annotations

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory

from cyl_sim.integrator import seconds
from cyl_msgs_util import qos
from cyl_msgs_util.conversions import desired_window_msg, stamp_to_ns
from cyl_msgs_util.node_support import declare, declare_scenario, on_sim_time, run_node


class TrajectoryNode(Node):
    """Thin shell around the scenario's trajectory generator."""

    def __init__(self, **node_options):
        super().__init__('trajectory', **on_sim_time(node_options))
        self.scenario = declare_scenario(self)
        self.window = declare(self, 'window', 200, 'points per /desired message (one per control tick)',
                              minimum=1, maximum=100_000, integer=True, read_only=True)
        self.publisher = self.create_publisher(JointTrajectory, qos.DESIRED, qos.DESIRED_QOS)
        self.create_subscription(Clock, qos.CLOCK, self.on_clock, qos.CLOCK_QOS)
        self.next_tick = 0
        self.done = False
        self.publish_window()

    def publish_window(self) -> None:
        """Publish the points of ticks next_tick .. next_tick + window - 1 (not past the run's last tick)."""
        period_ns, last = self.scenario.period_ns, self.scenario.num_ticks
        ticks = range(self.next_tick, min(self.next_tick + self.window, last + 1))
        sample = self.scenario.trajectory.sample
        self.publisher.publish(desired_window_msg(self.next_tick * period_ns, period_ns,
                                                  [sample(seconds(k * period_ns)) for k in ticks]))
        self.next_tick = ticks.stop

    def on_clock(self, msg: Clock) -> None:
        tick = stamp_to_ns(msg.clock) // self.scenario.period_ns
        while self.next_tick <= self.scenario.num_ticks and tick >= self.next_tick - self.window // 2:
            self.publish_window()
        if tick >= self.scenario.num_ticks:
            self.done = True


def main(args=None):
    raise SystemExit(run_node(TrajectoryNode, args))
