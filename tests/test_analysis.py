"""
Tests of bag analysis and the report.

A recorded run reads back to the offline engine's record; figures and report.md.
"""

import copy
import dataclasses
import re
import subprocess
import sys
import warnings

from conftest import wire_cdr
from cyl_control import analysis, report
from cyl_control.analysis import analyze_bags, read_record, record_from_bag
from cyl_control.experiments import PAPER_SERIES, run_spec_offline
from cyl_control.report import paper_figures, run_figures, write_report
from cyl_msgs_util import qos
from cyl_msgs_util.bag_reader import TruncatedBagWarning
from cyl_msgs_util.bag_writer import BagWriter, DEFAULT_CHUNK_SIZE, OfferedQos
from cyl_msgs_util.conversions import desired_window_msg, joint_state_msg
from cyl_sim.scenario import load_scenario
from matplotlib.backends.backend_agg import FigureCanvasAgg
import numpy as np
import pytest


SHORT = {'duration': 1.0}
WINDOW = 200  # points per /desired message, as the trajectory node
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'
PAPER_FIGURE_FILES = {
    'fig01_tracking_sign.png',
    'fig02_torque_sign.png',
    'fig03_tracking_linear.png',
    'fig04_torque_linear.png',
    'fig05_tracking_nominal_k.png',
    'fig06_error_norm_nominal_k.png',
    'fig07_tracking_uncertain_k.png',
    'fig08_error_norm_uncertain_k.png',
    'fig09_tracking_comparison.png',
    'fig10_error_norm_comparison.png',
}
PERMUTATION = [2, 0, 1]  # message field i holds joint PERMUTATION[i]


@pytest.fixture(scope='module')
def paper_runs():
    """{name: (record, metrics row)} of the whole PAPER_SERIES, offline, 1 s each."""
    return {spec.name: run_spec_offline(spec, SHORT) for spec in PAPER_SERIES}


@pytest.fixture(scope='module')
def period_ns():
    return PAPER_SERIES[0].build(SHORT)[0].period_ns


def _permuted_state(msg):
    msg.name = [msg.name[j] for j in PERMUTATION]
    for field in ('position', 'velocity', 'effort'):
        values = list(getattr(msg, field))
        setattr(msg, field, [values[j] for j in PERMUTATION] if values else [])
    return msg


def _permuted_window(msg):
    msg.joint_names = [msg.joint_names[j] for j in PERMUTATION]
    for point in msg.points:
        for field in ('positions', 'velocities', 'accelerations'):
            values = list(getattr(point, field))
            setattr(point, field, [values[j] for j in PERMUTATION])
    return msg


def _window(record, period_ns, start):
    """
    Return the /desired message of ticks start .. start + WINDOW - 1.

    The message is as the trajectory node publishes it.
    """
    ticks = range(start, min(start + WINDOW, len(record.time)))
    return desired_window_msg(
        start * period_ns,
        period_ns,
        [(record.q_d[k], record.dq_d[k], record.ddq_d[k]) for k in ticks],
    )


def write_run_bag(
    path,
    record,
    period_ns,
    chunk_size=DEFAULT_CHUNK_SIZE,
    permute=False,
    skip_commands=(),
    applied=None,
):
    """
    Record ``record`` in a bag at ``path`` as the graph would.

    The bag holds state k (effort = torque applied before it), command k, and each /desired window
    when the clock reaches the middle of the previous one. ``applied`` overrides the torques
    applied over each period (default: the commands).
    """
    applied = record.tau if applied is None else applied
    state_msg, window_msg = (
        (_permuted_state, _permuted_window) if permute else (lambda m: m, lambda m: m)
    )
    with BagWriter(path, chunk_size=chunk_size) as writer:
        writer.add_topic(qos.JOINT_STATES, 'sensor_msgs/msg/JointState', OfferedQos(depth=100))
        writer.add_topic(qos.JOINT_COMMANDS, 'sensor_msgs/msg/JointState', OfferedQos(depth=100))
        writer.add_topic(
            qos.DESIRED,
            'trajectory_msgs/msg/JointTrajectory',
            OfferedQos(depth=4, durability='transient_local'),
        )
        next_window = 0
        for k in range(len(record.time)):
            stamp = k * period_ns
            while next_window < len(record.time) and k >= next_window - WINDOW // 2:
                window = window_msg(_window(record, period_ns, next_window))
                writer.write(qos.DESIRED, wire_cdr(window), stamp)
                next_window += WINDOW
            effort = applied[k - 1] if k else np.zeros(3)
            state = state_msg(joint_state_msg(stamp, record.q[k], record.dq[k], effort))
            writer.write(qos.JOINT_STATES, wire_cdr(state), stamp)
            if k not in skip_commands:
                command = state_msg(joint_state_msg(stamp, effort=record.tau[k]))
                writer.write(qos.JOINT_COMMANDS, wire_cdr(command), stamp + 1)
    return path


def _assert_records_equal(actual, expected):
    for name in ('time',) + expected.signal_names:
        np.testing.assert_array_equal(getattr(actual, name), getattr(expected, name), err_msg=name)


def _prefix(record, count):
    return type(record)(
        **{name: getattr(record, name)[:count] for name in ('time',) + record.signal_names}
    )


def _without_ticks(record, ticks):
    keep = np.setdiff1d(np.arange(len(record.time)), list(ticks))
    return type(record)(
        **{name: getattr(record, name)[keep] for name in ('time',) + record.signal_names}
    )


@pytest.fixture(scope='module')
def sign_bag(paper_runs, period_ns, tmp_path_factory):
    """Return the chattering robust_sign run recorded: (record, bag directory)."""
    record = paper_runs['robust_sign'][0]
    return record, write_run_bag(
        tmp_path_factory.mktemp('bags') / 'robust_sign', record, period_ns
    )


# --- record_from_bag
# ---------------------------------------------------------------------------------------------


def test_bag_reads_back_to_the_offline_record(sign_bag):
    record, path = sign_bag
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        from_directory = record_from_bag(path)
    _assert_records_equal(from_directory, record)
    assert from_directory.metrics() == record.metrics()
    _assert_records_equal(record_from_bag(path / 'robust_sign_0.mcap'), record)


def test_joint_names_in_another_order_are_mapped(paper_runs, period_ns, tmp_path):
    record = paper_runs['pid'][0]
    _assert_records_equal(
        record_from_bag(write_run_bag(tmp_path / 'pid', record, period_ns, permute=True)), record
    )


def test_missing_ticks_warn_and_the_rest_is_analysed(paper_runs, period_ns, tmp_path):
    record, lost = paper_runs['fopid'][0], range(300, 305)
    path = write_run_bag(tmp_path / 'fopid', record, period_ns, skip_commands=lost)
    with pytest.warns(UserWarning, match=r'5 ticks missing .*first gap after t = 0\.299 s'):
        analysed = record_from_bag(path)
    _assert_records_equal(analysed, _without_ticks(record, lost))


def test_truncated_bag_is_analysed_up_to_its_last_complete_chunk(sign_bag, period_ns, tmp_path):
    record, _ = sign_bag
    complete = (
        write_run_bag(tmp_path / 'complete', record, period_ns, chunk_size=16 * 1024)
        / 'complete_0.mcap'
    )
    data = complete.read_bytes()
    truncated = tmp_path / 'killed' / 'killed_0.mcap'
    truncated.parent.mkdir()
    truncated.write_bytes(data[: int(0.7 * len(data))])
    with pytest.warns(UserWarning) as caught:
        analysed, problems = read_record(truncated.parent)
    assert any(issubclass(warning.category, TruncatedBagWarning) for warning in caught)
    count = len(analysed.time)
    assert 0.5 * len(record.time) < count < 0.75 * len(record.time)
    _assert_records_equal(analysed, _prefix(record, count))
    last = (count - 1) * period_ns / 1e9
    assert problems[0] == 'the bag is truncated (was its recorder killed?): complete chunks only'
    assert re.fullmatch(
        rf"ends at t = {last:g} s, before the run's end \(its desired points reach t = "
        r'[0-9.]+ s\): at least [0-9]+ ticks missing',
        problems[1],
    )
    assert len(problems) == 2
    assert {str(warning.message) for warning in caught} >= {
        f'{truncated.parent}: {problem}' for problem in problems
    }


@pytest.mark.parametrize(
    'lost, problem',
    [
        (range(0, 280), r"starts at t = 0\.28 s, after the run's first tick \(t = 0\): 280 ticks "
         'missing'),
        (range(901, 1001), r"ends at t = 0\.9 s, before the run's end \(its desired points reach "
         r't = 1 s\): at least 100 ticks missing'),
    ],
    ids=['late start', 'early end'],
)
def test_a_bag_that_misses_the_start_or_the_end_warns_and_is_marked(
    paper_runs, period_ns, tmp_path, lost, problem
):
    record = paper_runs['pid'][0]
    path = write_run_bag(tmp_path / 'pid', record, period_ns, skip_commands=lost)
    with pytest.warns(analysis.IncompleteRecordingWarning, match=problem):
        (row,) = analyze_bags([path])
    assert re.fullmatch(problem, row['incomplete'])
    assert row['rms_error'] == _without_ticks(record, lost).metrics()['rms_error']


def test_torque_other_than_the_command_warns(paper_runs, period_ns, tmp_path):
    record = paper_runs['pid'][0]
    applied = record.tau.copy()
    applied[500] = applied[
        499
    ]  # a free-running plant held the previous command over [t_500, t_501)
    path = write_run_bag(tmp_path / 'held', record, period_ns, applied=applied)
    with pytest.warns(
        UserWarning, match=r'in 1 of 1000 periods the plant applied .* t = 0\.501 s'
    ):
        read = record_from_bag(path)
    np.testing.assert_array_equal(read.tau_applied[1:], applied[:-1])  # the states' effort
    _assert_records_equal(dataclasses.replace(read, tau_applied=record.tau_applied), record)


def test_bag_without_commands_is_refused(paper_runs, period_ns, tmp_path):
    record = paper_runs['pid'][0]
    path = write_run_bag(
        tmp_path / 'no_commands', record, period_ns, skip_commands=range(len(record.time))
    )
    with pytest.raises(ValueError, match='no tick has a state, a command and a desired'):
        record_from_bag(path)


def test_analyze_bags_rows(paper_runs, period_ns, sign_bag, tmp_path):
    pid_record = paper_runs['pid'][0]
    pid_bag = write_run_bag(tmp_path / 'pid_run', pid_record, period_ns)
    rows = analyze_bags([sign_bag[1], pid_bag])
    assert [(row['name'], row['bag']) for row in rows] == [
        ('robust_sign', str(sign_bag[1])),
        ('pid_run', str(pid_bag)),
    ]
    assert rows[1] == (
        dict.fromkeys(analysis.DESCRIPTION_KEYS)
        | {'name': 'pid_run', 'bag': str(pid_bag)}
        | pid_record.metrics()
        | {'incomplete': None}
    )  # a bag without custom_data does not say what the run was


def test_analysis_and_report_need_no_ros(sign_bag):
    code = (
        'import sys; from cyl_control import analysis, report; '
        f'analysis.record_from_bag({str(sign_bag[1])!r}); '
        'loaded = {"rclpy", "sensor_msgs", "trajectory_msgs", "builtin_interfaces"} & '
        'set(sys.modules); '
        'assert not loaded, loaded'
    )
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


# --- figures
# -----------------------------------------------------------------------------------------------------


def _assert_png(path):
    data = path.read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 10_000, path


def test_paper_figures_writes_the_ten_pngs(paper_runs, tmp_path):
    paths = paper_figures({name: record for name, (record, _) in paper_runs.items()}, tmp_path)
    assert {path.name for path in paths} == PAPER_FIGURE_FILES
    for path in paths:
        assert path.parent == tmp_path
        _assert_png(path)


def test_paper_figures_draws_only_figures_with_runs(paper_runs, tmp_path):
    paths = paper_figures({'pid': paper_runs['pid'][0]}, tmp_path)
    assert [path.name for path in paths] == [
        'fig09_tracking_comparison.png',
        'fig10_error_norm_comparison.png',
    ]


def test_run_figures(paper_runs, tmp_path):
    paths = run_figures(paper_runs['robust'][0], tmp_path / 'figures', 'robust')
    assert [path.name for path in paths] == [
        'robust_tracking.png',
        'robust_torque.png',
        'robust_error_norm.png',
    ]
    for path in paths:
        _assert_png(path)


def test_figure_legends_sit_clear_of_the_traces_and_q_d_lies_beneath(paper_runs):
    runs = {name: paper_runs[name][0] for name in report.COMPARISON_RUNS}
    for draw in report.FIGURE_KINDS.values():
        figure = draw(runs, 'title')
        renderer = FigureCanvasAgg(figure).get_renderer()
        (legend,) = figure.legends
        box = legend.get_window_extent(renderer)
        for axis in figure.axes:
            assert axis.get_legend() is None
            assert not box.overlaps(axis.get_window_extent(renderer))
    desired, *actual = report.tracking_figure(runs, 'title').axes[0].get_lines()
    assert desired.get_label() == 'desired $q_d$'
    assert all(line.get_zorder() > desired.get_zorder() for line in actual)
    assert all(line.get_linewidth() > desired.get_linewidth() for line in actual)


def test_torque_zoom_does_not_magnify_a_smooth_window(paper_runs):
    record = paper_runs['robust_linear'][0]
    zoom = report.torque_figure({'robust_linear': record}, 'title').axes
    for joint in range(3):
        low, high = np.percentile(record.tau[:, joint], [1, 99])
        limits = zoom[2 * joint + 1].get_ylim()
        assert limits[1] - limits[0] >= report.ZOOM_MIN_FRACTION * (high - low) * (1 - 1e-12)


def test_decimate_keeps_extremes_in_time_order():
    time = np.arange(10_001) * 1e-3
    chatter = np.where(np.arange(10_001) % 2, 1.0, -1.0) * (1 + time)
    kept_time, kept = report.decimate(time, chatter, 2000)
    assert len(kept) <= 2000 and np.all(np.diff(kept_time) > 0)
    assert kept.max() == chatter.max() and kept.min() == chatter.min()
    assert set(kept_time) <= set(time)


# --- report.md
# ---------------------------------------------------------------------------------------------------


@pytest.fixture(scope='module')
def paper_rows(paper_runs):
    return [row for _, row in paper_runs.values()]


def _comparison_cells(text, metric):
    line = next(line for line in text.splitlines() if line.startswith(f'| {metric} |'))
    return [cell.strip() for cell in line.strip('|').split('|')]


def _observation(text, start):
    return next(line for line in text.splitlines() if line.startswith(f'- {start}'))


def _rows_with(rows, **changes):
    """Return a deep copy of ``rows`` with ``changes`` {run name: {metric: value}} applied."""
    changed = copy.deepcopy(rows)
    for row in changed:
        row.update(changes.get(row['name'], {}))
    return changed


def test_report_has_scenario_metrics_and_linked_figures(paper_runs, paper_rows, tmp_path):
    figures = paper_figures(
        {name: record for name, (record, _) in paper_runs.items()}, tmp_path / 'figures'
    )
    scenario = PAPER_SERIES[0].build(SHORT)[0].config
    text = write_report(tmp_path, scenario, paper_rows, figures).read_text()
    assert '| run length [s] | 1 |' in text and '| scenario | paper |' in text
    for row in paper_rows:
        name = re.escape(row['name'])  # alone, or one of the names of a run listed once
        assert re.search(rf'\| [^|]*\b{name}\b[^|]* \| {row["rms_error"]:.4g} \|', text)
    links = re.findall(r'!\[[^]]*\]\(([^)]+)\)', text)
    assert len(links) == 10 and all(
        link.startswith('figures/') and (tmp_path / link).is_file() for link in links
    )


def test_report_names_the_best_controller_of_the_rows(paper_rows, tmp_path):
    rows = _rows_with(
        paper_rows,
        pid={'rms_error': 1e-4, 'settling_time': 0.5},
        fopid={'iae': 1e-6},
        robust={'itae': 1e-9, 'settling_time': 0.25},
    )
    text = write_report(tmp_path, {'name': 'paper'}, rows, []).read_text()
    assert _comparison_cells(text, 'rms_error')[:3] == ['rms_error', 'pid', '0.0001']
    robust_rms = next(row['rms_error'] for row in rows if row['name'] == 'robust')
    assert _comparison_cells(text, 'rms_error')[3] == f'{robust_rms / 1e-4:.3g} (vs pid)'
    assert _comparison_cells(text, 'iae')[1] == 'fopid'
    assert _comparison_cells(text, 'itae')[1] == 'robust'
    assert _comparison_cells(text, 'settling_time')[1:] == ['robust', '0.25', '0.5 (vs pid)']
    assert _observation(text, 'Figs. 9-10').endswith(': does not hold.')
    assert _observation(text, 'Conclusion').endswith(': holds.')


def test_report_checks_the_papers_observations_against_the_rows(paper_rows, tmp_path):
    rows = _rows_with(
        paper_rows,
        robust_sign={'rms_error': 1.0, 'torque_total_variation': 2.0},
        robust_linear={'rms_error': 0.5, 'torque_total_variation': 1.0},
        uncertain_k2={'rms_error': 10.0},
    )
    text = write_report(tmp_path, {'name': 'paper'}, rows, []).read_text()
    assert _observation(text, 'Figs. 1 and 3').endswith('1 (sign) vs 0.5 (u_rs): does not hold.')
    assert _observation(text, 'Figs. 2 and 4').startswith(
        "- Figs. 2 and 4: the sign mode's torque chatters. Measured torque total variation 2 "
        '(sign) vs 1 (u_rs), 2 times larger: does not hold'
    )
    assert _observation(text, 'Figs. 7-8').endswith(': does not hold.')


def test_report_without_comparison_runs_has_no_comparison(paper_rows, tmp_path):
    rows = [row for row in paper_rows if row['name'] in ('robust_sign', 'robust_linear')]
    text = write_report(tmp_path, {'name': 'paper'}, rows, []).read_text()
    assert '## Comparison' not in text and '- Figs. 1 and 3' in text and '- Figs. 9-10' not in text


@pytest.mark.parametrize('scale, inside, needed', [(1.2, True, '1.2'), (1.5, False, '1.5')])
def test_report_says_the_design_bound_and_the_gain_the_derivation_needs(
    paper_rows, tmp_path, scale, inside, needed
):
    config = load_scenario({'true_mass_scale': scale}).config
    text = write_report(tmp_path, config, paper_rows, []).read_text()
    assert ('inside the design bound' in text) == inside
    assert ('outside the design bound' in text) != inside
    assert f"For this scenario's plant k ≥ {needed} " in text
    assert 'robust_linear (k = 1)' in text and 'uncertain_k2' not in text.split('Runs of')[1][:200]


def test_report_lists_a_run_once_and_counts_only_metrics_some_run_reaches(paper_rows, tmp_path):
    rows = _rows_with(
        paper_rows, **{name: {'settling_time': None} for name in ('robust', 'pid', 'fopid')},
        adaptive_optimal={'settling_time': None},
    )
    text = write_report(tmp_path, {'name': 'paper'}, rows, []).read_text()
    metrics = text.split('## Metrics')[1].split('## ')[0]
    assert '| robust_linear = uncertain_k1 |' in metrics and '| uncertain_k1 |' not in metrics
    assert 'on 5 of 5 metrics' in text and 'settling_time: reached by none' in text
