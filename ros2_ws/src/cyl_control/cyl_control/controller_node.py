"""
Controller node shell: hosts any controller of ``cyl_control.controllers``.

The hosted controller answers /joint_states with /joint_commands.

Each executable (``robust_controller``, ``pid_controller``, ``fopid_controller``,
``adaptive_optimal_controller``, ``computed_torque_controller``) is this node with its
``controller`` parameter preset; ``controller_host`` starts with the robust controller. Every
controller constant is the parameter ``<controller>.<name>`` (e.g. ``robust.mode``, ``pid.kp``),
declared with its description and range. Setting ``controller`` or a gain of the active controller
at run time hands over to the new controller bumplessly (``cyl_control.switching``); an invalid
value is refused with the reason.

The node takes states and desired only of its run (``run_id``, their header.frame_id; a state of
another run is refused from its header, before it is deserialised) and stamps its commands with it;
what it refused is counted and reported on /diagnostics at WARN once a second of wall time. A state
is answered with the desired for its stamp from /desired, or the latest earlier desired when it is
at most ``desired_tolerance`` s older; otherwise the state waits for its desired and a diagnostic
says so. The controller sees a state as the scenario's sensor measures it (``cyl_sim.sensing``:
noise and quantisation, keyed by the state's tick). A repeated state (the plant re-publishing) gets
the same command again without recomputing. A state that is not finite or does not name joint1..3
gets no command, only a diagnostic; no exception escapes a callback.
"""

from __future__ import annotations

from collections import Counter

from cyl_msgs_util import qos
from cyl_msgs_util.conversions import desired_points, joint_state_arrays, message_of_run
from cyl_msgs_util.interface import JOINT_NAMES
from cyl_msgs_util.node_support import (
    ConfigurationError,
    declare_parameters,
    declare_run_id,
    declare_settings,
    Diagnostics,
    guarded,
    publishers_of,
    run_node,
    subscribe_serialized,
)
from cyl_msgs_util.parameters import package_schema
from cyl_msgs_util.wire import DesiredWindowCodec, JointStateCodec
from cyl_sim.integrator import seconds
from cyl_sim.scenario_parameters import declare_scenario
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from .controllers import controller_class, CONTROLLERS
from .desired_buffer import DesiredBuffer
from .switching import BumplessSwitch


CONTROLLER_NODE_PARAMETERS = package_schema('cyl_control', 'controller_node')


class ControllerNode(Node):
    """Computes one torque command per state message with the hosted controller."""

    def __init__(self, controller: str = 'robust', node_name: str | None = None, **node_options):
        super().__init__(node_name or f'{controller}_controller', **node_options)
        self.scenario = declare_scenario(self)
        self.settings = declare_settings(self, CONTROLLER_NODE_PARAMETERS, controller=controller)
        self.controller_name = self.settings.controller
        self.run_id = declare_run_id(self)
        self.state_codec = JointStateCodec(self.run_id, JOINT_NAMES)
        self.command_codec = JointStateCodec(self.run_id, JOINT_NAMES, (0, 0, 3))
        self.desired_codec = DesiredWindowCodec(self.run_id, JOINT_NAMES)
        self.refused = Counter()  #: messages refused, by topic (another run's, or malformed)
        self.reported_refusals = 0
        self.desired = DesiredBuffer(round(1e9 * self.settings.desired_tolerance))
        self.sensor = self.scenario.make_sensor()  #: what the controller measures of a state
        for name, cls in CONTROLLERS.items():
            declare_parameters(self, cls.schema, prefix=name)  # no default: derived, left unset
        try:
            self.switch = BumplessSwitch(
                self.build(self.controller_name, {}), self.settings.handover_time
            )
        except ValueError as error:
            raise ConfigurationError(str(error)) from None
        self.pending_state = None  # (stamp, q, dq) waiting for its desired
        self.last_answer = None  # (stamp, serialized command)
        self.publisher = self.create_publisher(JointState, qos.JOINT_COMMANDS, qos.CONTROL_QOS)
        self.diagnostics = Diagnostics(self, self.run_id)
        subscribe_serialized(self, JointState, qos.JOINT_STATES, self.on_serialized_state)
        subscribe_serialized(self, JointTrajectory, qos.DESIRED, self.on_serialized_desired)
        self.create_timer(
            1.0, guarded(self, self.report_refusals), clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self.add_on_set_parameters_callback(self.on_set_parameters)

    def build(self, name: str, changes: dict):
        """
        Build a controller ``name`` from its declared parameters with ``changes``.

        ``changes`` maps ``<name>.<param>`` to a value; unset parameters take the controller's
        scenario-derived defaults.
        """
        cls = controller_class(name)
        values = {
            p: changes.get(f'{name}.{p}', self.parameter_value(f'{name}.{p}'))
            for p in cls.schema.names
        }
        return cls.from_scenario(
            self.scenario, **{key: value for key, value in values.items() if value is not None}
        )

    def parameter_value(self, name: str):
        """Return the parameter's value, None while it is unset."""
        try:
            return self.get_parameter(name).value
        except ParameterUninitializedException:
            return None

    def on_set_parameters(self, parameters) -> SetParametersResult:
        changes = {p.name: p.value for p in parameters}
        name = changes.get('controller', self.controller_name)
        try:
            touched = {key.split('.')[0] for key in changes if '.' in key} | {name}
            built = {
                controller: self.build(controller, changes)
                for controller in touched
                if controller in CONTROLLERS
            }
            if name not in built:
                raise ValueError(
                    f'controller must be one of {", ".join(CONTROLLERS)}, got {name!r}'
                )
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        # ranges are checked by rclpy from the descriptors before this callback runs
        if 'handover_time' in changes:
            self.switch.handover_time = changes['handover_time']
        if 'desired_tolerance' in changes:
            self.desired.tolerance_ns = round(1e9 * changes['desired_tolerance'])
        if name != self.controller_name or any(key.startswith(name + '.') for key in changes):
            self.switch.switch(built[name])
            self.get_logger().info(f'switching to {name}')
        self.controller_name = name
        return SetParametersResult(successful=True)

    def on_serialized_desired(self, data: bytes) -> None:
        """
        Store a serialized /desired window of this run; refuse (count) any other.

        A window in the graph's own shape (``cyl_msgs_util.wire``) is read without message
        objects; any other is deserialised when its header names this run.
        """
        points = self.desired_codec.decode(data)
        if points is not None:
            return self.store_desired(points)
        msg = message_of_run(data, JointTrajectory, self.run_id)
        if msg is None:
            self.refused[qos.DESIRED] += 1
            return
        self.on_desired(msg)

    def on_desired(self, msg: JointTrajectory) -> None:
        """Store the points of a /desired message of this run."""
        self.store_desired(desired_points(msg))

    def store_desired(self, points) -> None:
        """Store desired points [(stamp, q_d, dq_d, ddq_d)]; answer a state waiting for them."""
        for stamp, q_d, dq_d, ddq_d in points:
            self.desired.add(stamp, q_d, dq_d, ddq_d)
        if self.pending_state is not None:
            self.answer(*self.pending_state)

    def on_serialized_state(self, data: bytes) -> None:
        """
        Answer a serialized /joint_states message of this run; refuse (count) any other.

        A state in the graph's own shape (``cyl_msgs_util.wire``) is read without a message
        object; any other is deserialised when its header names this run.
        """
        decoded = self.state_codec.decode(data)
        if decoded is not None:
            self.answer(decoded[0], np.array(decoded[1]), np.array(decoded[2]))
            return
        msg = message_of_run(data, JointState, self.run_id)
        if msg is None:
            self.refused[qos.JOINT_STATES] += 1
            return
        self.on_state(msg)

    def report_refusals(self) -> None:
        """Publish a WARN diagnostic naming the publishers when messages were refused lately."""
        total = sum(self.refused.values())
        if total > self.reported_refusals:
            publishers = {
                topic: publishers_of(self, topic) for topic in (qos.JOINT_STATES, qos.DESIRED)
            }
            message = (
                f'refused {total - self.reported_refusals} messages of another run or malformed '
                f'(run_id {self.run_id!r}); publishers: {publishers}'
            )
            self.get_logger().warning(message)
            self.diagnostics.report(
                Diagnostics.WARN,
                message,
                **{f'refused {topic}': count for topic, count in self.refused.items()},
            )
        self.reported_refusals = total

    def on_state(self, msg: JointState) -> None:
        """Answer a state message of this run with a command (or wait for its desired)."""
        try:
            stamp, q, dq, _ = joint_state_arrays(msg)
        except ValueError as error:
            return self.warn(f'state refused: {error}')
        if q.shape != (3,) or dq.shape != (3,):
            return self.warn(
                f'state at t = {seconds(stamp):g} s refused: position and velocity must be 3 '
                f'finite numbers, got {q.tolist()}, {dq.tolist()}'
            )
        self.answer(stamp, q, dq)

    def answer(self, stamp: int, q: np.ndarray, dq: np.ndarray) -> None:
        """Answer the state (q, dq) stamped ``stamp`` [ns] with a command, or wait for desired."""
        if not (np.isfinite(q).all() and np.isfinite(dq).all()):
            return self.warn(
                f'state at t = {seconds(stamp):g} s refused: position and velocity must be 3 '
                f'finite numbers, got {q.tolist()}, {dq.tolist()}'
            )
        if self.last_answer is not None and self.last_answer[0] == stamp:
            self.publisher.publish(self.last_answer[1])
            return
        desired = self.desired.at(stamp)
        if desired is None:
            self.pending_state = (stamp, q, dq)
            return self.warn(
                f'no desired within {self.desired.tolerance_ns / 1e9:g} s of t = '
                f'{seconds(stamp):g} s; waiting for /desired'
            )
        self.pending_state = None
        if not self.sensor.ideal:
            q, dq = self.sensor.measure(stamp // self.scenario.period_ns, q, dq)
        torque = self.switch.compute(seconds(stamp), q, dq, *desired)
        command = self.command_codec.encode(stamp, effort=torque)
        self.last_answer = (stamp, command)
        self.publisher.publish(command)

    def warn(self, message: str) -> None:
        """Log (throttled) and publish a WARN diagnostic: the state was not answered."""
        self.get_logger().warning(message, throttle_duration_sec=1.0)
        self.diagnostics.report(Diagnostics.WARN, message)


def _main_for(controller: str, node_name: str | None = None):
    def main(args=None):
        class Preset(ControllerNode):

            def __init__(self, **options):
                super().__init__(controller, node_name, **options)

        Preset.__name__ = node_name or f'{controller}_controller'
        raise SystemExit(run_node(Preset, args))

    return main


robust_main = _main_for('robust')
pid_main = _main_for('pid')
fopid_main = _main_for('fopid')
adaptive_optimal_main = _main_for('adaptive_optimal')
computed_torque_main = _main_for('computed_torque')
host_main = _main_for('robust', 'controller_host')
