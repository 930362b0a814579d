"""``plant``: integrates the uncertain manipulator (Eq. 1, 30-36) and publishes /clock and /joint_states.

Each /joint_states message is the state at its stamp t_k (simulation time); its effort is the torque applied over
the period that ended there. A /joint_commands message answers the state with the same stamp.

Modes (parameter ``mode``):
- ``lockstep``: the plant advances one period only when the command stamped t_k has arrived, so a run is
  deterministic and as fast as the graph allows; it re-publishes the state every ``resend_period`` s of wall time
  until answered (covers discovery and start-up races).
- ``free_running``: the plant steps on a wall timer at ``real_time_factor`` and holds the last command when none
  arrived in time.
"""
from __future__ import annotations

import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from cyl_msgs_util import qos
from cyl_msgs_util.conversions import clock_msg, joint_state_arrays, joint_state_msg
from cyl_msgs_util.node_support import declare, declare_scenario, run_node

MODES = ('lockstep', 'free_running')


class PlantNode(Node):
    """Thin shell around ``cyl_sim.integrator.Plant``."""

    def __init__(self, **node_options):
        super().__init__('plant', **node_options)
        self.scenario = declare_scenario(self)
        self.mode = declare(self, 'mode', 'lockstep', 'stepping: lockstep (wait for each command) or free_running',
                            choices=MODES, read_only=True)
        self.real_time_factor = declare(self, 'real_time_factor', 1.0,
                                        'free running: simulated seconds per wall second', minimum=1e-3,
                                        maximum=1e3)
        self.resend_period = declare(self, 'resend_period', 0.2,
                                     'lockstep: wall time before an unanswered state is published again [s]',
                                     minimum=1e-3, maximum=60.0)
        self.autostart = declare(self, 'autostart', True,
                                 'start by itself once wait_for_subscribers listen on /joint_states; false waits '
                                 'for start() (a runner that first waits for discovery)', read_only=True)
        self.wait_for_subscribers = declare(self, 'wait_for_subscribers', 1,
                                            'autostart: /joint_states subscribers to wait for before the first '
                                            'state', minimum=0, maximum=1000, integer=True, read_only=True)
        self.plant = self.scenario.make_plant()
        self.applied_torque = np.zeros(3)
        self.pending_torque = None       # free running: the command answering the current state
        self.done = False
        self.started = False
        self.state_published = False
        self.state_publisher = self.create_publisher(JointState, qos.JOINT_STATES, qos.CONTROL_QOS)
        self.clock_publisher = self.create_publisher(Clock, qos.CLOCK, qos.CLOCK_QOS)
        self.create_subscription(JointState, qos.JOINT_COMMANDS, self.on_command, qos.CONTROL_QOS)
        if self.mode == 'lockstep':
            self.timer = self.create_timer(self.resend_period, self.publish_state)
        else:
            self.timer = self.create_timer(self.scenario.period / self.real_time_factor, self.free_running_tick)
        self.get_logger().info(f'{self.mode} plant, scenario {self.scenario.name}: {self.scenario.num_ticks} ticks '
                               f'of {self.scenario.period * 1e3:g} ms')

    def start(self) -> None:
        """Begin the run (with ``autostart`` false): publish the initial state now."""
        self.started = True
        self.publish_state()

    def publish_state(self) -> None:
        """Publish /clock and /joint_states for the current tick."""
        if not self.started:
            if not self.autostart or self.state_publisher.get_subscription_count() < self.wait_for_subscribers:
                return
            self.started = True
        self.state_published = True
        stamp = self.plant.time_ns
        self.clock_publisher.publish(clock_msg(stamp))
        self.state_publisher.publish(joint_state_msg(stamp, self.plant.q, self.plant.dq, self.applied_torque))

    def on_command(self, msg: JointState) -> None:
        if self.done:
            return
        try:
            stamp, _, _, effort = joint_state_arrays(msg)
        except ValueError as error:
            self.get_logger().warning(f'command refused: {error}', throttle_duration_sec=1.0)
            return
        if stamp != self.plant.time_ns or effort.shape != (3,) or not np.isfinite(effort).all():
            return
        if self.mode == 'lockstep':
            self.advance(effort)
        else:
            self.pending_torque = effort

    def advance(self, torque) -> None:
        """Apply ``torque`` over one period; at the last tick the run is complete."""
        if self.plant.tick >= self.scenario.num_ticks:
            self.finish()
            return
        self.plant.step(torque)
        self.applied_torque = torque
        self.publish_state()
        if self.mode == 'lockstep':
            self.timer.reset()

    def free_running_tick(self) -> None:
        """Wall-timer step: the command that answered the current state, else the last one held."""
        if not self.state_published:
            self.publish_state()
            return
        torque = self.applied_torque if self.pending_torque is None else self.pending_torque
        self.pending_torque = None
        self.advance(torque)

    def finish(self) -> None:
        self.done = True
        self.timer.cancel()
        self.get_logger().info(f'run complete at t = {self.plant.time_ns / 1e9:g} s')


def main(args=None):
    raise SystemExit(run_node(PlantNode, args))
