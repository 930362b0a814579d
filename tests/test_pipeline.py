"""
Tests of recorded runs end to end.

Graph + recorder -> bag -> analysis equals the offline engine; the paper job; CLI.
"""

import json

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
    for run in data['runs']:
        assert (out / run['bag'] / 'metadata.yaml').is_file() and not run['bag'].startswith('/')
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
