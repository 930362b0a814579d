"""
``cyl study``: specs, seeded samples, tasks on Dask, rows equal to solo offline runs.

Dask: a LocalCluster of two processes and an external scheduler with two workers give the same
table as the tasks run in this process; failed samples are rows; Ctrl-C stops the workers.
"""

import io
import json
import math
import os
from pathlib import Path
import shlex
import signal
import socket
import subprocess
import sys
import time

from cyl_control import cli
from cyl_control.controllers import CONTROLLERS
from cyl_control.study import (
    make_spec, METRIC_COLUMNS, metric_columns, ordered_rows, read_spec, run_task, StudyError, Task
)
from cyl_control.study_report import read_table, statements, summary
from cyl_sim.scenario import load_scenario, parse_setting, ScenarioError, settings_overrides
import numpy as np
import psutil
import pytest
import yaml


VENV_BIN = Path(sys.executable).parent
#: a small study with every engine path: batched and offline controllers, keys that differ within
#: one batch (external amplitude, friction, initial state, sensor noise), samples that diverge (q2
#: starts outside the workspace) and samples the scenario schema refuses (a mass scale drawn below
#: zero)
SMALL = {
    'name': 'small',
    'samples': 6,
    'seed': 26,
    'chunk': 3,
    'batch_min': 2,
    'set': {'duration': 0.3, 'sensor.noise.enabled': True},
    'distributions': {
        'true_mass_scale': {'normal': [0.8, 0.5]},
        'disturbances.external.amplitude[0]': {'choice': [5.0, 15.0]},
        'disturbances.viscous.coefficients[2]': {'uniform': [0.0, 2.0]},
        'sensor.noise.velocity_std[0]': {'uniform': [0.0, 0.05]},
        'initial.q[1]': {'choice': [0.3, 0.3, 2.5]},
    },
    'controllers': ['robust:sign', 'robust:linear', 'pid', 'fopid', 'adaptive_optimal'],
}


def in_process_rows(spec) -> list:
    rows = []
    for task in spec.tasks():
        rows += run_task(spec.base_config, task)
    return ordered_rows(spec, rows)


@pytest.fixture(scope='module')
def small_spec():
    return make_spec(SMALL)


@pytest.fixture(scope='module')
def small_rows(small_spec):
    return in_process_rows(small_spec)


def test_the_small_study_has_every_status_it_is_built_for(small_spec, small_rows):
    statuses = {row['status'] for row in small_rows}
    assert {'ok', 'diverged', 'invalid'} <= statuses, statuses  # else SMALL misses its purpose
    assert {row['engine'] for row in small_rows} == {'batch', 'offline'}
    batched = [task for task in small_spec.tasks() if task.engine == 'batch']
    for column in ('disturbances.viscous.coefficients[2]', 'sensor.noise.velocity_std[0]',
                   'initial.q[1]', 'true_mass_scale'):  # one batch, samples of their own scenarios
        assert len({s.values[column] for s in batched[0].samples}) > 1, column
    # the batch engine's workspace check: a pair it integrated and found outside the box
    assert any(r['engine'] == 'batch' and r['status'] == 'diverged' for r in small_rows)
    assert len(small_rows) == small_spec.runs
    for row in small_rows:
        if row['true_mass_scale'] <= 0:
            assert row['status'] == 'invalid' and 'true_mass_scale' in row['reason']
        elif row['initial.q[1]'] > 2.0:
            assert row['status'] == 'diverged' and 'radial q2' in row['reason']
        else:
            assert row['status'] == 'ok' and row['reason'] == ''
        failed = row['status'] != 'ok'
        # settling_time may be None in an ok run; saturation_fraction needs an actuator limit
        defined = [c for c in METRIC_COLUMNS
                   if c != 'settling_time' and not c.startswith('saturation_fraction')]
        assert all((row[c] is None) == failed for c in defined)
        assert all(row[c] is None for c in METRIC_COLUMNS if c.startswith('saturation_fraction'))


def _solo(command: str, tmp_path, capsys):
    """Run a row's command through ``cyl``: (exit status, metrics row or None, stderr)."""
    argv = shlex.split(command)
    assert argv[:3] == ['cyl', 'run', '--offline']
    status = cli.main(argv[1:] + ['--out', str(tmp_path)])
    err = capsys.readouterr().err
    if status:
        return status, None, err
    return status, json.loads((tmp_path / 'metrics.json').read_text())['runs'][0], err


def test_every_row_equals_its_solo_offline_run(small_rows, tmp_path, capsys):
    for row in small_rows:
        status, solo, err = _solo(row['command'], tmp_path, capsys)
        if row['status'] == 'ok':
            assert status == 0, err
            for name, number in metric_columns(solo).items():
                if number is None:
                    assert row[name] is None, name
                else:
                    assert row[name] == pytest.approx(number, rel=1e-9, abs=1e-9), name
        elif row['status'] == 'diverged':
            assert status == cli.EXIT_RUN_FAILED and row['reason'] in err
        else:
            assert status == cli.EXIT_USAGE and row['reason'] in err


def test_samples_depend_on_seed_and_index_only():
    spec = make_spec(SMALL)
    more = make_spec(SMALL | {'samples': 50, 'chunk': 9})
    assert [spec.draw(i) for i in range(6)] == [more.draw(i) for i in range(6)]
    other = make_spec(SMALL | {'seed': 8})
    assert spec.draw(0).values != other.draw(0).values
    masses = [more.draw(i).values['true_mass_scale'] for i in range(50)]
    assert len(set(masses)) == 50 and np.mean(masses) == pytest.approx(0.8, abs=0.3)


def test_default_controllers_are_the_registry_with_every_mode():
    spec = make_spec({'samples': 1})
    expected = set()
    for name, cls in CONTROLLERS.items():
        modes = cls.schema.specs['mode'].choices if 'mode' in cls.schema.names else None
        expected |= {(name, (('mode', m),)) for m in modes} if modes else {(name, ())}
    assert {(c.name, tuple(c.params.items())) for c in spec.controllers} == expected


@pytest.mark.parametrize('change, message', [
    ({'colour': 1}, "unknown study key 'colour'"),
    ({'distributions': {'mass': {'uniform': [0, 1]}}}, "unknown scenario key 'mass'"),
    ({'distributions': {'substeps': {'uniform': [1, 3]}}}, 'uniform needs two numbers'),
    ({'distributions': {'true_mass_scale': {'beta': [1, 2]}}}, 'expected {uniform'),
    ({'distributions': {'true_mass_scale': {'uniform': [2, 1]}}}, 'low <= high'),
    ({'distributions': {'initial.q[3]': {'uniform': [0, 1]}}}, 'initial.q has no entry 3'),
    ({'distributions': {'true_mass_scale': {'choice': [1, -1]}}}, 'must be positive, got -1'),
    ({'controllers': ['lqr']}, "unknown controller 'lqr'"),
    ({'controllers': ['robust:bang']}, 'must be one of sign'),
    ({'set': {'duration': -1}}, "scenario key 'duration' must be positive"),
    ({'samples': 0}, 'samples: expected a positive integer'),
])
def test_a_bad_spec_is_refused_in_one_line(change, message):
    with pytest.raises(StudyError, match=None) as error:
        make_spec(SMALL | change)
    assert message in str(error.value) and '\n' not in str(error.value)


def test_set_is_a_dotted_scenario_key_checked_by_the_schema(tmp_path):
    settings = [parse_setting('disturbances.external.amplitude=[1e-05, 2, 3]'),
                parse_setting('true_mass_scale=1.5'), parse_setting('trajectory.type=sinusoid')]
    overrides = settings_overrides(settings)
    path = tmp_path / 'file.yaml'
    path.write_text(yaml.safe_dump(overrides))
    assert load_scenario(overrides).config == load_scenario(str(path)).config | {'name': 'paper'}
    with pytest.raises(ScenarioError, match="unknown scenario key 'nominal.m4'"):
        settings_overrides([parse_setting('nominal.m4=1')])
    with pytest.raises(ScenarioError, match="'true_mass_scale' must be positive"):
        settings_overrides([parse_setting('true_mass_scale=-2')])


@pytest.mark.parametrize('flags, variable, message', [
    (['--time-limit', '0.001'], None, 'above --time-limit 0.001 s'),
    ([], '1M', 'above the budget of 1 MiB'),
])
def test_a_study_over_its_time_or_memory_is_refused_before_it_starts(
        flags, variable, message, tmp_path, monkeypatch, capsys):
    if variable is not None:
        monkeypatch.setenv('CYL_MEMORY_BUDGET', variable)
    argv = ['study', '--samples', '3', '--duration', '0.2', '--controllers', 'pid', '--out',
            str(tmp_path), *flags]
    assert cli.main(argv) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert message in err and '3 samples x 1 controllers = 3 runs; about' in err
    assert not (tmp_path / 'study.csv').exists()


def test_study_md_states_what_the_numbers_show(small_spec, small_rows):
    stats = summary(small_spec, small_rows)
    lines = statements(small_spec, stats, small_rows)
    best = max(stats, key=lambda label: stats[label]['margin'])
    if stats[best]['margin'] > 0:
        assert best in lines[0]
    failed = sum(row['status'] != 'ok' for row in small_rows)
    assert f'{failed} of {len(small_rows)} runs did not end ok' in lines[-1]
    for label, numbers in stats.items():
        assert sum(numbers['counts'].values()) == small_spec.samples
        ok = [r['rms_error'] for r in small_rows
              if r['controller'] == label and r['status'] == 'ok']
        assert numbers['rms_error']['median'] == pytest.approx(float(np.median(ok)))


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


def _start(args, log: Path) -> subprocess.Popen:
    with open(log, 'w') as stream:
        return subprocess.Popen(args, stdout=stream, stderr=subprocess.STDOUT,
                                start_new_session=True)


def _stop(processes) -> None:
    for process in processes:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGTERM)
    for process in processes:
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
        assert not psutil.pid_exists(process.pid) or psutil.Process(process.pid).status() == (
            psutil.STATUS_ZOMBIE)


def _cli_study(spec_path: Path, out: Path, *flags, timeout=240) -> list:
    result = subprocess.run([str(VENV_BIN / 'cyl'), 'study', str(spec_path), '--out', str(out),
                             *flags], capture_output=True, text=True, timeout=timeout)
    assert result.returncode == 0, result.stderr[-3000:]
    assert 'runs; about' in result.stderr  # the announcement, before the runs
    for name in ('study.md', 'study.csv', 'fig_rms_error.png', 'fig_margin.png',
                 'fig_peak_torque.png', 'fig_error_vs_mass.png'):
        assert (out / name).is_file(), name
    rows = read_table(out / 'study.parquet')
    csv_rows = read_table(out / 'study.csv')
    assert [r['sample'] for r in csv_rows] == [r['sample'] for r in rows]
    return rows


def _as_table(rows) -> list:
    """Rows as the table holds them (None for a missing number, the columns in order)."""
    return [{key: (None if isinstance(v, float) and math.isnan(v) else v)
             for key, v in row.items()} for row in rows]


def test_external_scheduler_and_two_workers_give_the_same_table(small_rows, tmp_path):
    spec_path = tmp_path / 'small.yaml'
    spec_path.write_text(yaml.safe_dump(SMALL, sort_keys=False))
    port = _free_port()
    address = f'tcp://127.0.0.1:{port}'
    dask = str(VENV_BIN / 'dask')
    processes = [_start([dask, 'scheduler', '--host', '127.0.0.1', '--port', str(port),
                         '--no-dashboard'], tmp_path / 'scheduler.log')]
    try:
        processes += [
            _start([dask, 'worker', address, '--nthreads', '1', '--nworkers', '1',
                    '--host', '127.0.0.1', '--no-dashboard', '--name', f'w{i}'],
                   tmp_path / f'worker{i}.log')
            for i in range(2)
        ]
        from distributed import Client

        with Client(address, timeout='60s') as client:
            client.wait_for_workers(2, timeout=120)
        external = _cli_study(spec_path, tmp_path / 'external', '--scheduler', address)
    finally:
        _stop(processes)
    local = _cli_study(spec_path, tmp_path / 'local', '--workers', '2')
    assert external == local
    assert _as_table(external) == [
        {key: row[key] for key in external[0]} for row in small_rows
    ]


def test_ctrl_c_stops_the_workers_and_presents_no_table(tmp_path):
    spec = SMALL | {'samples': 200, 'set': {'duration': 1.0}, 'controllers': ['fopid', 'pid']}
    spec_path = tmp_path / 'long.yaml'
    spec_path.write_text(yaml.safe_dump(spec, sort_keys=False))
    out = tmp_path / 'out'
    log = tmp_path / 'study.log'
    with open(log, 'w') as stream:
        process = subprocess.Popen([str(VENV_BIN / 'cyl'), 'study', str(spec_path), '--out',
                                    str(out), '--workers', '2'], stdout=stream,
                                   stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while 'study [' not in log.read_text() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert 'study [' in log.read_text(), log.read_text()
        children = psutil.Process(process.pid).children(recursive=True)
        assert len(children) >= 2  # the worker processes
        os.killpg(process.pid, signal.SIGINT)  # a terminal's Ctrl-C: the whole process group
        assert process.wait(timeout=60) == 130, log.read_text()
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    _, alive = psutil.wait_procs(children, timeout=30)
    assert not alive, alive
    assert 'study interrupted' in log.read_text()
    assert 'Traceback' not in log.read_text()  # the workers leave Ctrl-C to the client
    assert not (out / 'study.md').exists() and not (out / 'study.parquet').exists()
    if (out / 'partial.csv').exists():
        partial = read_table(out / 'partial.csv')
        assert 0 < len(partial) < 400


@pytest.mark.parametrize('path', sorted((Path(__file__).parents[1] / 'examples' / 'studies')
                                        .glob('*.yaml')), ids=lambda path: path.stem)
def test_the_example_specs_are_valid(path):
    spec = make_spec(read_spec(path), path)
    assert spec.samples > 1 and spec.distributions and spec.tasks()


def test_progress_weighs_the_time_left_by_the_tasks_costs(monkeypatch):
    from cyl_control import study_cluster

    now = [0.0]
    monkeypatch.setattr(study_cluster.time, 'perf_counter', lambda: now[0])
    cheap = Task('batch', tuple(range(30)), ('a', 'b', 'c'))
    dear = Task('offline', (0,) * 10, ('d',))
    stream = io.StringIO()
    progress = study_cluster.Progress([cheap, dear], costs=[1.0, 9.0], stream=stream)
    now[0] = 10.0
    progress(0)  # 90 of 100 runs, a tenth of the cost, in 10 s: 90 s left, not 1 s
    now[0] = 95.0
    progress(1)
    lines = stream.getvalue().splitlines()
    assert lines[0].endswith('90/100 runs, 10 s, ~90 s left'), lines
    assert lines[1].endswith('100/100 runs, 95 s, ~0 s left'), lines


def test_a_pair_whose_controller_refuses_its_sample_leaves_the_rest_batched():
    spec = make_spec({
        'name': 'bounds', 'samples': 4, 'seed': 2, 'chunk': 4, 'batch_min': 2,
        'set': {'duration': 0.1},
        # the robust law's default constants need a design mass bound below 1 (robust_bounds)
        'distributions': {'design_uncertainty.mass_scale': {'choice': [0.2, 1.0]}},
        'controllers': ['robust:sign', 'pid'],
    })
    (task,) = [t for t in spec.tasks() if t.engine == 'batch']
    assert len(task.samples) == 4
    rows = run_task(spec.base_config, task)
    refused = [r for r in rows if r['design_uncertainty.mass_scale'] == 1.0
               and r['controller'] == 'robust:sign']
    assert refused and all(r['status'] == 'error' and r['engine'] == 'offline'
                           and 'design_uncertainty.mass_scale' in r['reason'] for r in refused)
    rest = [r for r in rows if r not in refused]
    assert len(rest) == 6 and all(r['status'] == 'ok' and r['engine'] == 'batch' for r in rest)


def test_the_memory_estimate_counts_a_batch_task_s_noise_draws():
    from cyl_control.study_cluster import estimate

    data = {'name': 'noise', 'samples': 8, 'chunk': 8, 'batch_min': 2, 'set': {'duration': 1.0},
            'distributions': {'sensor.noise.seed': {'integers': [0, 1000]}},
            'controllers': ['pid']}
    noisy = make_spec(data | {'set': data['set'] | {'sensor.noise.enabled': True}})
    quiet = make_spec(data)
    (task,) = noisy.tasks()
    assert task.engine == 'batch'
    ticks = 1001
    extra = estimate(noisy, noisy.tasks(), 1).memory - estimate(quiet, quiet.tasks(), 1).memory
    assert extra == 2 * 48 * ticks * 8  # the draws of eight seeds, and their copy


@pytest.mark.parametrize('controllers, distributions', [
    (['robust:sign', 'pid', 'computed_torque'], {}),
    (['pid'], {'sensor.noise.seed': {'integers': [0, 1000]}}),  # each sample its own draws
    ([{'controller': 'fopid', 'gl_form': 'exact'}], {}),  # a history of the whole run
    (['adaptive_optimal', {'controller': 'fopid', 'memory': 0.5}], {}),  # a ring of 500 samples
    ([{'controller': 'fopid', 'memory': 0.0}], {}),  # the fast form's exponentials only
])
def test_the_memory_estimate_bounds_a_batch_task_s_traced_peak(controllers, distributions):
    import tracemalloc

    from cyl_control.study_cluster import estimate, ROW_BYTES, WORKER_BYTES

    spec = make_spec({'name': 'memory', 'samples': 16, 'chunk': 16, 'batch_min': 2,
                      'set': {'duration': 1.0, 'sensor.noise.enabled': bool(distributions)},
                      'controllers': controllers,
                      'distributions': {'true_mass_scale': {'uniform': [0.8, 1.2]}}
                      | distributions})
    (task,) = spec.tasks()
    assert task.engine == 'batch'
    announced = estimate(spec, [task], 1).memory - WORKER_BYTES - ROW_BYTES * spec.runs
    tracemalloc.start()
    try:
        run_task(spec.base_config, task)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak <= announced <= 3 * peak, (peak, announced)
