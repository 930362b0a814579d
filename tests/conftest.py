"""Shared fixtures: scenarios, and an excited disturbance-free scenario for parameter estimation."""
import pytest

from cyl_sim.scenario import load_scenario

DISTURBANCES_OFF = {'viscous': {'enabled': False}, 'static': {'enabled': False}, 'external': {'enabled': False}}
EXCITING_TRAJECTORY = {
    'type': 'sum_of_sines', 'offset': [0.0, 0.4, 0.3],
    'terms': [{'amplitude': [0.5, 0.1, 0.1], 'frequency': 1.0},
              {'amplitude': [0.3, 0.05, 0.08], 'frequency': 2.7, 'phase': 0.5},
              {'amplitude': [0.2, 0.05, 0.05], 'frequency': 5.3}],
}


@pytest.fixture(scope='session')
def paper():
    return load_scenario('paper')


@pytest.fixture(scope='session')
def nominal():
    return load_scenario('nominal')


@pytest.fixture(scope='session')
def excited():
    """Masses 1.2 x nominal, no friction or T_d, a three-frequency reference, starting on it."""
    scenario = load_scenario({'name': 'excited', 'true_mass_scale': 1.2, 'disturbances': DISTURBANCES_OFF,
                              'trajectory': EXCITING_TRAJECTORY, 'duration': 20.0})
    q, dq, _ = scenario.trajectory.sample(0.0)
    return load_scenario(scenario.config | {'initial': {'q': q.tolist(), 'dq': dq.tolist()}})


@pytest.fixture
def ros_domain(monkeypatch):
    """A DDS domain of this test's own (also exported for subprocesses), discovery kept on localhost."""
    import random
    domain = random.Random().randrange(30, 230)
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return domain


def short(scenario, duration):
    """``scenario`` cut to ``duration`` seconds."""
    return load_scenario(scenario.config | {'duration': duration})
