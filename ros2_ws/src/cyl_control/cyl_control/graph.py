"""
Graph runner: plant, trajectory and controller nodes composed in one process on one EventsExecutor.

``run_graph`` runs a scenario to its end in lockstep (by default) and returns the same
``RunRecord`` as the offline engine, assembled by a collector node from /joint_states, /desired and
/joint_commands. Each run has its own rclpy context and its own ``run_id`` (random unless given),
so runs sharing a DDS domain do not take each other's messages; the domain is ``ROS_DOMAIN_ID``
(default 0) and discovery is kept on this host (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless
set otherwise).
"""

from __future__ import annotations

from contextlib import contextmanager, ExitStack
import secrets
import time

from cyl_msgs_util import qos
from cyl_msgs_util.conversions import desired_points, joint_state_arrays, message_of_run
from cyl_msgs_util.interface import JOINT_NAMES
from cyl_msgs_util.node_support import init, keep_discovery_on_this_host, spin_until
from cyl_msgs_util.wire import DesiredWindowCodec, JointStateCodec
from cyl_sim.plant_node import PlantNode
from cyl_sim.safety import RunFailed
from cyl_sim.scenario_parameters import scenario_parameters
from cyl_sim.trajectory_node import TrajectoryNode
import numpy as np
from rclpy.context import Context
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from .controller_node import ControllerNode
from .engine import actuator_limit, RunRecord


class Collector(Node):
    """
    Gathers every tick's state, desired and command of run ``run_id`` into arrays by tick.

    States, commands and desired windows in the graph's own shape (``cyl_msgs_util.wire``) are
    decoded without message objects; others of this run are deserialised, another run's are
    dropped unread.
    """

    def __init__(self, scenario, run_id: str = '', **node_options):
        super().__init__('collector', **node_options)
        self.run_id = run_id
        self.desired_codec = DesiredWindowCodec(run_id, JOINT_NAMES)
        self.period_ns = scenario.period_ns
        count = scenario.num_ticks + 1
        self.torque_limit = actuator_limit(scenario)
        self.arrays = {
            name: np.full((count, 3), np.nan)
            for name in RunRecord.SIGNALS + RunRecord.OPTIONAL_SIGNALS
        }
        # a history of the whole run: a collector that lags (another process, a busy thread)
        # still gets every message
        whole_run = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=count,
            reliability=qos.CONTROL_QOS.reliability,
            durability=qos.CONTROL_QOS.durability,
        )
        for topic, lengths, store in (
            (qos.JOINT_STATES, (3, 3, 3), self.store_state),
            (qos.JOINT_COMMANDS, (0, 0, 3), self.store_command),
        ):
            self.create_subscription(
                JointState,
                topic,
                self.joint_state_taker(JointStateCodec(run_id, JOINT_NAMES, lengths), store),
                whole_run,
                raw=True,
            )
        self.create_subscription(
            JointTrajectory, qos.DESIRED, self.on_desired, qos.DESIRED_QOS, raw=True
        )

    def joint_state_taker(self, codec, store):
        """Return the raw callback that hands this run's (stamp, q, dq, effort) to ``store``."""

        def take(data: bytes) -> None:
            decoded = codec.decode(data)
            if decoded is None:
                msg = message_of_run(data, JointState, self.run_id)
                decoded = None if msg is None else joint_state_arrays(msg)
            if decoded is not None:
                store(*decoded)

        return take

    def _tick(self, stamp: int):
        tick = stamp // self.period_ns
        return tick if 0 <= tick < len(self.arrays['q']) else None

    def store_state(self, stamp, q, dq, effort):
        if (tick := self._tick(stamp)) is not None:
            self.arrays['q'][tick], self.arrays['dq'][tick] = q, dq
            self.arrays['tau_applied'][tick] = effort

    def store_command(self, stamp, q, dq, effort):
        if (tick := self._tick(stamp)) is not None:
            self.arrays['tau'][tick] = effort

    def on_desired(self, data: bytes):
        points = self.desired_codec.decode(data)
        if points is None:
            msg = message_of_run(data, JointTrajectory, self.run_id)
            if msg is None:
                return
            points = desired_points(msg)
        for stamp, q_d, dq_d, ddq_d in points:
            if (tick := self._tick(stamp)) is not None:
                self.arrays['q_d'][tick], self.arrays['dq_d'][tick], self.arrays['ddq_d'][tick] = (
                    q_d,
                    dq_d,
                    ddq_d,
                )

    def record(self) -> RunRecord:
        missing = [name for name, values in self.arrays.items() if np.isnan(values).any()]
        if missing:
            raise RunFailed(f'graph run incomplete: missing samples of {", ".join(missing)}')
        return RunRecord(
            time=np.arange(len(self.arrays['q'])) * self.period_ns / 1e9,
            torque_limit=self.torque_limit,
            **self.arrays,
        )


@contextmanager
def isolated_context(domain_id: int | None = None):
    """
    Yield a fresh rclpy context on ``domain_id``, discovery limited to localhost.

    ``domain_id`` defaults to ROS_DOMAIN_ID or 0.
    """
    keep_discovery_on_this_host()
    context = Context()
    init(None, context=context, domain_id=domain_id)
    try:
        yield context
    finally:
        context.try_shutdown()


PROGRESS_PERIOD = 0.5  #: wall time between progress reports of ``Graph.run`` [s]
GRAPH_TOPICS = {qos.JOINT_STATES, qos.JOINT_COMMANDS, qos.DESIRED, qos.CLOCK}


def wait_for_discovery(executor, nodes, deadline: float) -> None:
    """
    Spin until every graph-topic publisher and subscription of ``nodes`` is matched.

    Waiting for the matches means nothing published is lost. The plant's /clock publisher is the
    exception: no node of the graph needs it (a recorder's /clock subscription is waited for).
    """

    def unmatched():
        for node in nodes:
            for subscription in node.subscriptions:
                if (
                    subscription.topic_name in GRAPH_TOPICS
                    and subscription.get_publisher_count() == 0
                ):
                    yield subscription.topic_name
            for publisher in node.publishers:
                if (
                    publisher.topic_name in GRAPH_TOPICS - {qos.CLOCK}  # /clock may go unheard
                    and publisher.get_subscription_count() == 0
                ):
                    yield publisher.topic_name

    if not spin_until(
        executor, lambda: not any(unmatched()), deadline - time.monotonic(), period=0.01
    ):
        raise RunFailed(
            f'graph discovery incomplete: no peer on {", ".join(sorted(set(unmatched())))}'
        )


class Graph:
    """
    The composed graph of one run.

    Use it as a context manager, then ``run()`` (or ``start`` and ``spin_until``).

    ``extra_nodes``: callables ``(context, run_id) -> Node`` added to the executor (a recorder,
    say); ``plant_parameters``: more plant parameters by name (``{'radial_range': [0.2, 0.5]}``,
    say); ``run_id``: the run's id (``run_id``, random by default).
    """

    def __init__(
        self,
        scenario,
        controller: str,
        overrides: dict | None = None,
        mode: str = 'lockstep',
        real_time_factor: float = 1.0,
        domain_id: int | None = None,
        extra_nodes=(),
        collect: bool = True,
        plant_parameters: dict | None = None,
        run_id: str | None = None,
    ):
        self.scenario, self.controller_name = scenario, controller
        self.run_id = secrets.token_hex(8) if run_id is None else run_id
        self._settings = {
            'overrides': overrides or {},
            'domain_id': domain_id,
            'extra_nodes': extra_nodes,
            'collect': collect,
            'plant_parameters': {
                'mode': mode,
                'real_time_factor': float(real_time_factor),
                **(plant_parameters or {}),
                'autostart': False,
            },
        }
        self._stack = ExitStack()

    def __enter__(self) -> 'Graph':
        settings = self._settings
        context = self._stack.enter_context(isolated_context(settings['domain_id']))
        common = [
            Parameter(name, value=value)  # every scenario key, over the paper's
            for name, value in scenario_parameters(self.scenario.config).items()
        ] + [Parameter('run_id', value=self.run_id)]
        self.plant = PlantNode(
            context=context,
            parameter_overrides=common
            + [Parameter(name, value=v) for name, v in settings['plant_parameters'].items()],
        )
        gains = [
            Parameter(f'{self.controller_name}.{key}', value=value)
            for key, value in settings['overrides'].items()
        ]
        self.controller = ControllerNode(
            self.controller_name, context=context, parameter_overrides=common + gains
        )
        self.trajectory = TrajectoryNode(context=context, parameter_overrides=common)
        self.collector = (
            Collector(self.scenario, self.run_id, context=context) if settings['collect'] else None
        )
        self.nodes = [
            node for node in (self.plant, self.trajectory, self.controller, self.collector) if node
        ]
        self.nodes += [factory(context, self.run_id) for factory in settings['extra_nodes']]
        self.executor = EventsExecutor(context=context)
        for node in self.nodes:
            self.executor.add_node(node)
        self._stack.callback(self._teardown)
        return self

    def __exit__(self, *exc_info):
        self._stack.close()

    def _teardown(self) -> None:
        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()

    def start(self, timeout: float = 30.0) -> None:
        """
        Wait until every node has discovered its peers and the controller holds the first desired.

        Then let the plant publish its first state.
        """
        deadline = time.monotonic() + timeout
        wait_for_discovery(self.executor, self.nodes, deadline)
        if not spin_until(
            self.executor,
            lambda: self.controller.desired.covers(0),
            deadline - time.monotonic(),
            period=0.01,
        ):
            raise RunFailed('the controller received no /desired for t = 0')
        self.plant.start()

    def spin_until(self, condition, timeout: float = 600.0) -> None:
        """Spin until ``condition()`` or the plant finishes; RunFailed after ``timeout`` s."""
        if not spin_until(
            self.executor, lambda: self.plant.finished.done() or condition(), timeout
        ):
            raise RunFailed(
                f'graph run did not finish within {timeout:g} s (tick {self.plant.plant.tick})'
            )

    def run(self, timeout: float = 600.0, progress=None) -> RunRecord | None:
        """
        Start, run to the end of the scenario and return the collected record.

        The record is None without a collector. The executor spins in C++ until the plant's
        ``finished`` future completes, returning to Python only every ``PROGRESS_PERIOD`` s for
        ``progress(tick, N)`` and the timeout.
        """
        self.start()
        report = (
            None
            if progress is None
            else (lambda: progress(self.plant.plant.tick, self.scenario.num_ticks))
        )
        if not spin_until(
            self.executor, self.plant.finished, timeout, every=report, period=PROGRESS_PERIOD
        ):
            raise RunFailed(
                f'graph run did not finish within {timeout:g} s (tick {self.plant.plant.tick})'
            )
        if self.plant.failure:
            raise RunFailed(f'plant stopped: {self.plant.failure}')
        for _ in range(20):  # deliver the last messages to the collector and the extra nodes
            self.executor.spin_once(timeout_sec=0.01)
        return None if self.collector is None else self.collector.record()


def run_graph(
    scenario,
    controller: str,
    overrides: dict | None = None,
    timeout: float = 600.0,
    progress=None,
    **graph_options,
) -> RunRecord:
    """
    Run ``scenario`` through the ROS graph with ``controller`` (its parameters ``overrides``).

    See ``Graph``.
    """
    with Graph(scenario, controller, overrides, **graph_options) as graph:
        return graph.run(timeout, progress)


def run_spec_graph(spec, scenario_overrides: dict | None = None):
    """(record, metrics row) of an experiments.RunSpec run through the graph."""
    scenario, controller = spec.build(scenario_overrides)
    record = run_graph(scenario, spec.controller, spec.overrides)
    return record, spec.describe(controller, scenario) | {'bag': None} | record.metrics()
