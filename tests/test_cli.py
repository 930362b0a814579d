"""The ``cyl`` command line, offline: metrics.json schema, table, one-line errors with status 2."""

import json
import subprocess
import sys

from cyl_control.cli import main
from cyl_control.controllers import make_controller
from cyl_control.engine import run_offline
from cyl_control.metrics import METRIC_KEYS
from cyl_msgs_util.bag_writer import BagWriter
from cyl_sim.safety import SafetyLimits
from cyl_sim.scenario import load_scenario
import numpy as np
import pytest


RUN_KEYS = {
    'name', 'controller', 'mode', 'k', 'c', 'scenario', 'uncertain', 'torque_limit', 'bag'
} | set(
    METRIC_KEYS
)


def test_run_offline_writes_metrics(tmp_path, capsys):
    assert (
        main(
            [
                'run',
                '--offline',
                '--controller',
                'robust',
                '--mode',
                'sign',
                '--duration',
                '1',
                '--out',
                str(tmp_path),
            ]
        )
        == 0
    )
    data = json.loads((tmp_path / 'metrics.json').read_text())
    assert data['scenario']['name'] == 'paper' and data['scenario']['duration'] == 1.0
    (run,) = data['runs']
    assert set(run) == RUN_KEYS
    assert (
        run['controller'] == 'robust'
        and run['mode'] == 'sign'
        and run['bag'] is None
        and run['uncertain']
    )
    assert 'robust' in capsys.readouterr().out


def test_run_says_when_the_plant_clamped_the_command(tmp_path, capsys):
    base = ['run', '--offline', '--duration', '1', '--out', str(tmp_path)]
    assert main([*base, '--controller', 'robust', '--mode', 'sign', '--param', 'k=1.5']) == 0
    scenario = load_scenario({'duration': 1.0})
    record = run_offline(scenario, make_controller('robust', scenario, mode='sign', k=1.5))
    over = np.abs(record.tau[:-1, 1]) > SafetyLimits().torque_limit[1]  # tau_2 only
    assert over.sum() > 0
    notice = (f'robust: the plant clamped the command to its torque limit in {over.sum()} of '
              f'1000 periods (joint 2 peak |tau| {np.abs(record.tau[:-1, 1]).max():.4g} > 500)')
    assert notice in capsys.readouterr().err
    assert main([*base, '--controller', 'pid']) == 0
    assert 'clamped' not in capsys.readouterr().err


def test_paper_offline_runs_the_series_and_the_fair_comparison(tmp_path, capsys):
    assert main(['paper', '--offline', '--duration', '0.5', '--out', str(tmp_path)]) == 0
    runs = json.loads((tmp_path / 'metrics.json').read_text())['runs']
    names = [run['name'] for run in runs]
    assert names[-4:] == ['robust', 'pid', 'fopid', 'adaptive_optimal']
    assert {'robust_sign', 'robust_linear', 'nominal_k0.5', 'uncertain_k2'} <= set(names)
    assert not next(r for r in runs if r['name'] == 'nominal_k1')['uncertain']
    assert capsys.readouterr().out.count('\n') >= len(runs) + 2
    # the fair comparison: computed torque at matched gains and at the robust run's peak torque
    data = json.loads((tmp_path / 'metrics.json').read_text())
    robust = next(r for r in data['runs'] if r['name'] == 'robust')
    matched, budget = data['fair_comparison']
    assert (matched['name'], budget['name']) == ('computed_torque', 'computed_torque_budget')
    assert matched['gain_factor'] == 1.0 and matched['kp'] == pytest.approx(15 * matched['kd'])
    tightest = max(p / b for p, b in zip(budget['peak_torque'], robust['peak_torque']))
    assert 1.0 - 1e-3 <= tightest <= 1.0 and budget['gain_factor'] > 1.0
    report = (tmp_path / 'report.md').read_text()
    assert '## Fair comparison (not in the paper)' in report
    assert '(fair_error_norm.png)' in report and (tmp_path / 'fair_error_norm.png').is_file()
    assert {'robust', 'robust_sign', 'computed_torque'} <= set(data['stability'])
    assert 'pid' not in data['stability'] and '## Stability (Eq. 26), measured' in report
    assert (tmp_path / 'stability_lyapunov.png').is_file()


@pytest.mark.parametrize(
    'argv, message',
    [
        (
            ['run', '--offline', '--controller', 'pid', '--param', 'kp=-1'],
            'parameter kp must be >= 0.0',
        ),
        (
            ['run', '--offline', '--controller', 'pid', '--mode', 'sign'],
            '--mode applies to the robust controller',
        ),
        (
            ['run', '--offline', '--controller', 'robust', '--scenario', 'nope.yaml'],
            'cannot read scenario file',
        ),
        (
            ['run', '--offline', '--controller', 'robust', '--duration', '-2'],
            "'duration' must be positive",
        ),
    ],
)
def test_bad_input_is_one_line_and_status_2(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and err[0].startswith('cyl: error:')


def test_help_and_bad_choice_through_the_executable():
    for argv in (['--help'], ['run', '--help'], ['paper', '--help']):
        result = subprocess.run(
            [sys.executable, '-m', 'cyl_control.cli', *argv], capture_output=True, text=True
        )
        assert result.returncode == 0 and 'usage: cyl' in result.stdout
    result = subprocess.run(
        [sys.executable, '-m', 'cyl_control.cli', 'run', '--controller', 'lqr'],
        capture_output=True,
        text=True,
    )
    assert (
        result.returncode == 2
        and "invalid choice: 'lqr'" in result.stderr
        and 'Traceback' not in result.stderr
    )


def test_core_imports_no_rclpy():
    code = (
        'import sys, cyl_sim.model, cyl_sim.integrator, cyl_sim.scenario, cyl_sim.trajectories, '
        'cyl_control.controllers, cyl_control.engine, cyl_control.metrics, '
        'cyl_control.experiments, cyl_control.cli; assert "rclpy" not in sys.modules, "rclpy '
        'imported"'
    )
    assert subprocess.run([sys.executable, '-c', code]).returncode == 0


def test_run_through_the_graph_equals_offline(tmp_path, ros_domain, capfd):
    # capfd: rclpy's EventsExecutor needs a real stderr file descriptor
    argv = ['run', '--controller', 'fopid', '--duration', '0.3']
    assert main(argv + ['--out', str(tmp_path / 'graph')]) == 0
    assert main(argv + ['--offline', '--out', str(tmp_path / 'offline')]) == 0
    graph, offline = (
        json.loads((tmp_path / kind / 'metrics.json').read_text())['runs'][0]
        for kind in ('graph', 'offline')
    )
    assert graph == offline


@pytest.mark.parametrize(
    'text, message',
    [
        (
            'true_mass_scale: heavy\n',
            "scenario key 'true_mass_scale' must be a number, got 'heavy'",
        ),
        ('nominal: {m4: 1.0}\n', "unknown scenario key 'nominal.m4'; allowed: J13, g, m2, m3"),
    ],
)
def test_bad_scenario_file_through_the_executable(tmp_path, text, message):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    result = subprocess.run(
        [
            sys.executable,
            '-m',
            'cyl_control.cli',
            'run',
            '--offline',
            '--controller',
            'pid',
            '--scenario',
            str(path),
        ],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 2 and result.stderr.strip() == f'cyl: error: {message}'


def _bag(path):
    """Return a bag directory of one /clock message at ``path``."""
    with BagWriter(path) as writer:
        writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        writer.write('/clock', b'\x00\x01\x00\x00' + bytes(8), 0)
    return path


def _one_line(capfd) -> str:
    err = capfd.readouterr().err
    assert err.count('\n') == 1 and 'Traceback' not in err, err
    return err.strip()


def test_metadata_yaml_that_is_not_rosbag2_s_is_refused_in_one_line(tmp_path, ros_domain, capfd):
    bag = _bag(tmp_path / 'bag')
    (bag / 'metadata.yaml').write_text('foo: 1\n')
    refusal = f'{bag}/metadata.yaml: not rosbag2 metadata (no rosbag2_bagfile_information mapping)'
    assert main(['analyze', str(bag), '--out', str(tmp_path / 'out')]) == 2
    assert _one_line(capfd) == f'cyl: error: {refusal}'
    assert main(['replay', str(bag)]) == 2
    assert _one_line(capfd) == f'cyl: error: parameter bag: {refusal}'


def test_replay_refuses_a_topic_name_that_is_not_one(tmp_path, ros_domain, capfd):
    assert main(['replay', str(_bag(tmp_path / 'bag')), '--topics', 'bad topic!']) == 2
    assert _one_line(capfd).startswith(
        "cyl: error: parameter topics: 'bad topic!' is not a valid topic name: failed to resolve "
        'name: topic name must not contain characters other than alphanumerics'
    )


@pytest.mark.parametrize('argv, refusal', [
    (['run', '--offline', '--controller', 'pid', '--out', '/proc/x'], 'cannot write to --out'),
    (['run', '--controller', 'pid', '--out', '/proc/x'], 'cannot write to --out /proc/x'),
    (['paper', '--offline', '--out', '/proc/self'], 'cannot write to --out /proc/self'),
    (['paper', '--out', '{file}'], '--out {file} is not a directory'),
    (['paper', '--offline', '--out', '{file}/sub'], 'cannot write to --out {file}/sub'),
    (['sweep', '--out', '/proc/x'], 'cannot write to --out /proc/x'),
    (['analyze', '{bag}', '--out', '/proc/x'], 'cannot write to --out /proc/x'),
])
def test_an_output_that_cannot_be_written_is_refused_before_any_work(
        argv, refusal, tmp_path, capfd):
    names = {'file': tmp_path / 'a_file', 'bag': _bag(tmp_path / 'bag')}
    names['file'].write_text('')
    assert main([arg.format(**names) for arg in argv]) == 2
    assert _one_line(capfd).startswith(f'cyl: error: {refusal.format(**names)}')  # no run began


def test_a_run_to_a_non_finite_state_fails_in_one_line(tmp_path, capfd):
    path = tmp_path / 'huge.yaml'
    path.write_text('disturbances: {external: {amplitude: [1.0e+300, 10, 10]}}\n')
    argv = ['run', '--offline', '--controller', 'robust', '--scenario', str(path)]
    assert main(argv + ['--duration', '0.1']) == 1
    assert capfd.readouterr().err.splitlines()[-1] == (
        'cyl: run failed: plant state became non-finite at t = 0.000000 s'
    )


@pytest.mark.parametrize('domain, refusal', [
    ('abc', 'failed to initialize rcl: ROS_DOMAIN_ID is not an integral number'),
    ('300', 'ROS domain 300 is above 232, where Fast DDS has no ports'),
])
def test_a_domain_rcl_refuses_is_one_line(domain, refusal, monkeypatch, capfd):
    monkeypatch.setenv('ROS_DOMAIN_ID', domain)
    assert main(['run', '--controller', 'pid', '--duration', '0.05']) == 2
    err = capfd.readouterr().err
    assert err.splitlines() == ['[1/1] pid', f'cyl: error: {refusal}']
