"""
``plant``: integrates the uncertain manipulator and publishes /clock and /joint_states.

The manipulator is that of Eq. 1, 30-36. Each /joint_states message is the state at its stamp t_k
(simulation time); its effort is the torque applied over the period that ended there (the
actuator's output: the scenario's delay and saturation, ``cyl_sim.actuation``). A
/joint_commands message answers the state with the same stamp.

Parameter ``mode`` chooses the stepping policy (``cyl_sim.stepping``): ``lockstep`` advances one
period when the command stamped t_k arrives (re-publishing the state every ``resend_period`` s
until answered, failing after ``lockstep_timeout`` s); ``free_running`` steps on a wall timer at
``real_time_factor``, holds the last command and applies ``safe_action`` (``hold``, ``zero`` or
nominal ``gravity``) once commands are older than ``command_timeout``.

Every message the plant publishes carries ``run_id`` as header.frame_id, and only commands of that
run are taken: a command of another run is refused from its header, before it is deserialised, so
a flood of them costs little. The plant is the safety boundary (``cyl_sim.safety``): foreign,
invalid, stale, future and duplicate commands are refused and counted, a conflicting one (a second
controller of the run) ends the run, torques are clamped to ``torque_limit``, and leaving the
workspace box or a non-finite state ends the run with an error after publishing the last state.
Status and counters go to /diagnostics once a second, at WARN while commands are being refused.
"""

from __future__ import annotations

import time

from cyl_msgs_util import qos
from cyl_msgs_util.interface import header_of, JOINT_NAMES
from cyl_msgs_util.node_support import (
    ConfigurationError,
    declare_run_id,
    declare_settings,
    Diagnostics,
    guarded,
    publishers_of,
    run_node,
    subscribe_serialized,
)
from cyl_msgs_util.wire import ClockCodec, JointStateCodec
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from .safety import PLANT_PARAMETERS, SafetyLimits
from .scenario_parameters import declare_scenario
from .stepping import PlantStepper


#: the plant parameters that take effect when set at run time: the schema marks the rest read-only
RUN_TIME_SETTINGS = tuple(spec.name for spec in PLANT_PARAMETERS if not spec.read_only)


class PlantNode(Node):
    """Thin shell around ``cyl_sim.stepping.PlantStepper``: commands in, states and /clock out."""

    def __init__(self, **node_options):
        super().__init__('plant', **node_options)
        self.scenario = declare_scenario(self)
        period = self.scenario.period
        self.settings = settings = declare_settings(self, PLANT_PARAMETERS)
        self.run_id = declare_run_id(self)
        self.state_codec = JointStateCodec(self.run_id, JOINT_NAMES)
        self.command_codec = JointStateCodec(self.run_id, JOINT_NAMES, (0, 0, 3))
        self.clock_codec = ClockCodec()
        try:
            limits = SafetyLimits(
                settings.torque_limit, settings.radial_range, settings.vertical_range
            )
        except ValueError as error:
            raise ConfigurationError(str(error)) from None
        self.stepper = PlantStepper(
            self.scenario,
            limits,
            settings.mode,
            settings.command_timeout,
            settings.safe_action,
            settings.lockstep_timeout,
            settings.resend_period,
            self.run_id,
        )
        self.started = False
        self.finished = Future()  #: completes when the run ends (result: the exit status)
        self.state_publisher = self.create_publisher(JointState, qos.JOINT_STATES, qos.CONTROL_QOS)
        self.clock_publisher = self.create_publisher(Clock, qos.CLOCK, qos.CLOCK_QOS)
        self.diagnostics = Diagnostics(self, self.run_id)
        self.reported_refusals = 0  #: commands refused up to the last status report
        self.next_refusal_log = 0.0  #: monotonic time [s] before which no refusal is logged
        subscribe_serialized(self, JointState, qos.JOINT_COMMANDS, self.on_command)
        lockstep = settings.mode == 'lockstep'
        timer_period = settings.resend_period if lockstep else period / settings.real_time_factor
        self.timer = self.create_timer(timer_period, guarded(self, self.on_timer))
        self.create_timer(1.0, guarded(self, self.report_status))
        self.add_post_set_parameters_callback(self.on_parameters_set)
        self.get_logger().info(
            f'{settings.mode} plant, scenario {self.scenario.name}: {self.scenario.num_ticks} '
            f'ticks of {period * 1e3:g} ms, run_id {self.run_id!r}'
        )

    def on_parameters_set(self, parameters) -> None:
        """Apply the watchdog settings set at run time (the other parameters are read-only)."""
        for parameter in parameters:
            if parameter.name in RUN_TIME_SETTINGS:
                setattr(self.stepper, parameter.name, parameter.value)
                self.get_logger().info(f'{parameter.name} set to {parameter.value!r}')

    @property
    def plant(self):
        """Return the integrator (``cyl_sim.integrator.Plant``) at the current state."""
        return self.stepper.plant

    @property
    def failure(self) -> str | None:
        """Return what ended the run with an error; None while running or after a complete run."""
        return self.stepper.failure

    def start(self) -> None:
        """Begin the run (with ``autostart`` false): publish the initial state now."""
        self.started = True
        self.stepper.start(time.monotonic())
        self.publish_state()

    def publish_state(self) -> None:
        """Publish /clock and /joint_states for the current tick (once the run has started)."""
        if not self.started:
            if not self.settings.autostart:
                return
            listening = self.state_publisher.get_subscription_count()
            if listening < self.settings.wait_for_subscribers:
                self.get_logger().info(
                    f'waiting for {self.settings.wait_for_subscribers} subscribers on '
                    f'{qos.JOINT_STATES} ({listening} so far)',
                    throttle_duration_sec=5.0,
                )
                return
            self.started = True
            self.stepper.start(time.monotonic())
        stamp = self.plant.time_ns
        self.clock_publisher.publish(self.clock_codec.encode(stamp))
        self.state_publisher.publish(
            self.state_codec.encode(
                stamp, self.plant.q, self.plant.dq, self.plant.applied_torque
            )
        )

    def on_command(self, data: bytes) -> None:
        """
        Offer a serialized /joint_commands message.

        A command of this run in the graph's own shape (``wire``) is read without a message
        object; any other is deserialised only when its header names this run.
        """
        watchdog = self.stepper.watchdog_active
        decoded = self.command_codec.decode(data)
        if decoded is not None:
            stamp, names, effort, run_id = decoded[0], JOINT_NAMES, decoded[3], self.run_id
        else:
            try:
                stamp, run_id = header_of(data)
                msg = deserialize_message(data, JointState) if run_id == self.run_id else None
            except (ValueError, RuntimeError):  # bytes that are no JointState
                self.stepper.gate.refused['malformed'] += 1
                return
            names, effort = (msg.name, msg.effort) if msg is not None else ((), ())
        publish, refusal = self.stepper.offer(time.monotonic(), stamp, names, effort, run_id)
        if refusal is not None and time.monotonic() >= self.next_refusal_log:
            self.next_refusal_log = time.monotonic() + 1.0  # a flood is logged once a second
            self.get_logger().warning(
                f'command refused ({refusal}); refused so far: {dict(self.stepper.gate.refused)}'
            )
        self.react(publish, watchdog)

    def on_timer(self) -> None:
        """Lockstep: resend an unanswered state, or time out; free running: one step."""
        if not self.started:
            self.publish_state()
            return
        watchdog = self.stepper.watchdog_active
        self.react(self.stepper.on_timer(time.monotonic()), watchdog)

    def react(self, publish: bool, watchdog_before: bool) -> None:
        """
        Publish the state, report a watchdog change and end the run.

        Each happens only when the stepper's last call asks for it.
        """
        if publish:
            self.publish_state()
        if self.stepper.watchdog_active != watchdog_before:
            self.report_watchdog()
        if self.stepper.done and not self.finished.done():
            self.finish()

    def report_watchdog(self) -> None:
        if self.stepper.watchdog_active:
            action = self.stepper.safe_action
            self.get_logger().warning(
                f'no valid command for {self.stepper.command_timeout:g} s: applying {action}'
            )
            self.diagnostics.report(
                Diagnostics.WARN,
                f'watchdog: no valid command, {action} torque',
                time_ns=self.stepper.watchdog_since_ns,
                last_command_ns=self.stepper.gate.last_admitted_stamp,
            )
        else:
            self.get_logger().info('valid commands again: watchdog released')
            self.diagnostics.report(
                Diagnostics.OK, 'commands resumed', time=self.plant.time_ns / 1e9
            )

    def report_status(self) -> None:
        gate = self.stepper.gate
        refused = sum(gate.refused.values())
        level, message = (
            (Diagnostics.ERROR, self.failure)
            if self.failure
            else (Diagnostics.WARN, 'watchdog active')
            if self.stepper.watchdog_active
            else (
                Diagnostics.WARN,
                f'{refused - self.reported_refusals} commands refused; publishers on '
                f'{qos.JOINT_COMMANDS}: {publishers_of(self, qos.JOINT_COMMANDS)}',
            )
            if refused > self.reported_refusals
            else (Diagnostics.OK, 'ok')
        )
        self.reported_refusals = refused
        self.diagnostics.report(
            level,
            message,
            time=self.plant.time_ns / 1e9,
            saturated=gate.saturated,
            **{f'refused_{reason}': count for reason, count in gate.refused.items()},
        )

    def finish(self) -> None:
        """End the run: the ``finished`` future's result is the exit status (1 after a failure)."""
        self.timer.cancel()
        self.finished.set_result(0 if self.failure is None else 1)
        if self.failure is None:
            self.get_logger().info(f'run complete at t = {self.plant.time_ns / 1e9:g} s')
            return
        # a duplicate (a resent state answered twice) is harmless: it names no publisher
        if any(n for reason, n in self.stepper.gate.refused.items() if reason != 'duplicate'):
            self.stepper.failure += (
                f'; publishers on {qos.JOINT_COMMANDS}: {publishers_of(self, qos.JOINT_COMMANDS)}'
            )
        self.get_logger().error(self.failure)
        self.report_status()


def main(args=None):
    raise SystemExit(run_node(PlantNode, args))
