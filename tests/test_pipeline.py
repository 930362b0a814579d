"""
Tests of recorded runs end to end.

Graph + recorder -> bag -> analysis equals the offline engine; the paper job; CLI.
"""

import json
import resource
import signal
import subprocess
import time

from conftest import NodeProcess, VENV_BIN
from cyl_control.analysis import read_record
from cyl_control.cli import main
from cyl_control.controllers import make_controller
from cyl_control.engine import run_offline
from cyl_control.experiments import PAPER_SERIES, RunSpec
from cyl_control.pipeline import run_spec_recorded
from cyl_msgs_util.bag_reader import bag_info
import numpy as np
import pytest


@pytest.mark.parametrize(
    'spec',
    [RunSpec('sign', 'robust', 'paper', {'mode': 'sign'}), RunSpec('fopid', 'fopid', 'paper', {})],
    ids=lambda s: s.name,
)
def test_analysis_of_a_recorded_run_equals_the_offline_engine(tmp_path, ros_domain, spec):
    record, row = run_spec_recorded(spec, tmp_path / 'bag', {'duration': 0.5})
    scenario, _ = spec.build({'duration': 0.5})
    offline = run_offline(scenario, make_controller(spec.controller, scenario, **spec.overrides))
    for name in ('time', 'q', 'dq', 'q_d', 'dq_d', 'ddq_d', 'tau'):
        assert np.array_equal(getattr(record, name), getattr(offline, name)), name
    assert {k: row[k] for k in offline.metrics()} == offline.metrics()
    info = bag_info(tmp_path / 'bag')
    assert info['topics']['/joint_states']['message_count'] >= 501
    assert info['topics']['/clock']['message_count'] >= 501


def test_paper_job_writes_bags_figures_metrics_and_report(tmp_path, ros_domain, capfd):
    # capfd, not capsys: rclpy's EventsExecutor enables faulthandler, which needs a real stderr
    # file descriptor
    out = tmp_path / 'paper'
    assert main(['paper', '--duration', '0.3', '--out', str(out)]) == 0
    data = json.loads((out / 'metrics.json').read_text())
    assert [run['name'] for run in data['runs']] == [spec.name for spec in PAPER_SERIES]
    assert [run['name'] for run in data['fair_comparison']] == [
        'computed_torque', 'computed_torque_budget'
    ]
    for run in data['runs'] + data['fair_comparison']:
        assert (out / run['bag'] / 'metadata.yaml').is_file() and not run['bag'].startswith('/')
        assert run['incomplete'] is None
    assert not (out / 'partial').exists()
    figures = sorted(p.name for p in out.glob('fig*.png'))
    assert (
        len(figures) == 10 and figures[0].startswith('fig01_') and figures[-1].startswith('fig10_')
    )
    report = (out / 'report.md').read_text()
    assert '## Comparison' in report and all(
        name in report for name in ('pid', 'fopid', 'adaptive_optimal')
    )
    assert 'adaptive_optimal' in capfd.readouterr().out

    analysis = tmp_path / 'analysis'
    bags = [str(out / run['bag']) for run in data['runs'][-2:]]
    assert main(['analyze', *bags, '--out', str(analysis)]) == 0
    rows = json.loads((analysis / 'metrics.json').read_text())['runs']
    for row, expected in zip(rows, data['runs'][-2:]):  # the bags say what each run was
        assert {k: v for k, v in row.items() if k != 'bag'} == {
            k: v for k, v in expected.items() if k != 'bag'
        }
    assert len(list(analysis.glob('*.png'))) == 6


def test_analyze_and_replay_refuse_a_missing_bag(tmp_path, capsys):
    assert main(['analyze', str(tmp_path / 'nope'), '--out', str(tmp_path / 'a')]) == 2
    assert 'no bag at' in capsys.readouterr().err
    assert main(['replay', str(tmp_path / 'nope'), '--rate', '0']) == 2
    assert '--rate must be positive' in capsys.readouterr().err


def cyl_process(tmp_path, *arguments, **popen_options):
    """Start ``cyl`` with its output in a file (returned with the process)."""
    log = tmp_path / f'cyl-{time.monotonic_ns()}.log'
    with open(log, 'w') as stream:
        process = subprocess.Popen(
            [str(VENV_BIN / 'cyl'), *arguments],
            stdout=stream,
            stderr=subprocess.STDOUT,
            text=True,
            cwd=tmp_path,
            **popen_options,
        )
    return process, log


def test_a_recorder_write_error_fails_the_paper_job_in_one_line(tmp_path, ros_domain):
    limit = 64 * 1024  # bytes per file (RLIMIT_FSIZE): the first bag does not fit

    def limit_file_size():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    process, log = cyl_process(
        tmp_path, 'paper', '--duration', '3', '--out', 'out', preexec_fn=limit_file_size
    )
    assert process.wait(timeout=300) == 1, log.read_text()
    last = log.read_text().strip().splitlines()[-1]
    assert last.startswith('cyl: run failed: recorder failed: cannot write bag out/partial/')
    assert 'Traceback' not in log.read_text()
    assert not (tmp_path / 'out' / 'bags').exists()  # no bag in place, no metrics
    assert not (tmp_path / 'out' / 'metrics.json').exists()


def test_an_interrupted_paper_job_leaves_no_whole_bag_and_a_rerun_completes(
    tmp_path, ros_domain, capfd
):
    out = tmp_path / 'out'
    process, log = cyl_process(tmp_path, 'paper', '--duration', '0.3', '--out', 'out')
    deadline = time.monotonic() + 120
    while len(list((out / 'bags').glob('*'))) < 2 and process.poll() is None:
        assert time.monotonic() < deadline, log.read_text()
        time.sleep(0.05)
    process.send_signal(signal.SIGINT)  # during the third run (or the close of the second)
    assert process.wait(timeout=60) == 130, log.read_text()
    placed = sorted(path.name for path in (out / 'bags').iterdir())
    names = [spec.name for spec in PAPER_SERIES]
    assert placed == sorted(names[: len(placed)]) and len(placed) < len(names)
    assert not (out / 'metrics.json').exists()

    assert main(['paper', '--duration', '0.3', '--out', str(out)]) == 0  # over the old bags
    capfd.readouterr()
    data = json.loads((out / 'metrics.json').read_text())
    assert [run['name'] for run in data['runs']] == names
    fair = [run['name'] for run in data['fair_comparison']]
    assert sorted(path.name for path in (out / 'bags').iterdir()) == sorted(names + fair)
    assert not (out / 'partial').exists()
    assert all(run['incomplete'] is None for run in data['runs'])


def record_the_readme_recipe(tmp_path, wait_for_subscribers: int):
    """
    Run the README's recipe: recorder, controller, trajectory, then the plant, as processes.

    The plant waits for ``wait_for_subscribers`` on /joint_states; the run is 1 s. Return the bag
    and the processes' logs.
    """
    params = tmp_path / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n    duration: 1.0\n')
    args = ['--ros-args', '--params-file', str(params)]
    bag, wait = tmp_path / 'bag', 'wait_for_subscribers'
    recorder = NodeProcess(
        tmp_path, 'cyl_msgs_util', 'recorder', *args, '-p', f'output:={bag}',
        '-p', 'match_timeout:=30.0',
    )
    others = [
        NodeProcess(tmp_path, 'cyl_control', 'robust_controller', *args),
        NodeProcess(tmp_path, 'cyl_sim', 'trajectory', *args),
        NodeProcess(tmp_path, 'cyl_sim', 'plant', *args, '-p', f'{wait}:={wait_for_subscribers}'),
    ]
    processes = [recorder, *others]
    try:
        others[-1].process.wait(timeout=120)
        recorder.stop(timeout=30)  # SIGINT: the recorder finalises the bag
    finally:
        for process in processes:
            process.stop()
    logs = ''.join(process.output() for process in processes)
    assert others[-1].process.returncode == 0 and recorder.process.returncode == 0, logs
    return bag, logs


def test_the_readme_recipe_with_a_recorder_records_the_whole_run(tmp_path, ros_domain):
    bag, logs = record_the_readme_recipe(tmp_path, wait_for_subscribers=3)
    record, problems = read_record(bag)
    assert problems == [], logs
    assert len(record.time) == 1001 and record.time[0] == 0.0 and record.time[-1] == 1.0


def test_cyl_run_processes_gives_the_composed_run_s_numbers(tmp_path, ros_domain, capfd):
    arguments = ['run', '--controller', 'robust', '--mode', 'sign', '--param', 'k=1.5',
                 '--duration', '1']
    assert main([*arguments, '--out', str(tmp_path / 'composed')]) == 0
    assert main([*arguments, '--processes', '--out', str(tmp_path / 'processes')]) == 0
    table = capfd.readouterr().out.split('wrote')
    assert table[0] == table[1].split('\n', 1)[1]  # the same table printed
    composed, processes = (
        json.loads((tmp_path / run / 'metrics.json').read_text())['runs'][0]
        for run in ('composed', 'processes')
    )
    assert processes.pop('bag') == str(tmp_path / 'processes' / 'bag')
    assert processes.pop('incomplete') is None
    assert processes == {k: v for k, v in composed.items() if k != 'bag'}
    logs = sorted(path.name for path in (tmp_path / 'processes' / 'logs').iterdir())
    assert logs == ['parameters.yaml', 'plant.log', 'recorder.log', 'robust_controller.log',
                    'trajectory.log']


def test_cyl_run_processes_names_the_process_that_failed(tmp_path, ros_domain, capfd):
    pushed_out = tmp_path / 'pushed_out.yaml'  # T_d drives the arm out of its workspace
    pushed_out.write_text('disturbances:\n  external:\n    amplitude: [0.0, 5000.0, 0.0]\n')
    assert main(['run', '--processes', '--controller', 'pid', '--scenario', str(pushed_out),
                 '--out', str(tmp_path / 'out')]) == 1
    error = capfd.readouterr().err.splitlines()[-1]
    assert error.startswith('cyl: run failed: plant exited with 1: ') and 'left [-1, 2] m' in error
    assert error.endswith(f'(log {tmp_path / "out" / "logs" / "plant.log"})')
