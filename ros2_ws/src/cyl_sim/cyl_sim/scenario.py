"""Scenarios: the paper's simulation set-up, kept in YAML, validated key by key.

``load_scenario('paper')``, ``load_scenario('nominal')`` or ``load_scenario('my.yaml')``; a file is merged over
``paper.yaml`` (its ``trajectory`` is merged key by key when of the same type, else replaces the paper's). Every problem raises ``ScenarioError``
with one line naming the key and what is allowed.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from . import trajectories
from .integrator import Plant
from .model import Disturbances, Manipulator, ManipulatorParameters

SCENARIO_DIR = Path(__file__).parent / 'scenarios'
BUILTIN_SCENARIOS = ('paper', 'nominal')

TRAJECTORY_KEYS = {
    'sinusoid': {'type', 'offset', 'amplitude', 'frequency', 'phase'},
    'sum_of_sines': {'type', 'offset', 'terms'},
    'quintic': {'type', 'start', 'goal', 'duration', 'start_time'},
}


class ScenarioError(ValueError):
    """A scenario key is unknown, of the wrong type or out of range."""


def _read_yaml(path: Path) -> dict:
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as error:
        raise ScenarioError(f'cannot read scenario file {path}: {error.strerror}') from None
    except yaml.YAMLError as error:
        raise ScenarioError(f'scenario file {path} is not valid YAML: {error}') from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ScenarioError(f'scenario file {path} must hold a mapping of keys, got {type(data).__name__}')
    return data


def _kind(value) -> str:
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, (int, float)):
        return 'number'
    if isinstance(value, list):
        return 'list of 3 numbers'
    return type(value).__name__


def _merge_checked(base: dict, override: dict, prefix: str = '') -> dict:
    """``override`` merged into a copy of ``base``; keys and value kinds must exist in ``base``."""
    merged = copy.deepcopy(base)
    for key, value in override.items():
        path = f'{prefix}{key}'
        if key not in base:
            raise ScenarioError(f"unknown scenario key '{path}'; allowed: {', '.join(sorted(base))}")
        if path == 'trajectory':
            same_type = isinstance(value, dict) and value.get('type', base[key].get('type')) == base[key].get('type')
            merged[key] = base[key] | value if same_type else value
        elif path.endswith('.terms'):
            merged[key] = value
        elif isinstance(base[key], dict):
            if not isinstance(value, dict):
                raise ScenarioError(f"scenario key '{path}' must be a mapping with keys: {', '.join(sorted(base[key]))}")
            merged[key] = _merge_checked(base[key], value, path + '.')
        else:
            expected = _kind(base[key])
            if _kind(value) != expected or (isinstance(value, list) and len(value) != len(base[key])):
                raise ScenarioError(f"scenario key '{path}' must be a {expected}, got {value!r}")
            merged[key] = value
    return merged


def resolve_config(source: str | Path | dict, overrides: dict | None = None) -> dict:
    """The full, validated scenario mapping for a built-in name, a YAML path or a mapping, with ``overrides``
    (a partial mapping) merged over it."""
    paper = _read_yaml(SCENARIO_DIR / 'paper.yaml')
    if isinstance(source, dict):
        override = source
    elif str(source) in BUILTIN_SCENARIOS:
        override = _read_yaml(SCENARIO_DIR / f'{source}.yaml')
    else:
        path = Path(source)
        if path.suffix not in ('.yaml', '.yml'):
            raise ScenarioError(f"scenario must be one of {', '.join(BUILTIN_SCENARIOS)} or a .yaml file, got {source!r}")
        override = _read_yaml(path)
        override.setdefault('name', path.stem)
    config = _merge_checked(paper, override)
    if overrides:
        config = _merge_checked(config, overrides)
    _check_trajectory_keys(config['trajectory'])
    return config


def _check_trajectory_keys(config) -> None:
    if not isinstance(config, dict) or config.get('type') not in TRAJECTORY_KEYS:
        kind = config.get('type') if isinstance(config, dict) else config
        raise ScenarioError(f"scenario key 'trajectory.type' must be one of {', '.join(TRAJECTORY_KEYS)}, got {kind!r}")
    unknown = set(config) - TRAJECTORY_KEYS[config['type']]
    if unknown:
        raise ScenarioError(f"unknown scenario key 'trajectory.{sorted(unknown)[0]}' for type {config['type']}; "
                            f"allowed: {', '.join(sorted(TRAJECTORY_KEYS[config['type']]))}")


@dataclass(frozen=True)
class DesignUncertainty:
    """The uncertainty bounds (Eq. 7) a robust controller is designed for."""

    mass_scale: float         #: relative error bound on J13, m2, m3
    viscous: float            #: bound on each F_d entry
    static: float             #: bound on each F_s entry
    external: tuple           #: bound on |T_d| per joint
    radial_max: float         #: largest q2 [m]
    speed_max: float          #: bound on every joint speed


@dataclass(frozen=True)
class Scenario:
    """Everything one closed-loop run needs besides the controller."""

    name: str
    duration: float               #: [s]
    period_ns: int                #: control period [ns]
    substeps: int
    q0: np.ndarray
    dq0: np.ndarray
    nominal: ManipulatorParameters  #: what the controllers know
    plant: Manipulator              #: the true robot
    trajectory: object              #: has sample(t) -> (q_d, dq_d, ddq_d)
    design_uncertainty: DesignUncertainty
    config: dict                    #: the resolved YAML mapping

    @property
    def num_ticks(self) -> int:
        """N: the run has control ticks k = 0..N."""
        return int(round(self.duration * 1e9 / self.period_ns))

    @property
    def period(self) -> float:
        """Control period [s]."""
        return self.period_ns / 1e9

    def make_plant(self) -> Plant:
        """The true plant at the initial state."""
        return Plant(self.plant, self.period_ns, self.q0, self.dq0, self.substeps)

    @property
    def uncertain(self) -> bool:
        """True when the plant differs from the nominal model (masses, friction or disturbance)."""
        d = self.plant.disturbances
        return self.plant.params != self.nominal or any(any(v) for v in (d.viscous, d.static, d.external))


def _positive(config: dict, key: str) -> float:
    value = config[key]
    if not (math.isfinite(value) and value > 0):
        raise ScenarioError(f"scenario key '{key}' must be positive, got {value!r}")
    return float(value)


def _term(config: dict, name: str, field: str) -> tuple:
    term = config['disturbances'][name]
    return tuple(term[field]) if term['enabled'] else (0.0, 0.0, 0.0)


def build_scenario(config: dict) -> Scenario:
    """A ``Scenario`` from a resolved mapping (``resolve_config``)."""
    duration = _positive(config, 'duration')
    period = _positive(config, 'control_period')
    period_ns = round(period * 1e9)
    if abs(period_ns - period * 1e9) > 1e-6 or period_ns < 1:
        raise ScenarioError(f"scenario key 'control_period' must be a whole number of nanoseconds, got {period!r}")
    if abs(round(duration * 1e9 / period_ns) * period_ns - duration * 1e9) > 1.0:
        raise ScenarioError(f"scenario key 'duration' must be a whole number of control periods, got {duration!r}")
    substeps = config['substeps']
    if not isinstance(substeps, int) or substeps < 1:
        raise ScenarioError(f"scenario key 'substeps' must be a positive integer, got {substeps!r}")
    scale = _positive(config, 'true_mass_scale')
    try:
        nominal = ManipulatorParameters(**config['nominal'])
        disturbances = Disturbances(viscous=_term(config, 'viscous', 'coefficients'),
                                    static=_term(config, 'static', 'coefficients'),
                                    external=_term(config, 'external', 'amplitude'))
        trajectory = trajectories.from_config(config['trajectory'])
    except (TypeError, KeyError, ValueError) as error:
        raise ScenarioError(f'invalid scenario: {error}') from None
    bounds = dict(config['design_uncertainty'])
    bounds['external'] = tuple(bounds['external'])
    for key, value in bounds.items():
        if min(np.atleast_1d(value)) < 0:
            raise ScenarioError(f"scenario key 'design_uncertainty.{key}' must be non-negative, got {value!r}")
    return Scenario(name=str(config['name']), duration=duration, period_ns=period_ns, substeps=substeps,
                    q0=np.array(config['initial']['q'], dtype=float), dq0=np.array(config['initial']['dq'], dtype=float),
                    nominal=nominal, plant=Manipulator(nominal.scaled(scale), disturbances), trajectory=trajectory,
                    design_uncertainty=DesignUncertainty(**bounds), config=config)


def load_scenario(source: str | Path | dict = 'paper') -> Scenario:
    """Resolve and build a scenario: 'paper', 'nominal', a YAML path, or a mapping merged over 'paper'."""
    return build_scenario(resolve_config(source))


#: What each scenario key means (with units): the descriptions of the nodes' declared ROS parameters.
SCENARIO_KEY_DOCS = {
    'duration': 'run length [s]',
    'control_period': 'control and zero-order-hold period [s], a whole number of nanoseconds',
    'substeps': 'RK4 sub-steps per control period',
    'initial.q': 'initial joint positions [rad, m, m]',
    'initial.dq': 'initial joint velocities [rad/s, m/s, m/s]',
    'nominal.J13': 'nominal base inertia J13 [kg m^2] (known to the controllers)',
    'nominal.m2': 'nominal radial link mass m2 [kg]',
    'nominal.m3': 'nominal vertical link mass m3 [kg]',
    'nominal.g': 'gravitational acceleration [m/s^2]',
    'true_mass_scale': "the plant's J13, m2, m3 = true_mass_scale x nominal (mass parameter variation)",
    'disturbances.viscous.enabled': 'viscous friction F_d dq on (Eq. 34)',
    'disturbances.viscous.coefficients': 'F_d diagonal [N s/m, N m s/rad]',
    'disturbances.static.enabled': 'static friction F_s sign(dq) on (Eq. 35)',
    'disturbances.static.coefficients': 'F_s per joint [N m, N]',
    'disturbances.external.enabled': 'external disturbance T_d on (Eq. 36)',
    'disturbances.external.amplitude': 'T_d = [a1 sin t, a2, a3] amplitudes [N m, N]',
    'trajectory.type': 'reference kind: sinusoid, sum_of_sines or quintic',
    'trajectory.offset': 'reference offset [rad, m, m]',
    'trajectory.amplitude': 'sinusoid amplitude per joint [rad, m, m]',
    'trajectory.frequency': 'sinusoid angular frequency [rad/s]',
    'trajectory.phase': 'sinusoid phase [rad]',
    'trajectory.start': 'quintic start position [rad, m, m]',
    'trajectory.goal': 'quintic goal position [rad, m, m]',
    'trajectory.duration': 'quintic move duration [s]',
    'trajectory.start_time': 'quintic start time [s]',
    'design_uncertainty.mass_scale': 'robust design: relative mass error bound s',
    'design_uncertainty.viscous': 'robust design: bound on each F_d entry',
    'design_uncertainty.static': 'robust design: bound on each F_s entry',
    'design_uncertainty.external': 'robust design: bound on |T_d| per joint',
    'design_uncertainty.radial_max': 'robust design: largest radial extension q2 [m]',
    'design_uncertainty.speed_max': 'robust design: bound on every joint speed',
}


def flatten(config: dict, prefix: str = '') -> dict:
    """Dotted keys to leaf values (lists as float lists) for every key of SCENARIO_KEY_DOCS present in ``config``."""
    flat = {}
    for key, value in config.items():
        path = prefix + key
        if isinstance(value, dict):
            flat.update(flatten(value, path + '.'))
        elif path in SCENARIO_KEY_DOCS:
            flat[path] = [float(v) for v in value] if isinstance(value, list) else value
    return flat


def unflatten(flat: dict) -> dict:
    """The nested mapping of dotted keys (inverse of ``flatten``)."""
    nested: dict = {}
    for path, value in flat.items():
        *parents, leaf = path.split('.')
        node = nested
        for parent in parents:
            node = node.setdefault(parent, {})
        node[leaf] = value
    return nested
