"""``plant``: integrates the uncertain manipulator (Eq. 1, 30-36) and publishes /clock and /joint_states.

Each /joint_states message is the state at its stamp t_k (simulation time); its effort is the torque applied over
the period that ended there. A /joint_commands message answers the state with the same stamp.

Modes (parameter ``mode``):
- ``lockstep``: the plant advances one period only when the command stamped t_k has arrived, so a run is
  deterministic and as fast as the graph allows. It re-publishes the state every ``resend_period`` s of wall time
  until answered, and gives up with an error (exit status 1) after ``lockstep_timeout`` s without an answer.
- ``free_running``: the plant steps on a wall timer at ``real_time_factor``. It applies the newest admitted command
  (one answering a state at most ``command_timeout`` old) and holds it when none newer arrived in time; once the
  newest admitted command answers a state older than ``command_timeout`` (simulation time) the watchdog applies
  ``safe_action`` (``zero`` torque or nominal ``gravity`` compensation) until valid commands return.

The plant is the safety boundary (``cyl_sim.safety``): invalid, stale, future and duplicate commands are refused
and counted, torques are clamped to ``torque_limit``, and leaving the workspace box or a non-finite state ends the
run with an error after publishing the last state. Status and counters go to /diagnostics once a second.
"""
from __future__ import annotations

import time

import numpy as np
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from cyl_msgs_util import qos
from cyl_msgs_util.conversions import clock_msg, joint_state_msg, stamp_to_ns
from cyl_msgs_util.node_support import ConfigurationError, Diagnostics, declare, guarded, run_node

from .model import gravity_vector
from .safety import CommandGate, SafetyLimits, StateOutOfBounds
from .scenario_parameters import declare_scenario

MODES = ('lockstep', 'free_running')
SAFE_ACTIONS = ('zero', 'gravity')


class PlantNode(Node):
    """Thin shell around ``cyl_sim.integrator.Plant`` and ``cyl_sim.safety.CommandGate``."""

    def __init__(self, **node_options):
        super().__init__('plant', **node_options)
        self.scenario = declare_scenario(self)
        period = self.scenario.period
        self.mode = declare(self, 'mode', 'lockstep', 'stepping: lockstep (wait for each command) or free_running',
                            choices=MODES, read_only=True)
        self.real_time_factor = declare(self, 'real_time_factor', 1.0,
                                        'free running: simulated seconds per wall second', minimum=1e-3,
                                        maximum=1e3, read_only=True)
        self.resend_period = declare(self, 'resend_period', 0.2,
                                     'lockstep: wall time before an unanswered state is published again [s]',
                                     minimum=1e-3, maximum=60.0, read_only=True)
        self.lockstep_timeout = declare(self, 'lockstep_timeout', 10.0,
                                        'lockstep: wall time without an answer before the run stops with an '
                                        'error [s]', minimum=1e-3, read_only=True)
        self.command_timeout = declare(self, 'command_timeout', 2.0 * period,
                                       'free running: simulation time without a valid command before the '
                                       'watchdog applies safe_action [s]', minimum=0.0)
        self.safe_action = declare(self, 'safe_action', 'zero', 'watchdog action: zero torque or nominal gravity '
                                   'compensation', choices=SAFE_ACTIONS)
        self.autostart = declare(self, 'autostart', True,
                                 'start by itself once wait_for_subscribers listen on /joint_states; false waits '
                                 'for start() (a runner that first waits for discovery)', read_only=True)
        self.wait_for_subscribers = declare(self, 'wait_for_subscribers', 1,
                                            'autostart: /joint_states subscribers to wait for before the first '
                                            'state', minimum=0, maximum=1000, integer=True, read_only=True)
        try:
            limits = SafetyLimits(
                torque_limit=tuple(declare(self, 'torque_limit', list(SafetyLimits.torque_limit),
                                           'per-joint torque limit |tau_i| [N m, N, N]; commands are clamped',
                                           read_only=True)),
                radial_range=tuple(declare(self, 'radial_range', list(SafetyLimits.radial_range),
                                           'allowed radial extension [r_min, r_max] of q2 [m]', read_only=True)),
                vertical_range=tuple(declare(self, 'vertical_range', list(SafetyLimits.vertical_range),
                                             'allowed vertical stroke [z_min, z_max] of q3 [m]', read_only=True)))
        except ValueError as error:
            raise ConfigurationError(str(error)) from None
        self.gate = CommandGate(limits)
        self.plant = self.scenario.make_plant()
        self.applied_torque = np.zeros(3)
        self.pending_torque = None       # free running: the latest admitted command, not yet applied
        self.watchdog_active = False
        self.started = self.state_published = self.done = False
        self.finished = Future()         #: completes when the run ends (result: the exit status)
        self.exit_status = 0
        self.failure = None
        self.last_progress = time.monotonic()
        self.state_publisher = self.create_publisher(JointState, qos.JOINT_STATES, qos.CONTROL_QOS)
        self.clock_publisher = self.create_publisher(Clock, qos.CLOCK, qos.CLOCK_QOS)
        self.diagnostics = Diagnostics(self)
        self.create_subscription(JointState, qos.JOINT_COMMANDS, guarded(self, self.on_command), qos.CONTROL_QOS)
        if self.mode == 'lockstep':
            self.timer = self.create_timer(self.resend_period, guarded(self, self.lockstep_tick))
        else:
            self.timer = self.create_timer(period / self.real_time_factor, guarded(self, self.free_running_tick))
        self.create_timer(1.0, guarded(self, self.report_status))
        self.get_logger().info(f'{self.mode} plant, scenario {self.scenario.name}: {self.scenario.num_ticks} ticks '
                               f'of {period * 1e3:g} ms')

    def start(self) -> None:
        """Begin the run (with ``autostart`` false): publish the initial state now."""
        self.started = True
        self.last_progress = time.monotonic()
        self.publish_state()

    def publish_state(self) -> None:
        """Publish /clock and /joint_states for the current tick (once the run has started)."""
        if not self.started:
            if not self.autostart:
                return
            listening = self.state_publisher.get_subscription_count()
            if listening < self.wait_for_subscribers:
                self.get_logger().info(f'waiting for {self.wait_for_subscribers} subscribers on '
                                       f'{qos.JOINT_STATES} ({listening} so far)', throttle_duration_sec=5.0)
                return
            self.started = True
        self.state_published = True
        stamp = self.plant.time_ns
        self.clock_publisher.publish(clock_msg(stamp))
        self.state_publisher.publish(joint_state_msg(stamp, self.plant.q, self.plant.dq, self.applied_torque))

    def on_command(self, msg: JointState) -> None:
        if self.done:
            return
        max_age = 0 if self.mode == 'lockstep' else round(self.command_timeout * 1e9)
        torque, reason = self.gate.admit(self.plant.time_ns, stamp_to_ns(msg.header.stamp), msg.name, msg.effort,
                                         max_age)
        if reason is not None:
            self.get_logger().warning(f'command refused ({reason}); refused so far: {dict(self.gate.refused)}',
                                      throttle_duration_sec=1.0)
            return
        if self.mode == 'lockstep':
            self.advance(torque)
        else:
            self.pending_torque = torque

    def advance(self, torque) -> None:
        """Apply ``torque`` over one period and publish the new state; the last tick's command ends the run."""
        if self.plant.tick >= self.scenario.num_ticks:
            self.finish()
            return
        try:
            self.plant.step(torque)
            self.applied_torque = torque
            self.gate.check_state(self.plant.time_ns / 1e9, self.plant.q, self.plant.dq)
        except (FloatingPointError, StateOutOfBounds) as error:
            self.publish_state()
            self.finish(failure=str(error))
            return
        self.last_progress = time.monotonic()
        self.publish_state()

    def lockstep_tick(self) -> None:
        """Resend a state unanswered for ``resend_period``; stop with an error after ``lockstep_timeout``."""
        waited = time.monotonic() - self.last_progress
        if not self.started:
            self.last_progress = time.monotonic()
            self.publish_state()
        elif waited > self.lockstep_timeout:
            self.finish(failure=f'no command answered the state at t = {self.plant.time_ns / 1e9:g} s within '
                                f'{self.lockstep_timeout:g} s (lockstep_timeout)')
        elif waited >= self.resend_period:
            self.publish_state()

    def free_running_tick(self) -> None:
        """Wall-timer step: the command that answered the current state, else the last one held, else the watchdog."""
        if not self.state_published:
            self.publish_state()
            return
        if self.pending_torque is not None:
            torque, self.pending_torque = self.pending_torque, None
            self.set_watchdog(False)
        elif self.plant.time_ns - (self.gate.last_admitted_stamp or 0) > self.command_timeout * 1e9:
            self.set_watchdog(True)
            torque = gravity_vector(self.scenario.nominal) if self.safe_action == 'gravity' else np.zeros(3)
        else:
            torque = self.applied_torque
        self.advance(torque)

    def set_watchdog(self, active: bool) -> None:
        if active == self.watchdog_active:
            return
        self.watchdog_active = active
        if active:
            self.get_logger().warning(f'no valid command for {self.command_timeout:g} s: applying {self.safe_action}')
            self.diagnostics.report(Diagnostics.WARN, f'watchdog: no valid command, {self.safe_action} torque',
                                    time_ns=self.plant.time_ns, last_command_ns=self.gate.last_admitted_stamp)
        else:
            self.get_logger().info('valid commands again: watchdog released')
            self.diagnostics.report(Diagnostics.OK, 'commands resumed', time=self.plant.time_ns / 1e9)

    def report_status(self) -> None:
        level, message = ((Diagnostics.ERROR, self.failure) if self.failure else
                          (Diagnostics.WARN, 'watchdog active') if self.watchdog_active else (Diagnostics.OK, 'ok'))
        self.diagnostics.report(level, message, time=self.plant.time_ns / 1e9, saturated=self.gate.saturated,
                                **{f'refused_{reason}': count for reason, count in self.gate.refused.items()})

    def finish(self, failure: str | None = None) -> None:
        """End the run, with an error (exit status 1) when ``failure`` says what went wrong."""
        self.done = True
        self.timer.cancel()
        self.finished.set_result(0 if failure is None else 1)
        if failure is None:
            self.get_logger().info(f'run complete at t = {self.plant.time_ns / 1e9:g} s')
            return
        self.failure, self.exit_status = failure, 1
        self.get_logger().error(failure)
        self.report_status()


def main(args=None):
    raise SystemExit(run_node(PlantNode, args))
