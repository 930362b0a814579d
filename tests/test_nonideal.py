"""
Tests of the non-idealities: sensor noise and quantisation, actuator saturation and delay.

Seeded and reproducible, the applied torque within its limit, the same in the offline, batch and
graph paths (the graph in tests/test_graph.py).
"""

from cyl_control.batch import Instance, run_batch
from cyl_control.controllers import make_controller
from cyl_control.engine import run_offline
from cyl_sim.scenario import load_scenario, ScenarioError
import numpy as np
import pytest


NOISE = {'noise': {'enabled': True, 'seed': 3}}
LIMIT = [40.0, 60.0, 30.0]
SATURATED = {'saturation': {'enabled': True, 'limit': LIMIT}}


def scenario_with(duration=0.3, **overrides):
    """Return the paper's scenario, ``duration`` s long, with ``overrides`` merged over it."""
    return load_scenario({'duration': duration, **overrides})


def test_noise_is_seeded_reproducible_and_of_its_standard_deviation():
    scenario = scenario_with(duration=10.0, sensor=NOISE)
    first, again = scenario.make_sensor(), scenario.make_sensor()
    other = scenario_with(sensor={'noise': {'enabled': True, 'seed': 4}}).make_sensor()
    q, dq = np.array([0.1, 0.3, 0.2]), np.zeros(3)
    measured = np.array([np.concatenate(first.measure(k, q, dq)) for k in range(10001)])
    assert np.array_equal(measured[123], np.concatenate(again.measure(123, q, dq)))
    assert not np.array_equal(measured[5], np.concatenate(other.measure(5, q, dq)))
    deviation = np.std(measured - np.concatenate((q, dq)), axis=0)
    # 10001 draws: the sample deviation is within 5% (7 standard errors) of the given one
    np.testing.assert_allclose(deviation, [1e-4] * 3 + [1e-3] * 3, rtol=0.05)
    assert scenario_with().make_sensor().measure(7, q, dq) == (q, dq)  # off in the paper


def test_quantisation_rounds_to_the_resolution_and_leaves_a_zero_resolution_alone():
    sensor = scenario_with(
        sensor={'quantization': {'enabled': True, 'position': [0.01, 0.001, 0.0]}}
    ).make_sensor()
    q, dq = sensor.measure(0, np.array([0.1234, 0.3456, 0.2345]), np.array([0.5, 0.25, -0.1]))
    np.testing.assert_allclose(q, [0.12, 0.346, 0.2345], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(dq, [0.5, 0.25, -0.1])  # velocity resolution 0 by default


def test_saturation_limits_the_applied_torque_and_is_reported():
    scenario = scenario_with(actuator=SATURATED)
    record = run_offline(scenario, make_controller('robust', scenario, mode='linear'))
    assert np.all(np.abs(record.tau_applied) <= LIMIT)
    metrics = record.metrics()
    assert all(p > lim for p, lim in zip(metrics['peak_torque'], LIMIT))  # commands go beyond
    assert metrics['peak_torque_applied'] == LIMIT
    assert all(0.0 < f < 1.0 for f in metrics['saturation_fraction'])
    ideal = run_offline(scenario_with(), make_controller('robust', scenario_with(), mode='sign'))
    assert ideal.metrics()['saturation_fraction'] is None  # no actuator limit
    np.testing.assert_array_equal(ideal.tau_applied[1:], ideal.tau[:-1])


def test_a_delay_applies_the_command_of_periods_before():
    scenario = scenario_with(actuator={'delay_periods': 2})
    record = run_offline(scenario, make_controller('pid', scenario))
    np.testing.assert_array_equal(record.tau_applied[:3], np.zeros((3, 3)))
    np.testing.assert_array_equal(record.tau_applied[3:], record.tau[:-3])


def test_batch_applies_the_same_non_idealities_as_the_offline_engine():
    scenario = scenario_with(
        sensor=NOISE | {'quantization': {'enabled': True}},
        actuator=SATURATED | {'delay_periods': 1},
    )
    instances = [Instance(None, 'robust', {'mode': 'sign'}), Instance(1.0, 'computed_torque')]
    result = run_batch(scenario, instances, record=True)
    for index, instance in enumerate(instances):
        alone = load_scenario(scenario.config | instance.scenario_overrides())
        controller = make_controller(instance.controller, alone, **instance.params)
        offline = run_offline(alone, controller)
        batched = result.record.instance(index)
        for name in offline.signal_names:
            np.testing.assert_allclose(
                getattr(batched, name), getattr(offline, name), rtol=0, atol=1e-9, err_msg=name
            )
        assert result.metrics[index]['saturation_fraction'] == pytest.approx(
            offline.metrics()['saturation_fraction'], abs=1e-12
        )


@pytest.mark.parametrize(
    'overrides, message',
    [
        ({'sensor': {'noise': {'position_std': [1e-3, -1.0, 0.0]}}}, 'position_std'),
        ({'sensor': {'noise': {'seed': 1.5}}}, 'seed'),
        ({'actuator': {'saturation': {'limit': [1.0, 0.0, 1.0]}}}, 'limit'),
        ({'actuator': {'delay_periods': -1}}, 'delay_periods'),
        ({'actuator': {'lag': 1}}, 'actuator.lag'),
    ],
)
def test_bad_non_ideality_keys_are_refused_naming_the_key(overrides, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(overrides)


def test_the_controller_sees_the_measured_state_and_the_record_the_true_one():
    scenario = scenario_with(duration=0.01, sensor=NOISE)
    noisy = run_offline(scenario, make_controller('pid', scenario))
    ideal = run_offline(scenario_with(duration=0.01), make_controller('pid', scenario))
    np.testing.assert_array_equal(noisy.q[0], ideal.q[0])  # the same true initial state
    noise = scenario.make_sensor().noise[0]  # (q, dq) noise of tick 0
    kp, ki, kd = 20.0, 2.0, 30.0
    expected = ideal.tau[0] - (kp + ki * scenario.period) * noise[0] - kd * noise[1]
    np.testing.assert_allclose(noisy.tau[0], expected, rtol=0, atol=1e-12)
