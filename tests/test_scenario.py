"""Scenario files: the paper's set-up, merging, and one-line errors naming the key."""

from cyl_sim.scenario import load_scenario, ScenarioError
import numpy as np
import pytest


def test_paper_scenario(paper):
    assert paper.num_ticks == 10_000 and paper.period_ns == 1_000_000 and paper.uncertain
    assert paper.plant.params.J13 == pytest.approx(1.2) and paper.plant.params.m3 == pytest.approx(
        1.2
    )
    assert paper.nominal.m2 == 1.0 and paper.plant.disturbances.external == (10.0, 10.0, 10.0)
    q_d, dq_d, ddq_d = paper.trajectory.sample(np.pi / 2)
    assert np.allclose(q_d, [0.5, 0.5, 0.4]) and np.allclose(dq_d, 0.0, atol=1e-12)
    assert np.allclose(ddq_d, [-0.5, -0.1, -0.1])


def test_nominal_scenario_has_no_uncertainty(nominal):
    assert not nominal.uncertain and nominal.plant.params == nominal.nominal
    assert nominal.design_uncertainty.mass_scale == 0.2


def test_user_file_is_merged_over_paper(tmp_path):
    path = tmp_path / 'short.yaml'
    path.write_text(
        'duration: 2.0\ntrajectory: {type: quintic, start: [0, 0.3, 0.2], goal: [1, 0.5, 0.4], '
        'duration: 1.5}\n'
    )
    scenario = load_scenario(path)
    assert scenario.name == 'short' and scenario.num_ticks == 2000 and scenario.uncertain
    q_d, dq_d, _ = scenario.trajectory.sample(1.5)
    assert np.allclose(q_d, [1, 0.5, 0.4]) and np.allclose(dq_d, 0)
    q_mid, dq_mid, ddq_mid = scenario.trajectory.sample(0.75)
    assert np.allclose(q_mid, [0.5, 0.4, 0.3]) and np.allclose(ddq_mid, 0, atol=1e-12)


@pytest.mark.parametrize(
    'text, message',
    [
        (
            'durtion: 3',
            "unknown scenario key 'durtion'; allowed: actuator, control_period, "
            'design_uncertainty',
        ),
        ('nominal: {J13: fast}', "scenario key 'nominal.J13' must be a number"),
        ('initial: {q: [1, 2]}', "scenario key 'initial.q' must be a list of 3 numbers"),
        (
            'disturbances: {static: {active: true}}',
            "unknown scenario key 'disturbances.static.active'; allowed: coefficients, enabled",
        ),
        ('duration: -1', "scenario key 'duration' must be positive"),
        ('control_period: 0.00100000005', 'whole number of nanoseconds'),
        ('trajectory: {type: spline}', "'trajectory.type' must be one of sinusoid"),
        (
            'trajectory: {type: sinusoid, offset: [0, 0, 0], amplitude: 1, speed: 2}',
            "unknown scenario key 'trajectory.speed'",
        ),
        ('nominal: {m3: -1.0}', 'm3 must be a positive'),
        ('[1, 2]', 'must hold a mapping'),
        ('a: [', 'not valid YAML'),
    ],
)
def test_bad_scenario_files_name_the_problem(tmp_path, text, message):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ScenarioError, match=message.replace('[', r'\[').replace('(', r'\(')):
        load_scenario(path)


def test_unknown_scenario_name():
    with pytest.raises(ScenarioError, match='must be one of paper, nominal or a .yaml file'):
        load_scenario('papr')
