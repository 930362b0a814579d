"""
Tests of the ROS 2 graph.

Lockstep equals the offline engine, run-time switching, parameter refusal, processes.
"""

import subprocess
import time

from conftest import NodeProcess, short, VENV_BIN
from cyl_control.controller_node import ControllerNode
from cyl_control.controllers import make_controller
from cyl_control.engine import run_offline
from cyl_control.graph import Graph, isolated_context, run_graph
from cyl_msgs_util import qos
from cyl_msgs_util.node_support import ConfigurationError
from cyl_sim.safety import RunFailed
from cyl_sim.scenario import load_scenario
import numpy as np
import pytest
import rclpy
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState


CASES = [
    ('robust', {'mode': 'sign'}),
    ('robust', {'mode': 'linear'}),
    ('robust', {'mode': 'saturation'}),
    ('robust', {'mode': 'linear', 'c': 10.0, 'k': 2.0}),  # derived constants (d) follow c
    ('pid', {}),
    ('fopid', {}),
    ('adaptive_optimal', {}),
    ('computed_torque', {'ki': 50.0}),
]


@pytest.mark.parametrize(
    'controller, overrides', CASES, ids=lambda v: v if isinstance(v, str) else str(v)
)
def test_lockstep_graph_equals_offline_engine(paper, ros_domain, controller, overrides):
    scenario = short(paper, 0.4)
    graph = run_graph(scenario, controller, overrides, domain_id=ros_domain, timeout=60)
    offline = run_offline(scenario, make_controller(controller, scenario, **overrides))
    for name in ('q', 'dq', 'q_d', 'dq_d', 'ddq_d', 'tau', 'tau_applied'):
        assert np.max(np.abs(getattr(graph, name) - getattr(offline, name))) <= 1e-9, name
    assert graph.metrics() == offline.metrics()


NON_IDEAL = {
    'sensor': {'noise': {'enabled': True, 'seed': 11}, 'quantization': {'enabled': True}},
    'actuator': {'saturation': {'enabled': True, 'limit': [40.0, 60.0, 30.0]}, 'delay_periods': 1},
}


@pytest.mark.parametrize('controller', ['robust', 'computed_torque'])
def test_lockstep_graph_equals_offline_engine_with_non_idealities(ros_domain, controller):
    scenario = load_scenario(NON_IDEAL | {'duration': 0.4})
    graph = run_graph(scenario, controller, {}, domain_id=ros_domain, timeout=60)
    offline = run_offline(scenario, make_controller(controller, scenario))
    for name in ('q', 'dq', 'tau', 'tau_applied'):
        assert np.max(np.abs(getattr(graph, name) - getattr(offline, name))) <= 1e-9, name
    metrics = graph.metrics()
    assert metrics == offline.metrics() and max(metrics['saturation_fraction']) > 0.0


def run_with_switch(scenario, domain, handover_time, switch_tick=500):
    with Graph(scenario, 'robust', {'mode': 'linear'}, domain_id=domain) as graph:
        graph.controller.set_parameters([Parameter('handover_time', value=handover_time)])
        graph.start()
        graph.spin_until(lambda: graph.plant.plant.tick >= switch_tick, timeout=60)
        result = graph.controller.set_parameters(
            [Parameter('controller', value='adaptive_optimal')]
        )[0]
        assert result.successful, result.reason
        graph.spin_until(lambda: False, timeout=60)
        for _ in range(10):
            graph.executor.spin_once(timeout_sec=0.01)
        return graph.collector.record(), round(
            graph.controller.switch.last_switch_time / scenario.period
        )


def test_controller_swap_mid_run_is_bumpless(paper, ros_domain):
    scenario = short(paper, 1.5)
    smooth, switch = run_with_switch(scenario, ros_domain, handover_time=0.1)
    abrupt, abrupt_switch = run_with_switch(scenario, ros_domain, handover_time=0.0)
    jump = np.abs(abrupt.tau[abrupt_switch] - abrupt.tau[abrupt_switch - 1]).max()
    assert jump > 1.0  # without hand-over the torque jumps
    steps = np.abs(np.diff(smooth.tau, axis=0)).max(axis=1)  # steps[k] = |tau[k+1] - tau[k]|
    assert steps[switch - 1] < 1e-9  # hand-over: the switch tick repeats the last torque
    assert steps[switch:].max() < 0.1 * jump
    error = np.linalg.norm(smooth.error, axis=1)
    assert (
        error[switch:].max() < 0.1 and error[-1] < 0.05
    )  # tracking continues under the new controller


def test_out_of_range_parameter_is_refused_and_the_node_keeps_running(paper, ros_domain):
    scenario = short(paper, 0.6)
    with Graph(scenario, 'robust', domain_id=ros_domain) as graph:
        graph.start()
        graph.spin_until(lambda: graph.plant.plant.tick >= 200, timeout=60)
        for name, value, reason in [
            ('robust.k', -1.0, 'out of range'),
            ('robust.mode', 'tanh', 'must be one of'),
            ('controller', 'lqr', 'must be one of'),
            ('pid.kd', -3.0, 'out of range'),
        ]:
            result = graph.controller.set_parameters([Parameter(name, value=value)])[0]
            assert not result.successful and reason in result.reason, (name, result.reason)
        assert graph.controller.get_parameter('robust.k').value == 1.0
        graph.spin_until(lambda: False, timeout=60)
        for _ in range(10):
            graph.executor.spin_once(timeout_sec=0.01)
        record = graph.collector.record()
    offline = run_offline(scenario, make_controller('robust', scenario))
    assert np.array_equal(record.tau, offline.tau)  # the refused values changed nothing


def test_invalid_startup_parameter_is_a_configuration_error(ros_domain):
    with isolated_context(ros_domain) as context:
        with pytest.raises(ConfigurationError, match='robust.k'):
            ControllerNode(
                'robust', context=context, parameter_overrides=[Parameter('robust.k', value=-2.0)]
            )
        with pytest.raises(ConfigurationError, match='parameter duration: .*out of range'):
            ControllerNode(
                'pid', context=context, parameter_overrides=[Parameter('duration', value=-1.0)]
            )


def test_executables_exchange_states_and_commands_across_processes(tmp_path, ros_domain):
    params = tmp_path / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n    duration: 1.0\n')
    args = ['--ros-args', '--params-file', str(params)]
    processes = {
        name: NodeProcess(tmp_path, package, name, *args)
        for package, name in [('cyl_control', 'robust_controller'), ('cyl_sim', 'trajectory')]
    }
    counts = {qos.JOINT_STATES: set(), qos.JOINT_COMMANDS: set()}
    try:
        with isolated_context(ros_domain) as context:
            node = rclpy.create_node('observer', context=context)
            subscriptions = [
                node.create_subscription(
                    JointState,
                    topic,
                    lambda msg, t=topic: counts[t].add(
                        msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                    ),
                    qos.CONTROL_QOS,
                )
                for topic in counts
            ]
            executor = EventsExecutor(context=context)
            executor.add_node(node)
            deadline = time.monotonic() + 60
            while subscriptions[1].get_publisher_count() == 0:  # the controller process is up
                assert time.monotonic() < deadline, processes['robust_controller'].output()
                executor.spin_once(timeout_sec=0.05)
            # the plant starts once the controller, the trajectory and this observer listen to it
            plant = processes['plant'] = NodeProcess(
                tmp_path, 'cyl_sim', 'plant', *args, '-p', 'wait_for_subscribers:=3'
            )
            deadline = time.monotonic() + 60
            while plant.process.poll() is None and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            # take what is still queued for this observer (it may lag the run)
            deadline = time.monotonic() + 30
            while (len(counts[qos.JOINT_STATES]) < 1001 or len(counts[qos.JOINT_COMMANDS]) < 1000
                   ) and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            executor.shutdown()
            node.destroy_node()
        logs = ''.join(process.output() for process in processes.values())
        assert plant.process.poll() == 0, f'{len(counts[qos.JOINT_STATES])} states seen\n{logs}'
        assert len(counts[qos.JOINT_STATES]) == 1001 and len(counts[qos.JOINT_COMMANDS]) >= 1000, (
            logs
        )
        assert (
            max(counts[qos.JOINT_STATES]) == 1_000_000_000
        )  # the run reached its last tick, t = 1 s
    finally:
        for process in processes.values():
            process.stop()


def test_bad_parameter_on_the_command_line_exits_2(ros_domain, tmp_path):
    node = NodeProcess(
        tmp_path, 'cyl_control', 'robust_controller', '--ros-args', '-p', 'robust.k:=-1.0'
    )
    node.process.wait(timeout=30)
    output = node.log.read_text()
    assert node.process.returncode == 2, output
    assert 'robust.k' in output and 'Traceback' not in output


def test_every_declared_parameter_is_described(ros_domain):
    from cyl_sim.plant_node import PlantNode
    from cyl_sim.trajectory_node import TrajectoryNode

    with isolated_context(ros_domain) as context:
        for node in (
            PlantNode(context=context),
            TrajectoryNode(context=context),
            ControllerNode('robust', context=context),
        ):
            for name in node.get_parameters_by_prefix(''):
                if name != 'use_sim_time':
                    assert node.describe_parameter(name).description, name
            node.destroy_node()


@pytest.mark.parametrize(
    'package, executable, parameter',
    [
        ('cyl_sim', 'plant', 'safe_action'),
        ('cyl_sim', 'trajectory', 'window'),
        ('cyl_control', 'pid_controller', 'pid.kp'),
        ('cyl_msgs_util', 'recorder', 'compression'),
        ('cyl_msgs_util', 'player', 'rate'),
    ],
)  # the player needs a bag to start, not to describe itself
def test_help_lists_the_parameters_with_descriptions(
    tmp_path, ros_domain, package, executable, parameter
):
    result = subprocess.run(
        [str(VENV_BIN / 'ros2'), 'run', package, executable, '--help'],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    (index,) = [i for i, line in enumerate(lines) if line.startswith(f'  {parameter} = ')]
    assert lines[index + 1].strip()  # its description
    assert list(tmp_path.iterdir()) == []  # nothing left behind (no bag from the recorder)


def test_a_graph_run_reports_progress_and_stops_at_its_timeout_while_it_progresses(
    paper, ros_domain
):
    reports = []
    with pytest.raises(RunFailed, match='did not finish within 1 s'):
        run_graph(short(paper, 30.0), 'pid', timeout=1.0, domain_id=ros_domain,
                  progress=lambda tick, ticks: reports.append(tick))
    assert reports and 0 < reports[-1] < 30_000 and reports == sorted(reports)
