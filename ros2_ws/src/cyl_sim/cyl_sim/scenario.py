"""
Scenarios: the paper's simulation set-up, kept in YAML, validated key by key.

``load_scenario('paper')``, ``load_scenario('nominal')`` or ``load_scenario('my.yaml')``; a file is
merged over ``paper.yaml`` (its ``trajectory`` is merged key by key when of the same type, else
replaces the paper's). Each key's type and range are those of the scenario's parameter schema
(``parameters/scenario.yaml``). Every problem raises ``ScenarioError`` with one line naming the key
and what is allowed.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
import json
from pathlib import Path

from cyl_msgs_util import bounded_yaml
from cyl_msgs_util.parameters import package_schema, ParameterError
import numpy as np
import yaml

from . import trajectories
from .actuation import Actuator, actuator_of
from .integrator import Plant
from .model import Disturbances, Manipulator, ManipulatorParameters
from .sensing import Sensor, sensor_of


SCENARIO_DIR = Path(__file__).parent / 'scenarios'
BUILTIN_SCENARIOS = ('paper', 'nominal')
#: Every scenario key's type, range and description, and ``scenario``: a node's base scenario
SCENARIO_PARAMETERS = package_schema('cyl_sim', 'scenario')

TRAJECTORY_KEYS = {
    'sinusoid': {'type', 'offset', 'amplitude', 'frequency', 'phase'},
    'sum_of_sines': {'type', 'offset', 'terms'},
    'quintic': {'type', 'start', 'goal', 'duration', 'start_time'},
}


class ScenarioError(ParameterError):
    """A scenario key is unknown, of the wrong type or out of range."""


def _read_yaml(path: Path) -> dict:
    try:
        data = bounded_yaml.read(path)
    except OSError as error:
        raise ScenarioError(f'cannot read scenario file {path}: {error.strerror}') from None
    except bounded_yaml.YamlLimitError as error:
        raise ScenarioError(f'scenario file refused: {error}') from None
    except yaml.YAMLError as error:
        reason = ' '.join(str(error).split())  # PyYAML's message spans lines
        raise ScenarioError(f'scenario file {path} is not valid YAML: {reason}') from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ScenarioError(
            f'scenario file {path} must hold a mapping of keys, got {type(data).__name__}'
        )
    return data


def checked_value(path: str, value):
    """
    Return ``value`` of the scenario key ``path`` checked against the schema.

    A refused value raises ScenarioError naming the key.
    """
    try:
        return SCENARIO_PARAMETERS[path].check(value, f"scenario key '{path}'")
    except ParameterError as error:
        raise ScenarioError(str(error)) from None


def _merge_checked(base: dict, override: dict, prefix: str = '') -> dict:
    """
    Return ``override`` merged into a copy of ``base``.

    Keys must exist in ``base``, values fit the schema.
    """
    merged = copy.deepcopy(base)
    for key, value in override.items():
        path = f'{prefix}{key}'
        if key not in base:
            raise ScenarioError(
                f"unknown scenario key '{path}'; allowed: {', '.join(sorted(base))}"
            )
        if path == 'trajectory':
            same_type = isinstance(value, dict) and value.get(
                'type', base[key].get('type')
            ) == base[key].get('type')
            merged[key] = base[key] | value if same_type else value
        elif isinstance(base[key], dict):
            if not isinstance(value, dict):
                raise ScenarioError(
                    f"scenario key '{path}' must be a mapping with keys: "
                    f"{', '.join(sorted(base[key]))}"
                )
            merged[key] = _merge_checked(base[key], value, path + '.')
        else:
            checked_value(path, value)
            merged[key] = value
    return merged


def resolve_config(source: str | Path | dict) -> dict:
    """
    Return the full, validated scenario mapping for a built-in name, a YAML path or a mapping.

    Each is merged over paper.
    """
    paper = _read_yaml(SCENARIO_DIR / 'paper.yaml')
    if isinstance(source, dict):
        override = source
    elif str(source) in BUILTIN_SCENARIOS:
        override = _read_yaml(SCENARIO_DIR / f'{source}.yaml')
    else:
        path = Path(source)
        if path.suffix not in ('.yaml', '.yml'):
            raise ScenarioError(
                f'scenario must be one of {", ".join(BUILTIN_SCENARIOS)} or a .yaml file, got '
                f'{source!r}'
            )
        override = _read_yaml(path)
        override.setdefault('name', path.stem)
    return merge_config(paper, override)


def merge_config(config: dict, overrides: dict) -> dict:
    """Return ``overrides`` (a partial mapping) merged over the resolved ``config``, validated."""
    merged = _merge_checked(config, overrides)
    _check_trajectory(merged['trajectory'])
    return merged


def scenario_key(key: str):
    """
    Return the schema entry (a ``ParameterSpec``) of the dotted scenario key ``key``.

    ``key`` names a value of a scenario file (``true_mass_scale``,
    ``disturbances.external.amplitude``); anything else raises ScenarioError listing the keys.
    """
    if key == 'scenario' or key not in SCENARIO_PARAMETERS.names:
        allowed = ', '.join(name for name in SCENARIO_PARAMETERS.names if name != 'scenario')
        raise ScenarioError(f"unknown scenario key '{key}'; allowed: {allowed}")
    return SCENARIO_PARAMETERS[key]


def config_value(config: dict, key: str):
    """Return the value of the dotted ``key`` in a scenario mapping (KeyError when it has none)."""
    node = config
    for name in key.split('.'):
        node = node[name]
    return node


def parse_setting(text: str) -> tuple:
    """
    Return (key, value) of ``KEY=VALUE``: a dotted scenario key and a YAML value.

    Numbers in any Python spelling (``1e-05`` too, which YAML 1.1 reads as text) and lists
    (``[1.0, 0.5, 0.5]``) are numbers; the key is checked by ``settings_overrides``.
    """
    key, sep, value = text.partition('=')
    if not sep or not key.strip():
        raise ScenarioError(f'expected KEY=VALUE (a dotted scenario key), got {text!r}')
    try:
        return key.strip(), json.loads(value)
    except ValueError:
        return key.strip(), yaml.safe_load(value)


def settings_overrides(settings) -> dict:
    """
    Return the nested override mapping of (dotted key, value) pairs, each checked by the schema.

    ``[('disturbances.external.amplitude', [1, 2, 3])]`` gives
    ``{'disturbances': {'external': {'amplitude': [1, 2, 3]}}}``; a later pair of the same key
    wins. Merge it with ``merge_config``, which checks the mapping as a whole.
    """
    tree = {}
    for key, value in settings:
        scenario_key(key)
        checked_value(key, value)
        *parents, leaf = key.split('.')
        node = tree
        for name in parents:
            node = node.setdefault(name, {})
        node[leaf] = value
    return tree


def _check_trajectory(config) -> None:
    if not isinstance(config, dict):
        raise ScenarioError(f"scenario key 'trajectory' must be a mapping, got {config!r}")
    kind = checked_value('trajectory.type', config.get('type'))
    unknown = set(config) - TRAJECTORY_KEYS[kind]
    if unknown:
        raise ScenarioError(
            f"unknown scenario key 'trajectory.{sorted(unknown)[0]}' for type {kind}; allowed: "
            f'{", ".join(sorted(TRAJECTORY_KEYS[kind]))}'
        )
    for key, value in config.items():
        if key != 'terms':  # a list of mappings, checked by trajectories.from_config
            checked_value(f'trajectory.{key}', value)


@dataclass(frozen=True)
class DesignUncertainty:
    """The uncertainty bounds (Eq. 7) a robust controller is designed for."""

    mass_scale: float  #: relative error bound on J13, m2, m3
    viscous: float  #: bound on each F_d entry
    static: float  #: bound on each F_s entry
    external: tuple  #: bound on |T_d| per joint
    radial_max: float  #: largest q2 [m]
    speed_max: float  #: bound on every joint speed


@dataclass(frozen=True)
class Scenario:
    """Everything one closed-loop run needs besides the controller."""

    name: str
    duration: float  #: [s]
    period_ns: int  #: control period [ns]
    substeps: int
    q0: np.ndarray
    dq0: np.ndarray
    nominal: ManipulatorParameters  #: what the controllers know
    plant: Manipulator  #: the true robot
    trajectory: object  #: has sample(t) -> (q_d, dq_d, ddq_d)
    design_uncertainty: DesignUncertainty
    config: dict  #: the resolved YAML mapping

    @property
    def num_ticks(self) -> int:
        """N: the run has control ticks k = 0..N."""
        return int(round(self.duration * 1e9 / self.period_ns))

    @property
    def period(self) -> float:
        """Control period [s]."""
        return self.period_ns / 1e9

    def make_plant(self) -> Plant:
        """Return the true plant at the initial state, with the scenario's actuator."""
        return Plant(
            self.plant, self.period_ns, self.q0, self.dq0, self.substeps, self.make_actuator()
        )

    def make_actuator(self) -> Actuator:
        """Return the scenario's actuator model (``actuator`` keys; a new one, no command held)."""
        return actuator_of(self.config['actuator'])

    def make_sensor(self) -> Sensor:
        """Return the scenario's sensor model (``sensor`` keys), noise drawn for ticks 0..N."""
        return sensor_of(self.config['sensor'], self.num_ticks)

    @property
    def mass_ratio(self) -> float:
        """
        Return the largest eigenvalue of M0(q)^-1 M(q) over q: how much heavier the plant is.

        M and M0 are diagonal (Eq. 31), their entries J13 + P q2^2, P, m3 (P = m2 + 4 m3); the
        first's ratio lies between those of J13 and P, so the largest ratio of J13, P, m3 bounds
        it (and equals ``true_mass_scale`` when J13, m2, m3 are scaled alike).
        """
        true, nominal = self.plant.params, self.nominal
        return max(
            true.J13 / nominal.J13, true.radial_mass / nominal.radial_mass, true.m3 / nominal.m3
        )

    @property
    def outside_design_bound(self) -> bool:
        """
        Return True when the true masses leave the design bound of ``design_uncertainty``.

        The bound is |true / nominal - 1| <= ``design_uncertainty.mass_scale`` for J13, m2, m3.
        """
        true, nominal = self.plant.params, self.nominal
        bound = self.design_uncertainty.mass_scale
        return any(
            abs(getattr(true, name) / getattr(nominal, name) - 1.0) > bound + 1e-12
            for name in ('J13', 'm2', 'm3')
        )

    @property
    def uncertain(self) -> bool:
        """
        Return True when the plant differs from the nominal model.

        It differs in masses, friction or disturbance.
        """
        d = self.plant.disturbances
        return self.plant.params != self.nominal or any(
            any(v) for v in (d.viscous, d.static, d.external)
        )


def _term(config: dict, name: str, field: str) -> tuple:
    term = config['disturbances'][name]
    return tuple(term[field]) if term['enabled'] else (0.0, 0.0, 0.0)


def build_scenario(config: dict) -> Scenario:
    """Build a ``Scenario`` from a resolved mapping (``resolve_config``)."""
    duration, period = float(config['duration']), float(config['control_period'])
    period_ns = round(period * 1e9)
    if abs(period_ns - period * 1e9) > 1e-6 or period_ns < 1:
        raise ScenarioError(
            f"scenario key 'control_period' must be a whole number of nanoseconds, got {period!r}"
        )
    if abs(round(duration * 1e9 / period_ns) * period_ns - duration * 1e9) > 1.0:
        raise ScenarioError(
            f"scenario key 'duration' must be a whole number of control periods, got {duration!r}"
        )
    substeps, scale = config['substeps'], float(config['true_mass_scale'])
    try:
        nominal = ManipulatorParameters(**config['nominal'])
        disturbances = Disturbances(
            viscous=_term(config, 'viscous', 'coefficients'),
            static=_term(config, 'static', 'coefficients'),
            external=_term(config, 'external', 'amplitude'),
        )
        trajectory = trajectories.from_config(config['trajectory'])
    except (TypeError, KeyError, ValueError) as error:
        raise ScenarioError(f'invalid scenario: {error}') from None
    bounds = dict(config['design_uncertainty'])
    bounds['external'] = tuple(bounds['external'])
    return Scenario(
        name=str(config['name']),
        duration=duration,
        period_ns=period_ns,
        substeps=substeps,
        q0=np.array(config['initial']['q'], dtype=float),
        dq0=np.array(config['initial']['dq'], dtype=float),
        nominal=nominal,
        plant=Manipulator(nominal.scaled(scale), disturbances),
        trajectory=trajectory,
        design_uncertainty=DesignUncertainty(**bounds),
        config=config,
    )


def load_scenario(source: str | Path | dict = 'paper') -> Scenario:
    """
    Resolve and build a scenario.

    The scenario is 'paper', 'nominal', a YAML path, or a mapping merged over 'paper'.
    """
    return build_scenario(resolve_config(source))
