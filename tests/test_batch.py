"""Batch engine: every instance equals its run alone through the offline engine; ``cyl sweep``."""

import json
import subprocess
import sys

from conftest import short
from cyl_control.batch import (
    BATCH_CLASSES,
    batch_controller,
    format_sweep_table,
    grid,
    Instance,
    run_batch,
    sample,
    StreamingMetrics,
)
from cyl_control.cli import main
from cyl_control.controllers import make_controller
from cyl_control.engine import run_offline, RunRecord
from cyl_control.metrics import compute_metrics, METRIC_KEYS
from cyl_sim.safety import SafetyLimits
from cyl_sim.scenario import build_scenario, load_scenario, merge_config
import numpy as np
import pytest


STATES = ('q', 'dq', 'q_d', 'dq_d', 'ddq_d', 'tau')

INSTANCES = [
    Instance(1.0, 'robust', {'mode': 'sign', 'k': 1.0, 'c': 10.0}),
    Instance(1.35, 'robust', {'mode': 'linear', 'k': 2.0, 'c': 15.0}),
    Instance(0.8, 'robust', {'mode': 'saturation', 'k': 0.5, 'c': 12.0, 'boundary_layer': 0.02}),
    Instance(None, 'robust', {'mode': 'linear'}),
    Instance(1.1, 'pid', {'kp': 40.0, 'kd': 25.0}),
    Instance(0.9, 'robust', {'mode': 'sign', 'k': 1.5, 'c': 20.0}),
    Instance(1.2, 'fopid', {}),
    Instance(0.9, 'fopid', {'kp': 50.0, 'ki': 5.0}),
    Instance(1.3, 'fopid', {'mu_order': 0.6, 'derivative_form': 'caputo'}),  # a group of its own
    Instance(1.0, 'fopid', {'gl_form': 'exact', 'memory': 0.5, 'kd': 10.0}),
]


#: instances whose scenarios differ in every key an instance may set (all but batch.SHARED_KEYS)
VARIED = [
    Instance(None, 'robust', {'mode': 'sign'}, (
        ('true_mass_scale', 1.5), ('disturbances.viscous.coefficients', [0.2, 1.5, 0.0]),
    )),
    Instance(0.9, 'robust', {'mode': 'saturation', 'boundary_layer': 0.02}, (
        ('disturbances.external.amplitude', [4.0, 0.5, 16.0]), ('initial.q', [0.0, 0.35, 0.25]),
        ('initial.dq', [0.2, 0.0, -0.1]),
    )),
    Instance(None, 'pid', {}, (
        ('trajectory.frequency', 2.0), ('trajectory.amplitude', [0.3, 0.05, 0.1]),
        ('disturbances.static.coefficients', [0.0, 2.0, 0.5]),
    )),
    Instance(None, 'computed_torque', {}, (
        ('sensor.noise.enabled', True), ('sensor.noise.seed', 3),
        ('sensor.quantization.enabled', True), ('trajectory.phase', 0.5),
    )),
    Instance(None, 'robust', {'mode': 'linear'}, (
        ('sensor.noise.enabled', True), ('sensor.noise.velocity_std', [0.01, 0.0, 0.02]),
        ('design_uncertainty.mass_scale', 0.5), ('disturbances.static.enabled', False),
    )),
    Instance(1.1, 'robust', {'mode': 'sign'}),  # the batch's own scenario
    Instance(None, 'pid', {'kp': 40.0}, (
        ('sensor.quantization.enabled', True), ('sensor.quantization.velocity', [0.01, 0.0, 0.0]),
        ('disturbances.external.enabled', False),
    )),
    Instance(None, 'fopid', {}, (('true_mass_scale', 0.7), ('trajectory.frequency', 1.5))),
    Instance(None, 'fopid', {'ki': 4.0}, (('sensor.noise.enabled', True),)),
]
#: the same with actuators of their own (saturation, each its limit or none) and a quintic
SATURATED = VARIED + [
    Instance(None, 'robust', {'mode': 'sign'}, (
        ('actuator.saturation.enabled', True), ('actuator.saturation.limit', [30.0, 40.0, 15.0]),
    )),
    Instance(None, 'computed_torque', {}, (
        ('actuator.saturation.enabled', True), ('actuator.saturation.limit', [5.0, 60.0, 20.0]),
        ('true_mass_scale', 0.7),
    )),
    Instance(None, 'pid', {}, (  # a trajectory of another kind
        ('trajectory.type', 'quintic'), ('trajectory.start', [0.1, 0.3, 0.2]),
        ('trajectory.goal', [0.6, 0.45, 0.3]), ('trajectory.duration', 0.4),
    )),
]


def alone(scenario, instance, limits=SafetyLimits()):
    """``instance`` run by itself through the offline engine."""
    own = build_scenario(merge_config(scenario.config, instance.scenario_overrides()))
    return run_offline(
        own, make_controller(instance.controller, own, **instance.params), limits=limits
    )


def assert_metrics_close(actual: dict, expected: dict, rtol=1e-9):
    assert set(actual) == set(expected) == set(METRIC_KEYS)
    for key in METRIC_KEYS:
        if expected[key] is None:
            assert actual[key] is None, key
        else:
            np.testing.assert_allclose(
                actual[key], expected[key], rtol=rtol, atol=1e-12, err_msg=key
            )


@pytest.fixture(scope='module')
def scenario():
    return short(load_scenario('paper'), 1.5)


@pytest.fixture(scope='module')
def batch(scenario):
    return run_batch(scenario, INSTANCES, record=True)


@pytest.mark.parametrize('index', range(len(INSTANCES)))
def test_every_instance_equals_its_offline_run(scenario, batch, index):
    expected = alone(scenario, INSTANCES[index])
    actual = batch.record.instance(index)
    np.testing.assert_array_equal(actual.time, expected.time)
    for name in STATES:
        np.testing.assert_allclose(
            getattr(actual, name), getattr(expected, name), rtol=0, atol=1e-9, err_msg=name
        )
    assert_metrics_close(batch.metrics[index], expected.metrics())
    assert batch.finite[index]


def test_instances_of_their_own_scenarios_equal_their_offline_runs(scenario):
    brief = short(scenario, 0.6)
    result = run_batch(brief, VARIED, record=True)
    for index, instance in enumerate(VARIED):
        expected, actual = alone(brief, instance), result.record.instance(index)
        for name in STATES + ('tau_applied',):
            np.testing.assert_allclose(
                getattr(actual, name), getattr(expected, name), rtol=0, atol=1e-9,
                err_msg=f'{index} {name}',
            )
        assert_metrics_close(result.metrics[index], expected.metrics())
    scales = [1.5, 0.9, 1.2, 1.2, 1.2, 1.1, 1.2, 0.7, 1.2]
    assert result.mass_scales.tolist() == scales


def test_instances_with_their_own_actuators_stream_their_offline_metrics(scenario):
    brief = short(scenario, 0.6)
    result = run_batch(brief, SATURATED, chunk=5)  # chunks of mixed limits and of none
    for index, instance in enumerate(SATURATED):
        expected = alone(brief, instance).metrics()
        assert_metrics_close(result.metrics[index], expected)
    fractions = [m['saturation_fraction'] for m in result.metrics]
    assert fractions[:len(VARIED)] + fractions[-1:] == [None] * (len(VARIED) + 1)
    saturated = fractions[len(VARIED):-1]
    assert all(max(fraction) > 0.0 for fraction in saturated)
    assert 0.0 < min(saturated[-1]) < max(saturated[-1]) < 1.0
    with pytest.raises(ValueError, match='record=True needs one actuator.saturation'):
        run_batch(brief, SATURATED, record=True)


def test_the_instances_own_saturation_in_the_record_and_across_chunks(scenario):
    brief = short(scenario, 0.3)  # the batch's scenario has no actuator saturation
    limit = [5.0, 60.0, 20.0]
    saturated = (('actuator.saturation.enabled', True), ('actuator.saturation.limit', limit))
    both = [Instance(None, 'pid', {}, saturated), Instance(None, 'robust', {}, saturated)]
    mixed = [Instance(None, 'pid', {}), Instance(None, 'pid', {}, saturated)]
    cases = [(both, {'record': True}), (mixed, {'chunk': 1}), (mixed[::-1], {'chunk': 1}),
             (mixed, {'workers': 2})]  # chunks without a limit before and after one with it
    for instances, options in cases:
        result = run_batch(brief, instances, **options)
        for index, instance in enumerate(instances):
            assert_metrics_close(result.metrics[index], alone(brief, instance).metrics())
    assert run_batch(brief, both, record=True).record.torque_limit == tuple(limit)


@pytest.mark.parametrize('setting, shared', [
    (('control_period', 0.002), 'control_period'), (('duration', 0.5), 'duration'),
    (('substeps', 2), 'substeps'), (('nominal.m3', 2.0), 'nominal'),
    (('actuator.delay_periods', 1), 'actuator.delay_periods'),
])
def test_an_instance_cannot_change_what_the_batch_shares(scenario, setting, shared):
    with pytest.raises(ValueError, match=f'the instances of a batch share {shared} '):
        run_batch(short(scenario, 0.1), [Instance(), Instance(settings=(setting,))])


def test_batch_record_axes(scenario, batch):
    record, ticks = batch.record, scenario.num_ticks + 1
    assert record.batch_size == len(INSTANCES)
    assert record.time.shape == (ticks,)
    np.testing.assert_array_equal(record.time, batch.time)
    for name in STATES:
        assert getattr(record, name).shape == (len(INSTANCES), ticks, 3), name
    np.testing.assert_array_equal(record.error, record.q_d - record.q)
    run = alone(scenario, INSTANCES[0])
    assert run.batch_size is None and run.time.shape == (ticks,)
    assert all(getattr(run, name).shape == (ticks, 3) for name in STATES)
    assert run.error.shape == (ticks, 3)


def test_instance_is_one_run_of_the_batch_record(scenario, batch):
    record = batch.record
    for index in (0, len(INSTANCES) - 1, -1):
        run = record.instance(index)
        assert run.batch_size is None
        np.testing.assert_array_equal(run.time, record.time)
        for name in STATES:
            np.testing.assert_array_equal(getattr(run, name), getattr(record, name)[index])
        np.testing.assert_array_equal(run.error, record.error[index])
    with pytest.raises(ValueError, match='no instances'):
        record.instance(0).instance(0)


def test_batch_record_metrics_are_the_per_run_metrics(batch):
    record = batch.record
    metrics = record.metrics()
    assert isinstance(metrics, list) and len(metrics) == len(INSTANCES)
    assert metrics == [
        compute_metrics(
            record.time, record.q_d[i] - record.q[i], record.tau[i], record.tau_applied[i]
        )
        for i in range(len(INSTANCES))
    ]
    assert metrics == batch.metrics


def test_chunks_and_workers_assemble_the_same_record(scenario):
    brief = short(scenario, 0.3)
    whole = run_batch(brief, INSTANCES, record=True).record
    for options in ({'chunk': 4}, {'chunk': 2, 'workers': 2}):
        assembled = run_batch(brief, INSTANCES, record=True, **options).record
        for name in ('time',) + STATES:
            np.testing.assert_array_equal(
                getattr(assembled, name), getattr(whole, name), err_msg=name
            )


@pytest.mark.parametrize(
    'time_shape, signal_shapes',
    [
        ((11,), [(10, 3)] * 6),  # one tick short
        ((11,), [(4, 11, 3)] * 5 + [(3, 11, 3)]),  # batch sizes differ
        ((11,), [(11, 3)] * 5 + [(2, 11, 3)]),  # one run's and a batch's signals mixed
        ((1, 11), [(11, 3)] * 6),  # time not (N+1,)
        ((11,), [(2, 2, 11, 3)] * 6),  # a fourth axis
    ],
)
def test_record_refuses_disagreeing_axes(time_shape, signal_shapes):
    signals = {name: np.zeros(shape) for name, shape in zip(STATES, signal_shapes)}
    with pytest.raises(ValueError, match=r'time \(N\+1,\) and every signal'):
        RunRecord(time=np.zeros(time_shape), **signals)


@pytest.mark.parametrize('name', BATCH_CLASSES)
def test_every_batched_controller_is_its_scalar_law_per_column(scenario, name):
    varied = {
        'robust': [{'k': 0.5}, {'k': 1.0}, {'k': 2.0, 'c': 12.0}],
        'pid': [{'kp': 10.0}, {'kp': 20.0, 'ki': 0.0}, {'kd': 40.0}],
        'computed_torque': [{'kp': 100.0}, {'kd': 10.0, 'ki': 5.0}, {'k': 2.0}],
        'fopid': [{'kp': 10.0}, {'ki': 4.0, 'kd': 5.0}, {}],
        'adaptive_optimal': [  # a Riccati solve at ticks 0 and 2
            {'sigma': 0.0, 'riccati_period': 0.002},
            {'adaptation_gain': 10.0, 'r': 0.5, 'riccati_period': 0.002},
            {'q_position': 100.0, 'theta_max_ratio': 1.5, 'riccati_period': 0.002},
        ],
    }[name]
    controllers = [make_controller(name, scenario, **params) for params in varied]
    batched = batch_controller(scenario, controllers)
    rng = np.random.default_rng(7)
    q, dq = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    q_d, dq_d, ddq_d = scenario.trajectory.sample(0.1)
    for tick in range(3):  # state, as the PID integral, kept per column
        t = 0.1 + tick * scenario.period
        torque = batched.torque(t, q, dq, q_d[:, None], dq_d[:, None], ddq_d[:, None])
        assert torque.shape == (3, len(controllers))
        for column, controller in enumerate(controllers):
            expected = controller.compute(t, q[:, column], dq[:, column], q_d, dq_d, ddq_d)
            np.testing.assert_allclose(torque[:, column], expected, rtol=1e-12, atol=1e-12)


def test_streamed_metrics_equal_compute_metrics(scenario, batch):
    streamed = run_batch(scenario, INSTANCES)
    assert streamed.record is None
    for index in range(len(INSTANCES)):
        assert_metrics_close(streamed.metrics[index], batch.metrics[index], rtol=1e-12)


def test_streaming_metrics_on_random_signals():
    rng = np.random.default_rng(3)
    count, size = 257, 4
    time = np.arange(count) * 1e-3
    error = rng.normal(scale=0.02, size=(count, 3, size))
    error[200:, :, 1] *= 0.01  # instance 1 settles, at tick 200
    error[:, :, 2] *= 0.01  # instance 2 is always settled
    torque = rng.normal(scale=50.0, size=(count, 3, size))
    limit = (60.0, 40.0, 80.0)
    applied = np.clip(rng.normal(scale=50.0, size=(count, 3, size)), -40.0, 40.0)
    streaming = StreamingMetrics(size, limit)
    for k in range(count):
        streaming.update(time[k], error[k], torque[k], applied[k])
    arrays = streaming.result(1_000_000)
    assert 0.0 < arrays['saturation_fraction'][1].min() < 1.0  # joint 2 saturates at times
    for i in range(size):
        expected = compute_metrics(
            time, error[:, :, i], torque[:, :, i], applied[:, :, i], limit
        )
        for key in METRIC_KEYS:
            value = arrays[key][..., i]
            if expected[key] is None:
                assert np.isnan(value), key
            else:
                np.testing.assert_allclose(value, expected[key], rtol=1e-12, err_msg=key)
    assert arrays['settling_time'][1] == pytest.approx(0.2) and arrays['settling_time'][2] == 0.0


def test_torque_clamp_as_the_offline_engine(scenario):
    limits = SafetyLimits(torque_limit=(30.0, 60.0, 40.0))
    instances = INSTANCES[:3]
    result = run_batch(scenario, instances, record=True, limits=limits)
    for index, instance in enumerate(instances):
        expected = alone(scenario, instance, limits)
        run = result.record.instance(index)
        np.testing.assert_allclose(run.q, expected.q, rtol=0, atol=1e-9)
        np.testing.assert_allclose(run.tau, expected.tau, rtol=0, atol=1e-9)
    over = np.abs(result.record.tau[:, :-1]) > np.array(limits.torque_limit)  # tau_N not applied
    np.testing.assert_array_equal(result.saturated, over.any(axis=2).sum(axis=1))
    assert np.all(result.saturated > 0)


def test_chunks_do_not_change_results(scenario):
    instances = sample(5, (0.8, 1.3), seed=1, k=[0.5, 2.0], mode=['sign', 'linear'])
    whole, chunked = (
        run_batch(short(scenario, 0.3), instances),
        run_batch(short(scenario, 0.3), instances, chunk=3),
    )
    assert whole.metrics == chunked.metrics
    assert [row['mass_scale'] for row in whole.rows()] == [i.mass_scale for i in instances]


def test_workers_give_the_same_results(scenario):
    instances = sample(6, (0.8, 1.3), seed=4, mode=['sign', 'saturation'])
    alone_process = run_batch(short(scenario, 0.2), instances)
    assert (
        run_batch(short(scenario, 0.2), instances, workers=2, chunk=4).metrics
        == alone_process.metrics
    )


def test_grid_sample_and_rows(scenario):
    instances = grid(mass_scale=[1.0, 1.2], k=[0.5, 1.0], c=[10.0], mode=['linear', 'sign'])
    assert len(instances) == 8 and {i.params['mode'] for i in instances} == {'linear', 'sign'}
    drawn = sample(4, (0.9, 1.1), seed=5)
    assert drawn == sample(4, (0.9, 1.1), seed=5) and all(
        0.9 <= i.mass_scale <= 1.1 for i in drawn
    )
    rows = run_batch(short(scenario, 0.2), instances[:2] + [Instance()]).rows()
    assert {'controller', 'mode', 'k', 'c', 'mass_scale', 'finite', 'inside', 'saturated'} | set(
        METRIC_KEYS
    ) == set(rows[0])
    assert (
        rows[2]['mass_scale'] == 1.2 and rows[2]['k'] == 1.0 and rows[2]['c'] == 15.0
    )  # the defaults
    assert format_sweep_table(rows).count('\n') == 4


@pytest.mark.parametrize(
    'instances, message',
    [
        ([Instance(controller='lqr')], 'batch engine runs robust, pid'),
        ([Instance(params={'k': -1.0})], 'parameter k must be >= 0'),
        ([Instance(mass_scale=0.0)], 'mass scales must be positive'),
        ([], 'at least one instance'),
    ],
)
def test_bad_instances(scenario, instances, message):
    with pytest.raises(ValueError, match=message):
        run_batch(scenario, instances)


def test_cyl_sweep_writes_json_and_prints_a_table(tmp_path, capsys):
    argv = [
        'sweep',
        '--duration',
        '0.5',
        '--k',
        '0.5',
        '1',
        '--c',
        '10',
        '15',
        '--mass-scale',
        '1.0',
        '1.2',
        '--mode',
        'linear',
        '--out',
        str(tmp_path),
    ]
    assert main(argv) == 0
    out = capsys.readouterr().out
    data = json.loads((tmp_path / 'sweep.json').read_text())
    assert data['scenario']['duration'] == 0.5
    rows = data['rows']
    assert len(rows) == 8
    assert {(r['k'], r['c'], r['mass_scale'], r['mode']) for r in rows} == {
        (k, c, s, 'linear') for k in (0.5, 1.0) for c in (10.0, 15.0) for s in (1.0, 1.2)
    }
    assert set(METRIC_KEYS) <= set(rows[0])
    assert 'rms_error' in out and out.count('\nlinear') == 8
    # each row is the offline run of its instance
    scenario = short(load_scenario('paper'), 0.5)
    row = next(r for r in rows if (r['k'], r['c'], r['mass_scale']) == (0.5, 10.0, 1.0))
    expected = alone(
        scenario, Instance(1.0, 'robust', {'mode': 'linear', 'k': 0.5, 'c': 10.0})
    ).metrics()
    assert_metrics_close({key: row[key] for key in METRIC_KEYS}, expected)


def test_cyl_sweep_samples(tmp_path, capsys):
    assert (
        main(
            [
                'sweep',
                '--duration',
                '0.2',
                '--samples',
                '6',
                '--seed',
                '2',
                '--mass-range',
                '0.9',
                '1.1',
                '--mode',
                'sign',
                'linear',
                '--out',
                str(tmp_path),
            ]
        )
        == 0
    )
    rows = json.loads((tmp_path / 'sweep.json').read_text())['rows']
    assert len(rows) == 12 and all(0.9 <= r['mass_scale'] <= 1.1 for r in rows)
    assert {r['mode'] for r in rows} == {'sign', 'linear'}


@pytest.mark.parametrize(
    'argv, message',
    [
        (['sweep', '--k', '-1'], 'parameter k must be >= 0'),
        (['sweep', '--samples', '0'], 'number of samples must be positive'),
        (
            ['sweep', '--samples', '3', '--mass-scale', '1.0'],
            '--samples and --mass-scale exclude each other',
        ),
        (
            ['sweep', '--samples', '3', '--mass-range', '1.2', '0.8'],
            'mass range must be 0 < low <= high',
        ),
        (['sweep', '--mass-range', '0.5', '1.5'], '--mass-range applies to --samples only'),
        (['sweep', '--mass-scale', '-1'], 'mass scales must be positive'),
        (['sweep', '--duration', '-2'], "'duration' must be positive"),
        (['sweep', '--scenario', 'nope.yaml'], 'cannot read scenario file'),
        (['sweep', '--workers', '0'], 'workers must be a positive integer'),
    ],
)
def test_cyl_sweep_bad_input_is_one_line_and_status_2(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and err[0].startswith('cyl: error:')


def test_cyl_sweep_help_and_bad_choice_through_the_executable():
    result = subprocess.run(
        [sys.executable, '-m', 'cyl_control.cli', 'sweep', '--help'],
        capture_output=True,
        text=True,
    )
    assert (
        result.returncode == 0
        and 'usage: cyl sweep' in result.stdout
        and '--mass-range' in result.stdout
    )
    result = subprocess.run(
        [sys.executable, '-m', 'cyl_control.cli', 'sweep', '--mode', 'bang'],
        capture_output=True,
        text=True,
    )
    assert (
        result.returncode == 2
        and "invalid choice: 'bang'" in result.stderr
        and 'Traceback' not in result.stderr
    )
