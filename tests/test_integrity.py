"""
Check that a result is never silently wrong.

Settings take effect or are refused, runs fail alike offline and through the graph, and loudly;
scenario files are read within limits.
"""
import os
import subprocess

from conftest import short, VENV_BIN
from cyl_control.cli import main as cli_main
from cyl_control.controller_node import ControllerNode
from cyl_control.controllers import make_controller
from cyl_control.engine import run_offline
from cyl_control.graph import isolated_context, run_graph
from cyl_sim.plant_node import PlantNode
from cyl_sim.safety import RunFailed, SafetyLimits
from cyl_sim.scenario import load_scenario, ScenarioError
import numpy as np
import pytest
from rclpy.parameter import Parameter


@pytest.fixture
def context(ros_domain):
    with isolated_context(ros_domain) as ctx:
        yield ctx


def test_plant_applies_watchdog_settings_set_at_run_time_and_refuses_bad_ones(context):
    node = PlantNode(context=context, parameter_overrides=[
        Parameter('autostart', value=False), Parameter('mode', value='free_running')])
    results = node.set_parameters([Parameter('command_timeout', value=0.5),
                                   Parameter('safe_action', value='gravity')])
    assert all(result.successful for result in results), [result.reason for result in results]
    assert node.stepper.command_timeout == 0.5 and node.stepper.safe_action == 'gravity'
    refused = node.set_parameters([Parameter('safe_action', value='explode')])[0]
    assert not refused.successful and 'one of' in refused.reason
    assert node.stepper.safe_action == 'gravity'
    node.destroy_node()


def test_read_only_parameters_refuse_a_set_at_run_time_with_the_reason(context):
    node = PlantNode(context=context, parameter_overrides=[Parameter('autostart', value=False)])
    for name, value in (('mode', 'free_running'), ('torque_limit', [1.0, 1.0, 1.0]),
                        ('duration', 1.0)):
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and 'read-only' in result.reason, (name, result.reason)
    assert node.stepper.mode == 'lockstep'
    node.destroy_node()


def test_controller_applies_desired_tolerance_set_at_run_time(context):
    node = ControllerNode('pid', context=context)
    result = node.set_parameters([Parameter('desired_tolerance', value=0.05)])[0]
    assert result.successful, result.reason
    assert node.desired.tolerance_ns == 50_000_000
    node.destroy_node()


def test_yaml_numbers_in_exponent_form_are_numbers(tmp_path):
    path = tmp_path / 'exp.yaml'
    path.write_text('control_period: 1e-3\nduration: 2E0\ntrue_mass_scale: 12e-1\n')
    scenario = load_scenario(path)
    assert scenario.period_ns == 1_000_000 and scenario.duration == 2.0
    assert scenario.config['true_mass_scale'] == 1.2


@pytest.mark.parametrize('text, refusal', [
    ('a: &x [1, 2]\nb: *x\n', 'alias'),
    ('nominal: ' + '{m3: ' * 60 + '1' + '}' * 60 + '\n', 'nested deeper'),
])
def test_scenario_files_with_aliases_or_deep_nesting_are_refused_in_one_line(tmp_path, text,
                                                                             refusal):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ScenarioError, match=refusal) as caught:
        load_scenario(path)
    assert '\n' not in str(caught.value)


def test_scenario_files_that_are_not_small_regular_files_are_refused(tmp_path):
    big = tmp_path / 'big.yaml'
    big.write_text('# ' + 'x' * (2 << 20) + '\n')
    with pytest.raises(ScenarioError, match='larger than'):
        load_scenario(big)
    link = tmp_path / 'zero.yaml'
    link.symlink_to('/dev/zero')
    with pytest.raises(ScenarioError, match='not a regular file'):
        load_scenario(link)


def test_offline_engine_fails_on_a_non_finite_or_out_of_box_state_as_the_plant_does(paper):
    far = load_scenario(paper.config | {'initial': {'q': [0.1, 1.0e300, 0.2], 'dq': [0, 0, 0]}})
    with pytest.raises(RunFailed, match='radial q2'):
        run_offline(short(far, 0.1), make_controller('pid', far))


def test_offline_and_graph_stop_with_the_same_failure(paper, ros_domain):
    scenario = short(paper, 2.0)
    limits = SafetyLimits(radial_range=(0.29, 0.31))
    with pytest.raises(RunFailed) as offline:
        run_offline(scenario, make_controller('pid', scenario), limits=limits)
    with pytest.raises(RunFailed) as graph:
        run_graph(scenario, 'pid', domain_id=ros_domain,
                  plant_parameters={'radial_range': [0.29, 0.31]})
    assert str(graph.value) == f'plant stopped: {offline.value}'


def test_cli_reports_a_failed_run_in_one_line_with_status_1(tmp_path):
    path = tmp_path / 'far.yaml'
    path.write_text('initial: {q: [0.1, 1.0e+300, 0.2]}\n')
    result = subprocess.run([str(VENV_BIN / 'cyl'), 'run', '--offline', '--controller', 'pid',
                             '--scenario', str(path), '--duration', '0.1'],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 1, result.stderr
    *progress, error = result.stderr.strip().splitlines()
    assert error.startswith('cyl: run failed: radial q2 = 1e+300 m left [-1, 2] m at t = 0.001')
    assert 'Traceback' not in result.stderr and progress == ['[1/1] pid']


@pytest.mark.parametrize('argv, need', [
    (['run', '--offline', '--controller', 'pid', '--duration', '1e9'],
     'a run of 1000000000001 ticks (1e+09 s)'),
    (['run', '--controller', 'pid', '--duration', '1e6'], 'a run of 1000000001 ticks (1e+06 s)'),
    (['paper', '--offline', '--duration', '1e8', '--out', 'never'],
     'a run of 100000000001 ticks (1e+08 s)'),
    (['sweep', '--samples', '10000000'], 'a sweep of 10000000 instances'),
])
def test_work_beyond_the_memory_budget_is_refused_before_it_starts(
        argv, need, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv('CYL_MEMORY_BUDGET', '8G')
    assert cli_main(argv) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith(f'cyl: error: {need} needs about ')
    assert error.endswith('above the budget of 8 GiB (set CYL_MEMORY_BUDGET to raise it)')
    assert list(tmp_path.iterdir()) == []          # nothing started, nothing written


def test_the_budget_is_the_environment_s_or_half_the_memory_and_workers_are_bounded(
        monkeypatch, capsys):
    monkeypatch.setenv('CYL_MEMORY_BUDGET', '1M')
    assert cli_main(['run', '--offline', '--controller', 'pid', '--duration', '1']) == 2
    assert 'above the budget of 1 MiB' in capsys.readouterr().err
    monkeypatch.setenv('CYL_MEMORY_BUDGET', 'lots')
    assert cli_main(['run', '--offline', '--controller', 'pid', '--duration', '0.01']) == 2
    refusal = "CYL_MEMORY_BUDGET must be a number of bytes with an optional K, M or G, got 'LOTS'"
    assert refusal in capsys.readouterr().err
    monkeypatch.delenv('CYL_MEMORY_BUDGET')
    assert cli_main(['run', '--offline', '--controller', 'pid', '--duration', '0.01']) == 0
    capsys.readouterr()
    assert cli_main(['sweep', '--workers', '300', '--duration', '0.01']) == 2
    assert 'cyl: error: --workers 300 exceeds the ' in capsys.readouterr().err


def test_substeps_beyond_a_thousand_are_refused(paper):
    with pytest.raises(ScenarioError, match='substeps'):
        load_scenario(paper.config | {'substeps': 100_000_000})


class NotANumberController:
    """A controller whose law went wrong: NaN torques."""

    def reset(self):
        pass

    def compute(self, t, q, dq, q_d, dq_d, ddq_d):
        return np.full(3, np.nan)


def test_a_non_finite_commanded_torque_fails_the_offline_run(paper):
    with pytest.raises(RunFailed, match='commanded torque at t = 0.000000 s: tau must be finite'):
        run_offline(short(paper, 0.1), NotANumberController())


@pytest.mark.parametrize('entry', ['node executable', 'replay'])
def test_every_entry_point_keeps_discovery_on_this_host_unless_told_otherwise(
        entry, monkeypatch, tmp_path):
    from cyl_msgs_util.node_support import run_node
    from cyl_msgs_util.player_node import replay

    monkeypatch.delenv('ROS_AUTOMATIC_DISCOVERY_RANGE', raising=False)
    if entry == 'node executable':
        assert run_node(PlantNode, ['--help']) == 0
    else:
        with pytest.raises(ValueError):     # no bag there: refused, after the default is set
            replay(tmp_path / 'no_bag')
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    assert run_node(PlantNode, ['--help']) == 0
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'


@pytest.mark.parametrize('arguments, refusal', [
    (['--params-file', '{missing}'],
     "failed to initialize rcl: Couldn't parse params file: '--params-file {missing}'. Error: "
     'Error opening YAML file'),
    (['--params-file', '{bad_yaml}'], "Couldn't parse params file: '--params-file {bad_yaml}'"),
    (['--params-file', '{wrong_type}'],
     "parameter duration: Trying to set parameter 'duration' to 'abc' of type 'STRING', "
     "expecting type 'DOUBLE'"),
    (['-p', 'duration:=[1'], "Couldn't parse parameter override rule: '-p duration:=[1'"),
])
def test_node_arguments_rcl_or_the_schema_refuse_end_in_one_line_and_status_2(
        arguments, refusal, ros_domain, tmp_path, capfd):
    from cyl_msgs_util.node_support import run_node

    files = {name: tmp_path / f'{name}.yaml' for name in ('missing', 'bad_yaml', 'wrong_type')}
    files['bad_yaml'].write_text('plant:\n  ros__parameters:\n    duration: [1\n')
    files['wrong_type'].write_text('plant:\n  ros__parameters:\n    duration: abc\n')
    arguments = [argument.format(**files) for argument in arguments]
    assert run_node(PlantNode, ['--ros-args', *arguments]) == 2
    err = capfd.readouterr().err
    assert 'Traceback' not in err
    assert err.splitlines()[-1].startswith('PlantNode: error: ')
    assert refusal.format(**files) in err.splitlines()[-1]


def test_a_missing_params_file_through_ros2_run_is_one_line_and_status_2(ros_domain, tmp_path):
    result = subprocess.run([str(VENV_BIN / 'ros2'), 'run', 'cyl_sim', 'plant', '--ros-args',
                             '--params-file', str(tmp_path / 'missing.yaml')],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and 'Traceback' not in result.stderr
    assert result.stderr.splitlines()[-1].startswith(
        "PlantNode: error: failed to initialize rcl: Couldn't parse params file")


def test_the_recorder_refuses_a_topic_name_that_is_not_one_before_creating_the_bag(
        ros_domain, tmp_path, capfd):
    from cyl_msgs_util.node_support import run_node
    from cyl_msgs_util.recorder_node import RecorderNode

    arguments = ['-p', "topics:=['/clock', 'bad topic!']", '-p', f'output:={tmp_path / "bag"}']
    assert run_node(RecorderNode, ['--ros-args', *arguments]) == 2
    assert capfd.readouterr().err.splitlines()[-1].startswith(
        "RecorderNode: error: parameter topics: 'bad topic!' is not a valid topic name: failed to "
        'resolve name: topic name must not contain characters other than alphanumerics'
    )
    assert not (tmp_path / 'bag').exists()
