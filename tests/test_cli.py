"""The ``cyl`` command line, offline: metrics.json schema, table, one-line errors with status 2."""

import json
import subprocess
import sys

from cyl_control.cli import main
from cyl_control.metrics import METRIC_KEYS
import pytest


RUN_KEYS = {'name', 'controller', 'mode', 'k', 'c', 'scenario', 'uncertain', 'bag'} | set(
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


def test_paper_offline_runs_the_series(tmp_path, capsys):
    assert main(['paper', '--offline', '--duration', '0.5', '--out', str(tmp_path)]) == 0
    runs = json.loads((tmp_path / 'metrics.json').read_text())['runs']
    names = [run['name'] for run in runs]
    assert names[-4:] == ['robust', 'pid', 'fopid', 'adaptive_optimal']
    assert {'robust_sign', 'robust_linear', 'nominal_k0.5', 'uncertain_k2'} <= set(names)
    assert not next(r for r in runs if r['name'] == 'nominal_k1')['uncertain']
    assert capsys.readouterr().out.count('\n') >= len(runs) + 2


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
