"""
Tests of fault injection through the nodes.

Bounds, a silent controller, bad states, a killed controller — each with its exact effect (the
stepping policy's own cases, ROS-free, are in test_stepping).
"""

import signal
import subprocess
import time

from conftest import NodeProcess, VENV_BIN, wire_cdr
from cyl_control.controller_node import ControllerNode
from cyl_control.graph import isolated_context
from cyl_msgs_util import qos
from cyl_msgs_util.conversions import joint_state_msg, ns_to_time
from cyl_sim.plant_node import PlantNode
from cyl_sim.scenario import load_scenario
from cyl_sim.stepping import hold_torque
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
import rclpy
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState


NAMES = ['joint1', 'joint2', 'joint3']


@pytest.fixture
def context(ros_domain):
    with isolated_context(ros_domain) as ctx:
        yield ctx


def plant_node(context, **parameters):
    node = PlantNode(
        context=context,
        parameter_overrides=[Parameter('autostart', value=False)]
        + [Parameter(k, value=v) for k, v in parameters.items()],
    )
    node.start()
    return node


def command(stamp_ns, effort, names=NAMES):
    """Return a serialized command, as the plant's raw subscription receives it."""
    msg = JointState(name=list(names), effort=[float(v) for v in effort])
    msg.header.stamp = ns_to_time(stamp_ns)
    return wire_cdr(msg)


def test_leaving_the_workspace_ends_the_run_with_the_last_state(context):
    node = plant_node(context, radial_range=[0.29, 0.31])
    published = []
    node.state_publisher.publish = lambda data: published.append(
        deserialize_message(data, JointState))
    while not node.finished.done() and node.plant.tick < 5000:
        node.on_command(command(node.plant.time_ns, [0.0, 200.0, 11.77]))
    assert (
        node.finished.done()
        and node.finished.result() == 1
        and 'radial q2' in node.failure
        and 'left [0.29, 0.31]' in node.failure
    )
    assert (
        published[-1].header.stamp.sec * 10**9 + published[-1].header.stamp.nanosec
        == node.plant.time_ns
    )
    assert published[-1].position[1] > 0.31
    tick = node.plant.tick
    node.on_command(command(node.plant.time_ns, [0.0, 0.0, 0.0]))
    assert node.plant.tick == tick  # nothing is integrated after the stop
    node.destroy_node()


def test_a_controller_that_never_answers_stops_the_lockstep_plant_with_status_1(ros_domain):
    started = time.monotonic()
    result = subprocess.run(
        [
            str(VENV_BIN / 'ros2'),
            'run',
            'cyl_sim',
            'plant',
            '--ros-args',
            '-p',
            'lockstep_timeout:=1.0',
            '-p',
            'wait_for_subscribers:=0',
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 1
    output = result.stderr + result.stdout
    assert 'no command answered the state at t = 0 s within 1 s' in output
    assert 'commands refused in the run: none' in output
    assert time.monotonic() - started < 30


class Spy:

    def __init__(self):
        self.messages = []

    def publish(self, msg):
        self.messages.append(msg)


def test_controller_refuses_bad_states_and_missing_desired_with_a_diagnostic(context):
    node = ControllerNode('robust', context=context)
    node.publisher, node.diagnostics.publisher = Spy(), Spy()
    node.on_state(joint_state_msg(0, [0.1, float('nan'), 0.2], [0, 0, 0]))
    bad_names = joint_state_msg(0, [0.1, 0.3, 0.2], [0, 0, 0])
    bad_names.name = ['a', 'b', 'c']
    node.on_state(bad_names)
    node.on_state(joint_state_msg(0, [0.1, 0.3, 0.2], [0, 0, 0]))  # no desired received yet
    assert node.publisher.messages == []
    texts = [array.status[0].message for array in node.diagnostics.publisher.messages]
    assert len(texts) == 3 and 'must be 3 finite numbers' in texts[0] and 'joint names' in texts[1]
    assert 'no desired within 0.01 s of t = 0 s' in texts[2]
    assert all(array.status[0].level == b'\x01' for array in node.diagnostics.publisher.messages)
    node.destroy_node()


def test_controller_uses_a_recent_desired_but_not_an_old_one(context):
    from cyl_msgs_util.conversions import desired_window_msg

    node = ControllerNode('pid', context=context)
    node.publisher, node.diagnostics.publisher = Spy(), Spy()
    sample = node.scenario.trajectory.sample
    node.on_desired(desired_window_msg(0, 1_000_000, [sample(0.0)]))
    node.on_state(
        joint_state_msg(5_000_000, [0.1, 0.3, 0.2], [0, 0, 0])
    )  # 5 ms after the desired: used
    node.on_state(joint_state_msg(50_000_000, [0.1, 0.3, 0.2], [0, 0, 0]))  # 50 ms: too old
    assert len(node.publisher.messages) == 1 and len(node.diagnostics.publisher.messages) == 1
    node.destroy_node()


def stamp_ns(msg):
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def test_watchdog_acts_within_its_timeout_when_the_controller_is_killed_and_tracking_resumes(
    tmp_path, ros_domain
):
    params = tmp_path / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n    duration: 8.0\n')
    args = ['--ros-args', '--params-file', str(params)]
    processes = [
        NodeProcess(tmp_path, 'cyl_sim', 'trajectory', *args),
        NodeProcess(tmp_path, 'cyl_control', 'robust_controller', *args),
    ]
    states, commands, diagnostics = [], [], []
    try:
        with isolated_context(ros_domain) as context:
            node = rclpy.create_node('observer', context=context)
            command_subscription = node.create_subscription(
                JointState, qos.JOINT_COMMANDS, commands.append, qos.CONTROL_QOS
            )
            node.create_subscription(JointState, qos.JOINT_STATES, states.append, qos.CONTROL_QOS)
            node.create_subscription(DiagnosticArray, qos.DIAGNOSTICS, diagnostics.append, 100)
            executor = EventsExecutor(context=context)
            executor.add_node(node)

            def spin_until(condition, timeout=30.0):
                deadline = time.monotonic() + timeout
                while not condition():
                    assert time.monotonic() < deadline, ''.join(
                        process.output() for process in processes
                    )
                    executor.spin_once(timeout_sec=0.01)

            spin_until(lambda: command_subscription.get_publisher_count() > 0)
            # the default safe action (hold) and workspace box: the run must survive the outage
            plant = NodeProcess(tmp_path, 'cyl_sim', 'plant', *args, '-p', 'mode:=free_running',
                                '-p', 'wait_for_subscribers:=3', '-p', 'command_timeout:=0.05')
            processes.append(plant)
            # kill once past 1.5 s while the controller answers: one that waited for a late
            # /desired window has tripped the watchdog already (seen once), and the kill must
            # start an outage of its own
            spin_until(lambda: states and stamp_ns(states[-1]) >= 1_500_000_000 and commands
                       and stamp_ns(commands[-1]) >= stamp_ns(states[-1]) - 10_000_000)
            processes[1].process.send_signal(signal.SIGKILL)
            processes[1].process.wait()
            killed_ns = stamp_ns(states[-1])

            def watchdog_reports():
                return [
                    {v.key: v.value for v in status.values}
                    for array in diagnostics
                    for status in array.status
                    if status.message == 'watchdog: no valid command, hold torque'
                    and int({v.key: v.value for v in status.values}['time_ns']) > killed_ns
                ]

            spin_until(watchdog_reports)
            processes[1] = NodeProcess(tmp_path, 'cyl_control', 'robust_controller', *args)
            spin_until(lambda: plant.process.poll() is not None, timeout=60)
            # take what is still queued for this observer, up to the last state (t = 8 s)
            spin_until(lambda: stamp_ns(states[-1]) == 8_000_000_000)
            for _ in range(20):
                executor.spin_once(timeout_sec=0.01)
            executor.shutdown()
            node.destroy_node()
        assert plant.process.returncode == 0, plant.output()
    finally:
        for process in processes:
            process.stop()
    watchdog = watchdog_reports()[0]
    acted, last_command = int(watchdog['time_ns']), int(watchdog['last_command_ns'])
    # the plant's newest admitted command is the controller's last (the kill may cut the delivery
    # of that last one to the plant or to this observer: then the one before it)
    observed = max(stamp_ns(c) for c in commands if stamp_ns(c) <= acted)
    assert abs(observed - last_command) <= 1_000_000
    # the safe torque starts at the first tick past command_timeout (50 ms) after the newest
    # admitted command
    assert 50_000_000 < acted - last_command <= 51_000_000
    # the state after that tick shows the hold torque applied, about the position at that tick
    by_stamp = {stamp_ns(s): s for s in states}
    taken_over = by_stamp[acted]
    position, velocity = np.array(taken_over.position), np.array(taken_over.velocity)
    hold = hold_torque(load_scenario('paper').nominal, position, position, velocity)
    assert np.allclose(by_stamp[acted + 1_000_000].effort, hold, rtol=1e-12, atol=1e-12)
    messages = [status.message for array in diagnostics for status in array.status]
    assert any('commands resumed' in m for m in messages)
    resumed = sorted(stamp_ns(c) for c in commands if stamp_ns(c) > acted)  # restarted controller
    final = by_stamp[max(by_stamp)]
    t = stamp_ns(final) / 1e9
    q_d = np.array([0.5 * np.sin(t), 0.4 + 0.1 * np.sin(t), 0.3 + 0.1 * np.sin(t)])
    outage_error = max(
        np.linalg.norm(q_d_at(stamp_ns(s) / 1e9) - np.array(s.position))
        for s in states
        if 1.6e9 < stamp_ns(s) < resumed[0]
    )
    assert np.linalg.norm(q_d - np.array(final.position)) < 0.05 < outage_error


def q_d_at(t):
    return np.array([0.5 * np.sin(t), 0.4 + 0.1 * np.sin(t), 0.3 + 0.1 * np.sin(t)])


def test_sixty_seconds_free_running_at_1khz_with_the_recorder_loses_nothing(
    paper, ros_domain, tmp_path
):
    from conftest import short
    from cyl_control.graph import Graph
    from cyl_control.pipeline import recorder_factory
    from cyl_msgs_util.bag_reader import bag_info

    bag = tmp_path / 'bag'
    published = {qos.JOINT_STATES: 0, qos.JOINT_COMMANDS: 0, qos.CLOCK: 0, qos.DESIRED: 0}

    def counting(publisher):
        publish = publisher.publish

        def wrapper(msg):
            published[publisher.topic_name] += 1
            publish(msg)

        publisher.publish = wrapper

    with Graph(
        short(paper, 60.0),
        'robust',
        mode='free_running',
        domain_id=ros_domain,
        extra_nodes=[recorder_factory(bag)],
    ) as graph:
        trajectory = graph.trajectory
        for publisher in (
            graph.plant.state_publisher,
            graph.plant.clock_publisher,
            graph.controller.publisher,
        ):
            counting(publisher)
        # windows sent before counting
        published[qos.DESIRED] = trajectory.next_tick // trajectory.settings.window
        counting(trajectory.publisher)
        graph.start()
        graph.spin_until(lambda: False, timeout=300)
        for _ in range(100):
            graph.executor.spin_once(timeout_sec=0.01)
        assert graph.plant.finished.result() == 0 and graph.plant.plant.tick == 60_000
    counts = {topic: entry['message_count'] for topic, entry in bag_info(bag)['topics'].items()}
    assert counts == published
