"""
``trajectory``: publishes the desired q_d, dq_d, ddq_d on /desired.

The messages are trajectory_msgs/JointTrajectory, stamped with the run's ``run_id`` as
header.frame_id and written as bytes (``cyl_msgs_util.wire``).

The desired does not depend on the state, so the node publishes it ahead in windows of ``window``
points, one per control tick. It follows its run's simulation time through the stamps of the run's
/joint_states (read from the header, never deserialised; states of another run are ignored, so a
second run's clock cannot move it), and publishes the next window once simulation time has passed
the middle of the last one, so a controller never waits for it (at 1 kHz, half a 1000-point
window is 0.5 s of simulation time).
"""

from __future__ import annotations

from cyl_msgs_util import qos
from cyl_msgs_util.interface import header_of, JOINT_NAMES
from cyl_msgs_util.node_support import (
    declare_run_id,
    declare_settings,
    end,
    run_node,
    subscribe_serialized,
)
from cyl_msgs_util.parameters import package_schema
from cyl_msgs_util.wire import DesiredWindowCodec
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from .integrator import seconds
from .scenario_parameters import declare_scenario


TRAJECTORY_PARAMETERS = package_schema('cyl_sim', 'trajectory')


class TrajectoryNode(Node):
    """Thin shell around the scenario's trajectory generator."""

    def __init__(self, **node_options):
        super().__init__('trajectory', **node_options)
        self.scenario = declare_scenario(self)
        self.settings = declare_settings(self, TRAJECTORY_PARAMETERS)
        self.run_id = declare_run_id(self)
        self.codec = DesiredWindowCodec(self.run_id, JOINT_NAMES)
        self.publisher = self.create_publisher(JointTrajectory, qos.DESIRED, qos.DESIRED_QOS)
        self.next_tick = 0
        self.finished = Future()  #: completes once the run's last point is published and due
        self.publish_window()
        subscribe_serialized(self, JointState, qos.JOINT_STATES, self.on_serialized_state)

    def publish_window(self) -> None:
        """
        Publish the points of ticks next_tick .. next_tick + window - 1.

        Points past the run's last tick are not published.
        """
        period_ns, last = self.scenario.period_ns, self.scenario.num_ticks
        ticks = range(self.next_tick, min(self.next_tick + self.settings.window, last + 1))
        sample = self.scenario.trajectory.sample
        self.publisher.publish(
            self.codec.encode(
                self.next_tick * period_ns,
                period_ns,
                [sample(seconds(k * period_ns)) for k in ticks],
            )
        )
        self.next_tick = ticks.stop

    def on_serialized_state(self, data: bytes) -> None:
        """Follow a serialized /joint_states message of this run: publish what is due."""
        try:
            stamp, run_id = header_of(data)
        except ValueError:
            return
        if run_id == self.run_id:
            self.publish_due(stamp // self.scenario.period_ns)

    def publish_due(self, tick: int) -> None:
        """
        Publish windows until the published points run half a window past ``tick``.

        The run has reached ``tick`` (its state there was published).
        """
        half = self.settings.window // 2
        while self.next_tick <= self.scenario.num_ticks and tick >= self.next_tick - half:
            self.publish_window()
        if tick >= self.scenario.num_ticks:
            end(self.finished)


def main(args=None):
    raise SystemExit(run_node(TrajectoryNode, args))
