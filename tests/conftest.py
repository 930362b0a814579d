"""Shared fixtures: scenarios, an excited disturbance-free scenario, DDS domains, node executables."""
import itertools
import os
import random
import signal
import subprocess
import sys
from pathlib import Path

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


# Domains 1-101 keep Fast DDS's ports (7400 + 250 d + ...) below Linux's ephemeral range; each test of a
# session takes the next one, from a random start, so no two tests of a run (or a killed one's leftovers) meet.
DOMAINS = itertools.count(random.Random().randrange(101))


@pytest.fixture
def ros_domain(monkeypatch):
    """A DDS domain of this test's own (also exported for subprocesses), discovery kept on localhost."""
    domain = 1 + next(DOMAINS) % 101
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return domain


def short(scenario, duration):
    """``scenario`` cut to ``duration`` seconds."""
    return load_scenario(scenario.config | {'duration': duration})


VENV_BIN = Path(sys.executable).parent


class NodeProcess:
    """A node executable started through ``ros2 run``; its output goes to a file (a pipe nobody reads can fill
    and stall the node), read back by :meth:`output` for failure messages."""

    def __init__(self, log_dir: Path, package: str, executable: str, *arguments: str):
        self.log = Path(log_dir) / f'{executable}-{os.urandom(3).hex()}.log'
        with open(self.log, 'w') as stream:
            self.process = subprocess.Popen([str(VENV_BIN / 'ros2'), 'run', package, executable, *arguments],
                                            stdout=stream, stderr=subprocess.STDOUT, text=True)

    def output(self) -> str:
        return f'--- {self.log.name}\n{self.log.read_text()}'

    def stop(self, timeout: float = 10.0) -> None:
        """SIGINT, then SIGKILL if it has not ended within ``timeout`` s."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
        try:
            self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
