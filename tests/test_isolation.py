"""
Check that runs sharing a DDS domain keep apart and that foreign publishers cannot change a run.

Each run's messages carry its ``run_id``: two runs at once, composed or as processes, give exactly
their solo (offline) numbers; floods of another run's commands, states and desired are refused,
counted and reported; a second controller answering a run ends it, naming the publishers.
"""

from pathlib import Path
import subprocess
import threading
import time

from conftest import NodeProcess, short, VENV_BIN, wire_cdr
from cyl_control.controller_node import ControllerNode
from cyl_control.controllers import make_controller
from cyl_control.engine import run_offline
from cyl_control.graph import Collector, Graph, isolated_context
from cyl_msgs_util import qos
from cyl_msgs_util.conversions import desired_window_msg, joint_state_msg, message_of_run
from cyl_msgs_util.interface import header_of
from cyl_msgs_util.node_support import publishers_of
from cyl_sim.safety import RunFailed
from cyl_sim.scenario_parameters import scenario_parameters
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
import rclpy
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState


def assert_equals_offline(record, scenario, controller):
    offline = run_offline(scenario, make_controller(controller, scenario))
    for name in ('q', 'dq', 'q_d', 'dq_d', 'ddq_d', 'tau'):
        assert np.max(np.abs(getattr(record, name) - getattr(offline, name))) <= 1e-9, name
    assert record.metrics() == offline.metrics()


class ComposedRun(threading.Thread):
    """
    A composed robust run in a thread of its own, started once it has discovered ``meets``.

    ``meets``: a node of another run whose /joint_commands publisher the run's plant must see
    before it starts, so that the two runs meet; ``record`` and ``refused`` (the commands its plant
    refused as another run's) are set when it ends, ``error`` if it failed.
    """

    def __init__(self, scenario, domain: int, meets: str):
        super().__init__()
        self.scenario, self.domain, self.meets = scenario, domain, meets
        self.record = self.refused = self.error = None

    def run(self):
        try:
            with Graph(self.scenario, 'robust', domain_id=self.domain) as graph:
                deadline = time.monotonic() + 60
                while self.meets not in publishers_of(graph.plant, qos.JOINT_COMMANDS):
                    if time.monotonic() > deadline:
                        raise TimeoutError(f'{self.meets} not discovered')
                    graph.executor.spin_once(timeout_sec=0.05)
                self.record = graph.run(timeout=120)
                self.refused = graph.plant.stepper.gate.refused['foreign_run']
        except Exception as error:  # noqa: BLE001 - reported by the test
            self.error = error


def test_a_run_of_processes_and_a_composed_run_in_one_domain_give_their_solo_numbers(
    paper, tmp_path, ros_domain
):
    scenario = short(paper, 10.0)  # long enough for the composed run to start and end in it
    params = tmp_path / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n    duration: 10.0\n    run_id: procs\n')
    args = ['--ros-args', '--params-file', str(params)]
    processes = [
        NodeProcess(tmp_path, 'cyl_control', 'pid_controller', *args),
        NodeProcess(tmp_path, 'cyl_sim', 'trajectory', *args),
    ]
    composed = ComposedRun(short(paper, 2.0), ros_domain, '/pid_controller')
    try:
        with isolated_context(ros_domain) as context:
            collector = Collector(scenario, 'procs', context=context)
            executor = EventsExecutor(context=context)
            executor.add_node(collector)
            deadline = time.monotonic() + 60
            while any(s.get_publisher_count() == 0 for s in collector.subscriptions
                      if s.topic_name in (qos.JOINT_COMMANDS, qos.DESIRED)):
                assert time.monotonic() < deadline, ''.join(p.output() for p in processes)
                executor.spin_once(timeout_sec=0.05)  # the collector hears controller, trajectory
            # the plant starts once the controller, the trajectory and the collector listen to it
            processes.append(
                NodeProcess(tmp_path, 'cyl_sim', 'plant', *args, '-p', 'wait_for_subscribers:=3'))
            plant = processes[-1].process
            deadline = time.monotonic() + 120
            while plant.poll() is None and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
                if composed.ident is None and not np.isnan(collector.arrays['q'][0]).any():
                    composed.start()  # the run of processes has begun: the composed run meets it
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline and any(
                np.isnan(values).any() for values in collector.arrays.values()
            ):
                executor.spin_once(timeout_sec=0.05)  # what is still queued for the collector
            logs = ''.join(process.output() for process in processes)
            assert plant.poll() == 0, logs
            record = collector.record()
            executor.shutdown()
            collector.destroy_node()
        composed.join(timeout=120)
    finally:
        for process in processes:
            process.stop()
    assert composed.error is None and composed.refused > 0, (composed.error, logs)  # they met
    assert_equals_offline(record, scenario, 'pid')
    assert_equals_offline(composed.record, composed.scenario, 'robust')


RATE = 500  #: the intruder's messages per second on each of /joint_commands and /joint_states


def test_a_flood_of_another_run_s_messages_changes_nothing_and_is_reported(
    paper, tmp_path, ros_domain
):
    scenario = short(paper, 1.5)
    warnings = []

    def diagnostics_listener(context, run_id):
        node = rclpy.create_node('listener', context=context)
        node.create_subscription(
            DiagnosticArray,
            qos.DIAGNOSTICS,
            lambda msg: warnings.extend(
                status.message for status in msg.status
                if status.level == b'\x01' and msg.header.frame_id == run_id
            ),
            10,
        )
        return node

    def reported():
        return any('/intruder' in text for text in warnings if 'commands refused' in text) and any(
            '/intruder' in text for text in warnings if 'another run' in text)

    log = tmp_path / 'intruder.log'
    with open(log, 'w') as stream:
        intruder = subprocess.Popen(
            [str(VENV_BIN / 'python'), str(Path(__file__).with_name('intruder.py')), str(RATE)],
            stdout=stream, stderr=subprocess.STDOUT,
        )
    try:
        with Graph(scenario, 'pid', domain_id=ros_domain,
                   extra_nodes=[diagnostics_listener]) as graph:
            deadline = time.monotonic() + 60
            while 'sent' not in log.read_text() or not any(
                info.node_name == 'intruder'
                for info in graph.plant.get_publishers_info_by_topic(qos.JOINT_COMMANDS)
            ):
                assert time.monotonic() < deadline and intruder.poll() is None, log.read_text()
                graph.executor.spin_once(timeout_sec=0.05)
            record = graph.run(timeout=120)
            deadline = time.monotonic() + 30  # the status reports come once a second
            while not reported() and time.monotonic() < deadline:
                graph.executor.spin_once(timeout_sec=0.05)
            refused_states = graph.controller.refused[qos.JOINT_STATES]
            refused_commands = graph.plant.stepper.gate.refused['foreign_run']
    finally:
        intruder.terminate()
        intruder.wait(timeout=30)
    assert refused_commands > 100 and refused_states > 100, log.read_text()
    assert reported(), warnings
    assert_equals_offline(record, scenario, 'pid')


def test_a_second_controller_answering_a_run_ends_it_naming_both(paper, ros_domain):
    scenario = short(paper, 1.0)

    def second_controller(context, run_id):
        common = scenario_parameters(scenario.config) | {'run_id': run_id}
        return ControllerNode('pid', context=context, parameter_overrides=[
            Parameter(name, value=value) for name, value in common.items()])

    with pytest.raises(RunFailed, match='two controllers answer run') as failure:
        with Graph(scenario, 'robust', domain_id=ros_domain,
                   extra_nodes=[second_controller]) as graph:
            graph.run(timeout=60)
    assert '/pid_controller' in str(failure.value) and '/robust_controller' in str(failure.value)


def test_the_run_id_is_read_from_the_header_without_deserialising():
    msg = joint_state_msg(3_000_000_007, [0.1, 0.3, 0.2], [0.0, 0.0, 0.0], run_id='run-7')
    assert header_of(wire_cdr(msg)) == (3_000_000_007, 'run-7')
    window = desired_window_msg(5_000_000, 1_000_000, [(np.zeros(3),) * 3], run_id='run-7')
    assert header_of(wire_cdr(window)) == (5_000_000, 'run-7')
    for malformed in (b'', b'\x00\x01\x00\x00' + bytes(8), wire_cdr(msg)[:17], b'junk' * 8):
        with pytest.raises(ValueError):
            header_of(malformed)


def test_a_message_is_deserialised_only_when_it_is_of_the_run_and_junk_is_none():
    msg = joint_state_msg(7_000_000, [0.1, 0.3, 0.2], [0.0, 0.0, 0.0], run_id='run-7')
    assert message_of_run(wire_cdr(msg), JointState, 'run-7').position.tolist() == [0.1, 0.3, 0.2]
    assert message_of_run(wire_cdr(msg), JointState, 'run-8') is None
    header_then_junk = b'\x00\x01\x00\x00' + bytes(8) + b'\x01\x00\x00\x00\x00' + b'\xff' * 40
    for junk in (b'', b'junk' * 8, header_then_junk):
        assert message_of_run(junk, JointState, '') is None
