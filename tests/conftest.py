"""
Shared fixtures and helpers of the tests.

Fixtures: scenarios, an excited disturbance-free scenario, DDS domains, node executables;
helpers: exact CDR bytes of rclpy messages and field comparisons against rosbags' decoded ones.
"""

import array
import itertools
import os
from pathlib import Path
import random
import signal
import subprocess
import sys

from cyl_msgs_util.bag_reader import jazzy_typestore
from cyl_sim.scenario import load_scenario
import numpy as np
import pytest


DISTURBANCES_OFF = {
    'viscous': {'enabled': False},
    'static': {'enabled': False},
    'external': {'enabled': False},
}
EXCITING_TRAJECTORY = {
    'type': 'sum_of_sines',
    'offset': [0.0, 0.4, 0.3],
    'terms': [
        {'amplitude': [0.5, 0.1, 0.1], 'frequency': 1.0},
        {'amplitude': [0.3, 0.05, 0.08], 'frequency': 2.7, 'phase': 0.5},
        {'amplitude': [0.2, 0.05, 0.05], 'frequency': 5.3},
    ],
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
    scenario = load_scenario(
        {
            'name': 'excited',
            'true_mass_scale': 1.2,
            'disturbances': DISTURBANCES_OFF,
            'trajectory': EXCITING_TRAJECTORY,
            'duration': 20.0,
        }
    )
    q, dq, _ = scenario.trajectory.sample(0.0)
    return load_scenario(scenario.config | {'initial': {'q': q.tolist(), 'dq': dq.tolist()}})


# Domains 1-101 keep Fast DDS's ports (7400 + 250 d + ...) below Linux's ephemeral range; each test
# of a session takes the next one, from a random start, so no two tests of a run (or a killed one's
# leftovers) meet. CYL_TEST_DOMAINS=FIRST-LAST narrows the range, so that test sessions run at once
# (one per checkout) keep apart.
FIRST_DOMAIN, LAST_DOMAIN = map(int, os.environ.get('CYL_TEST_DOMAINS', '1-101').split('-'))
DOMAINS = itertools.count(random.Random().randrange(LAST_DOMAIN - FIRST_DOMAIN + 1))


def next_domain() -> int:
    """Return the next DDS domain of this test session's range."""
    return FIRST_DOMAIN + next(DOMAINS) % (LAST_DOMAIN - FIRST_DOMAIN + 1)


@pytest.fixture
def ros_domain(monkeypatch):
    """
    Return a DDS domain of this test's own, discovery kept on localhost.

    The domain is also exported for subprocesses.
    """
    domain = next_domain()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return domain


def short(scenario, duration):
    """``scenario`` cut to ``duration`` seconds."""
    return load_scenario(scenario.config | {'duration': duration})


VENV_BIN = Path(sys.executable).parent


class NodeProcess:
    """
    A node executable started through ``ros2 run``.

    Its output goes to a file (a pipe nobody reads can fill and stall the node), read back by
    :meth:`output` for failure messages.
    """

    def __init__(self, log_dir: Path, package: str, executable: str, *arguments: str):
        self.log = Path(log_dir) / f'{executable}-{os.urandom(3).hex()}.log'
        with open(self.log, 'w') as stream:
            self.process = subprocess.Popen(
                [str(VENV_BIN / 'ros2'), 'run', package, executable, *arguments],
                stdout=stream,
                stderr=subprocess.STDOUT,
                text=True,
            )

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


def type_name_of(message) -> str:
    """``'pkg/msg/Type'`` of an rclpy message (its class lives in ``pkg.msg._type``)."""
    return f'{type(message).__module__.split(".")[0]}/msg/{type(message).__name__}'


def as_rosbags(message):
    """
    Return the rclpy message ``message`` as the equal object of rosbags' Jazzy type store.

    Nested messages are converted, numeric sequences become numpy arrays.
    """
    fields = {}
    for field, field_type in message.get_fields_and_field_types().items():
        value = getattr(message, field)
        if '/' not in field_type:
            numeric = isinstance(value, (array.array, np.ndarray))
            fields[field] = np.asarray(value) if numeric else value
        elif field_type.startswith('sequence<') or field_type.endswith(']'):
            fields[field] = [as_rosbags(item) for item in value]
        else:
            fields[field] = as_rosbags(value)
    return jazzy_typestore().types[type_name_of(message)](**fields)


def wire_cdr(message) -> bytes:
    """
    Return the CDR payload of rclpy message ``message`` as a raw subscription receives it.

    The payload has the exact length a raw subscription receives (and the recorder stores);
    alignment bytes are zero.

    ``rclpy.serialization.serialize_message`` is no substitute: rmw_fastrtps returns its size
    estimate as the length, so a JointTrajectory ends with 12 unused bytes per point, which
    rosbags' deserialize_cdr refuses.
    """
    return bytes(jazzy_typestore().serialize_cdr(as_rosbags(message), type_name_of(message)))


def assert_same_fields(expected, actual, where='msg'):
    """
    Assert that every field of ``expected`` equals the same-named attribute of ``actual``.

    ``expected`` is an rclpy message, ``actual`` a rosbags or rclpy message; fields are compared
    recursively.
    """
    for field in expected.get_fields_and_field_types():
        want, got, path = getattr(expected, field), getattr(actual, field), f'{where}.{field}'
        if hasattr(want, 'get_fields_and_field_types'):
            assert_same_fields(want, got, path)
        elif isinstance(want, (list, array.array, np.ndarray)):
            assert len(want) == len(got), path
            for index, (want_item, got_item) in enumerate(zip(want, got)):
                if hasattr(want_item, 'get_fields_and_field_types'):
                    assert_same_fields(want_item, got_item, f'{path}[{index}]')
                else:
                    assert want_item == got_item, f'{path}[{index}]'
        else:
            assert want == got, path
