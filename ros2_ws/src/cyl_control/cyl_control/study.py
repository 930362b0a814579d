"""
Monte Carlo robustness study: controllers over random scenarios, as tasks for Dask workers.

A study spec (YAML, or the flags of ``cyl study``) names a base scenario, fixed overrides
(``set``), distributions over scenario keys, the controllers, the number of samples and a seed:

    name: mass_beyond_design
    scenario: paper
    samples: 200
    seed: 1
    set: {duration: 2.0}
    distributions:
      true_mass_scale: {uniform: [0.6, 1.8]}
      disturbances.external.amplitude[0]: {normal: [10.0, 2.0]}
    controllers: [robust:sign, robust:linear, pid]    # default: every registered controller
    error_threshold: 0.05

A key is a dotted scenario key of the scenario schema (``cyl_sim/parameters/scenario.yaml``),
``KEY[i]`` one entry of an array key; a distribution is ``uniform: [low, high]``, ``normal:
[mean, std]``, ``integers: [low, high]`` (both included) or ``choice: [values]``. Sample i draws
its values in the spec's order from ``default_rng(SeedSequence(seed, spawn_key=(i,)))`` (numpy):
the same spec gives the same samples whatever the number of samples drawn after it, the workers or
the scheduler. A controller is ``NAME`` or ``NAME:MODE`` or a mapping ``{controller: NAME, label:
..., <parameter>: value}``; ``all`` (the default) is every controller of the registry, one per mode
where the controller has modes.

Every (sample, controller) pair is one row: ``run_task`` runs a task's pairs, the controllers of
``batch.BATCH_CONTROLLERS`` as one ``batch.run_batch`` per chunk of samples (when every scenario
key the study changes is one the batch engine integrates), the others one ``engine.run_offline``
per pair. A pair whose state left the workspace or became non-finite (``diverged``), whose sampled
scenario the schema refuses (``invalid``) or whose run raised (``error``) is a row with its
status and reason. Each row holds the command that repeats it alone (``cyl run --offline ...
--set KEY=VALUE``), whose metrics equal the row's (tests/test_study.py: to 1e-9).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import math
from pathlib import Path
import re
import shlex

from cyl_msgs_util import bounded_yaml
from cyl_sim.safety import RunFailed
from cyl_sim.scenario import (
    build_scenario, config_value, merge_config, resolve_config, scenario_key, ScenarioError,
    settings_overrides
)
import numpy as np

from . import batch
from .controllers import CONTROLLERS, make_controller
from .engine import run_offline
from .metrics import compute_metrics


DISTRIBUTIONS = ('uniform', 'normal', 'integers', 'choice')
SPEC_KEYS = (
    'name', 'scenario', 'samples', 'seed', 'set', 'distributions', 'controllers',
    'error_threshold', 'chunk', 'batch_min',
)
STATUSES = ('ok', 'diverged', 'invalid', 'error')
DEFAULT_ERROR_THRESHOLD = 0.05  #: rms error bound of the robustness margin [rad / m, mixed]
DEFAULT_CHUNK = 128  #: samples per batch-engine task
#: fewest runs the batch engine integrates together: its tick costs 2-4 ms whatever the batch
#: size up to a few hundred instances, an offline run's tick 30-60 us (robust, PID; 2-core machine)
DEFAULT_BATCH_MIN = 96
#: samples of an offline task (one controller, one run per sample): tasks of 0.1 s or more, so
#: that Dask's few ms per task stay small against them
OFFLINE_SAMPLES = 4
_INDEXED = re.compile(r'^(?P<key>[^\[\]]+)\[(?P<index>\d+)\]$')


class StudyError(ValueError):
    """A study spec that cannot run: one line naming the field and what is allowed."""


@dataclass(frozen=True)
class ControllerEntry:
    """One controller configuration of a study: a label, a registered name, its constants."""

    label: str
    name: str
    params: dict = field(default_factory=dict)

    @property
    def batchable(self) -> bool:
        return self.name in batch.BATCH_CONTROLLERS

    def command_args(self) -> list:
        """Return ``cyl run``'s arguments that select this controller."""
        args = ['--controller', self.name]
        for name, value in self.params.items():
            args += ['--param', f'{name}={_text(value)}']
        return args


@dataclass(frozen=True)
class Distribution:
    """A distribution over one scenario key (``key[index]``: one entry of an array key)."""

    column: str  #: as written in the spec: ``true_mass_scale``, ``initial.q[1]``
    key: str  #: the dotted scenario key
    index: int | None
    kind: str  #: one of DISTRIBUTIONS
    arguments: tuple

    def draw(self, rng: np.random.Generator):
        """Return one value drawn with ``rng`` (a float, an int or one of the choices)."""
        if self.kind == 'uniform':
            return float(rng.uniform(*self.arguments))
        if self.kind == 'normal':
            return float(rng.normal(*self.arguments))
        if self.kind == 'integers':
            return int(rng.integers(*self.arguments, endpoint=True))
        return self.arguments[int(rng.integers(len(self.arguments)))]


@dataclass(frozen=True)
class Sample:
    """Sample ``index``: its drawn values by column and the scenario settings they make."""

    index: int
    values: dict  #: column -> drawn value
    settings: tuple  #: (dotted key, value) pairs over the study's fixed ones: ``cyl run --set``

    def config(self, base_config: dict) -> dict:
        """Return this sample's resolved scenario mapping (ScenarioError if the schema refuses)."""
        return merge_config(base_config, settings_overrides(self.settings))


@dataclass(frozen=True)
class StudySpec:
    """A validated study: see the module docstring."""

    name: str
    scenario: str  #: 'paper', 'nominal' or an absolute path of a scenario file
    base_config: dict  #: the resolved scenario with the fixed settings
    fixed: tuple  #: the fixed (dotted key, value) settings
    distributions: tuple
    controllers: tuple
    samples: int
    seed: int
    error_threshold: float
    chunk: int  #: samples per batch-engine task
    batch_min: int  #: fewest runs of one batch-engine task (smaller groups run offline)

    @property
    def runs(self) -> int:
        return self.samples * len(self.controllers)

    @property
    def uses_batch(self) -> bool:
        """Tell whether the batch engine integrates every scenario key this study changes."""
        paper = _flat(resolve_config('paper'))
        base = _flat(self.base_config)
        changed = {key for key in base if base[key] != paper.get(key)}
        changed |= {d.key for d in self.distributions}
        return all(map(batch.integrates, changed))

    def draw(self, index: int) -> Sample:
        """Return sample ``index`` (deterministic in the seed and the index alone)."""
        rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(index,)))
        values = {d.column: d.draw(rng) for d in self.distributions}
        settings = dict(self.fixed)
        for d in self.distributions:
            if d.index is None:
                settings[d.key] = values[d.column]
            else:
                entries = list(settings.get(d.key, config_value(self.base_config, d.key)))
                entries[d.index] = values[d.column]
                settings[d.key] = entries
        return Sample(index, values, tuple(settings.items()))

    def tasks(self) -> list:
        """
        Return the study's tasks, in an order fixed by the spec alone.

        Batch-engine tasks: up to ``chunk`` samples that share ``batch.SHARED_KEYS`` (duration,
        control period, ...: a batch's; every other key may differ per sample), under every
        batchable controller, when that group makes at least ``batch_min`` runs; offline tasks:
        one controller on up to ``OFFLINE_SAMPLES`` samples, one run per pair, every other pair.
        """
        samples = [self.draw(i) for i in range(self.samples)]
        batched = tuple(c for c in self.controllers if c.batchable) if self.uses_batch else ()
        groups, alone = {}, []
        for sample in samples if batched else ():
            try:
                config = sample.config(self.base_config)
            except ScenarioError:  # an invalid sample: its offline rows say why
                alone.append(sample)
                continue
            shared = json.dumps(batch.shared_part(config), sort_keys=True)
            groups.setdefault(shared, []).append(sample)
        tasks = []
        for members in groups.values():
            if len(members) * len(batched) < self.batch_min:
                alone += members
                continue
            tasks += [Task('batch', tuple(members[i:i + self.chunk]), batched)
                      for i in range(0, len(members), self.chunk)]
        alone.sort(key=lambda sample: sample.index)
        for entry in self.controllers:
            mine = alone if entry in batched else samples
            tasks += [Task('offline', tuple(mine[i:i + OFFLINE_SAMPLES]), (entry,))
                      for i in range(0, len(mine), OFFLINE_SAMPLES)]
        return tasks

    def command(self, sample: Sample, entry: ControllerEntry) -> str:
        """Return the ``cyl run --offline`` command that repeats one row alone."""
        args = ['cyl', 'run', '--offline', *entry.command_args()]
        if self.scenario != 'paper':
            args += ['--scenario', self.scenario]
        for key, value in sample.settings:
            args += ['--set', f'{key}={_text(value)}']
        return shlex.join(args)


@dataclass(frozen=True)
class Task:
    """Work for one Dask task: every (sample, controller) pair of its samples and controllers."""

    engine: str  #: 'batch' (one run_batch per scenario group) or 'offline' (one run per pair)
    samples: tuple
    controllers: tuple

    @property
    def runs(self) -> int:
        return len(self.samples) * len(self.controllers)


def _text(value) -> str:
    """Return ``value`` as ``--set`` / ``--param`` text that reads back to the same value."""
    if isinstance(value, str):
        return value
    return json.dumps(value)  # floats as repr: exact round trip


def _flat(config: dict, prefix: str = '') -> dict:
    flat = {}
    for key, value in config.items():
        if isinstance(value, dict) and f'{prefix}{key}' != 'trajectory':
            flat |= _flat(value, f'{prefix}{key}.')
        else:
            flat[f'{prefix}{key}'] = value
    return flat


# --- the spec ---------------------------------------------------------------------------------


def registry_entries() -> list:
    """Return every registered controller, one entry per mode where it has modes."""
    entries = []
    for name, cls in CONTROLLERS.items():
        modes = cls.schema.specs['mode'].choices if 'mode' in cls.schema.names else None
        if modes:
            entries += [ControllerEntry(f'{name}:{mode}', name, {'mode': mode}) for mode in modes]
        else:
            entries.append(ControllerEntry(name, name))
    return entries


def _controller_entry(item) -> ControllerEntry:
    if isinstance(item, str):
        name, _, mode = item.partition(':')
        entry = ControllerEntry(item, name, {'mode': mode} if mode else {})
    elif isinstance(item, dict) and isinstance(item.get('controller'), str):
        params = {k: v for k, v in item.items() if k not in ('controller', 'label')}
        label = item.get('label') or ':'.join([item['controller'], *map(_text, params.values())])
        entry = ControllerEntry(str(label), item['controller'], params)
    else:
        raise StudyError(
            f'controllers: an entry is NAME, NAME:MODE or {{controller: NAME, ...}}, got {item!r}'
        )
    if entry.name not in CONTROLLERS:
        raise StudyError(
            f'controllers: unknown controller {entry.name!r}; allowed: {", ".join(CONTROLLERS)}'
        )
    return entry


def _controllers(items) -> tuple:
    if items in (None, 'all'):
        return tuple(registry_entries())
    if isinstance(items, str):
        items = [items]
    if not isinstance(items, list) or not items:
        raise StudyError(f'controllers: expected all or a list of controllers, got {items!r}')
    entries = [_controller_entry(item) for item in items]
    labels = [e.label for e in entries]
    if len(set(labels)) != len(labels):
        raise StudyError(f'controllers: labels must differ, got {labels}')
    return tuple(entries)


def _distribution(column: str, definition, base_config: dict) -> Distribution:
    where = f'distributions: {column}'
    match = _INDEXED.match(column)
    key, index = (match['key'], int(match['index'])) if match else (column, None)
    try:
        spec = scenario_key(key)
    except ScenarioError as error:
        raise StudyError(f'{where}: {error}') from None
    if not isinstance(definition, dict) or len(definition) != 1:
        raise StudyError(
            f'{where}: expected one of {", ".join(DISTRIBUTIONS)}, got {definition!r}'
        )
    (kind, arguments), = definition.items()
    if kind not in DISTRIBUTIONS or not isinstance(arguments, list) or not arguments:
        raise StudyError(
            f'{where}: expected {{uniform|normal|integers: [a, b]}} or {{choice: [values]}}, got '
            f'{definition!r}'
        )
    if index is not None and not (spec.is_array and index < len(config_value(base_config, key))):
        raise StudyError(f'{where}: {key} has no entry {index}')
    element = spec.element_type if index is not None or not spec.is_array else spec.type
    if kind == 'choice':
        for value in arguments:  # a whole value of the key: checked as the key's own
            check = [*config_value(base_config, key)] if index is not None else value
            if index is not None:
                check[index] = value
            try:
                spec.check(check, f"scenario key '{column}'")
            except ValueError as error:
                raise StudyError(f'{where}: {error}') from None
        return Distribution(column, key, index, kind, tuple(arguments))
    allowed = {'uniform': ('double',), 'normal': ('double',), 'integers': ('int', 'double')}
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in arguments)
    if element not in allowed[kind] or len(arguments) != 2 or not numbers:
        raise StudyError(
            f'{where}: {kind} needs two numbers and a key of type '
            f'{" or ".join(allowed[kind])}, the key is {element}'
        )
    if not all(map(math.isfinite, arguments)) or (
        arguments[0] > arguments[1] if kind != 'normal' else arguments[1] < 0
    ):
        raise StudyError(f'{where}: {kind} needs finite [low <= high] (normal: std >= 0)')
    return Distribution(column, key, index, kind, tuple(float(a) for a in arguments)
                        if kind != 'integers' else tuple(int(a) for a in arguments))


def _positive_int(value, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise StudyError(f'{where}: expected a positive integer, got {value!r}')
    return value


def make_spec(data: dict, origin: Path | None = None) -> StudySpec:
    """
    Return the validated ``StudySpec`` of a spec mapping (a spec file's, or the CLI flags').

    ``origin``: the spec file, against whose folder a relative scenario path is read.
    """
    unknown = sorted(set(data) - set(SPEC_KEYS))
    if unknown:
        raise StudyError(f'unknown study key {unknown[0]!r}; allowed: {", ".join(SPEC_KEYS)}')
    scenario = str(data.get('scenario', 'paper'))
    if scenario not in ('paper', 'nominal'):
        path = Path(scenario)
        scenario = str((origin.parent / path if origin and not path.is_absolute() else path)
                       .resolve())
    fixed = data.get('set') or {}
    if not isinstance(fixed, dict):
        raise StudyError(f'set: expected a mapping of dotted scenario keys, got {fixed!r}')
    try:
        base_config = merge_config(resolve_config(scenario), settings_overrides(fixed.items()))
        build_scenario(base_config)
    except ScenarioError as error:
        raise StudyError(f'scenario: {error}') from None
    distributions = data.get('distributions') or {}
    if not isinstance(distributions, dict):
        raise StudyError(f'distributions: expected a mapping of keys, got {distributions!r}')
    controllers = _controllers(data.get('controllers'))
    scenario_object = build_scenario(base_config)
    for entry in controllers:
        try:
            make_controller(entry.name, scenario_object, **entry.params)
        except ValueError as error:
            raise StudyError(f'controllers: {entry.label}: {error}') from None
    samples = _positive_int(data.get('samples', 20), 'samples')
    threshold = data.get('error_threshold', DEFAULT_ERROR_THRESHOLD)
    if isinstance(threshold, bool) or not isinstance(threshold, (int, float)) or threshold <= 0:
        raise StudyError(f'error_threshold: expected a positive number, got {threshold!r}')
    seed = data.get('seed', 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise StudyError(f'seed: expected a non-negative integer, got {seed!r}')
    return StudySpec(
        name=str(data.get('name') or (origin.stem if origin else 'study')),
        scenario=scenario,
        base_config=base_config,
        fixed=tuple(fixed.items()),
        distributions=tuple(
            _distribution(str(c), d, base_config) for c, d in distributions.items()
        ),
        controllers=controllers,
        samples=samples,
        seed=seed,
        error_threshold=float(threshold),
        chunk=_positive_int(data.get('chunk', DEFAULT_CHUNK), 'chunk'),
        batch_min=_positive_int(data.get('batch_min', DEFAULT_BATCH_MIN), 'batch_min'),
    )


def read_spec(path: Path) -> dict:
    """Return the mapping of a study spec file."""
    try:
        data = bounded_yaml.read(path)
    except (OSError, ValueError) as error:  # unreadable, over the size limits, not YAML
        raise StudyError(f'cannot read study spec {path}: {error}') from None
    if not isinstance(data, dict):
        raise StudyError(f'study spec {path} must hold a mapping, got {type(data).__name__}')
    return data


# --- running a task (on a worker) -------------------------------------------------------------


_METRIC_TEMPLATE = compute_metrics(  # every metric, the applied-torque ones included
    np.arange(2.0), np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), np.ones(3)
)
#: the table's metric columns: scalars by name, per-joint lists as NAME_1..NAME_3
METRIC_COLUMNS = tuple(
    column
    for key, value in _METRIC_TEMPLATE.items()
    for column in ([f'{key}_{j + 1}' for j in range(len(value))] if isinstance(value, list)
                   else [key])
)


def metric_columns(metrics: dict | None) -> dict:
    """
    Return ``metrics`` (``compute_metrics``' dict) as the table's columns, every one present.

    A metric the run has not (None: no actuator limit, say) leaves its columns None.
    """
    columns = dict.fromkeys(METRIC_COLUMNS)
    for key, value in (metrics or {}).items():
        values = value if isinstance(value, list) else [value]
        names = [f'{key}_{j + 1}' for j in range(len(value))] if isinstance(value, list) else [key]
        for name, number in zip(names, values):
            if name in columns:
                columns[name] = None if number is None or not math.isfinite(number) else number
    return columns


def _row(sample: Sample, entry: ControllerEntry, engine: str, status: str, reason: str = '',
         metrics: dict | None = None) -> dict:
    return {'sample': sample.index, 'controller': entry.label, 'status': status,
            'reason': reason, 'engine': engine, **sample.values, **metric_columns(metrics)}


def _offline_row(base_config: dict, sample: Sample, entry: ControllerEntry) -> dict:
    try:
        scenario = build_scenario(sample.config(base_config))
    except ScenarioError as error:
        return _row(sample, entry, 'offline', 'invalid', str(error))
    try:
        record = run_offline(scenario, make_controller(entry.name, scenario, **entry.params))
    except RunFailed as error:
        return _row(sample, entry, 'offline', 'diverged', str(error))
    except Exception as error:  # noqa: B902 (a failure of one run is its row's, not the study's)
        return _row(sample, entry, 'offline', 'error', f'{type(error).__name__}: {error}')
    return _row(sample, entry, 'offline', 'ok', metrics=record.metrics())


def _batch_rows(base_config: dict, samples: tuple, entries: tuple) -> list:
    """
    Return the rows of every (sample, entry) pair, integrated together by ``run_batch``.

    The samples share ``batch.SHARED_KEYS`` (``StudySpec.tasks``); each is an instance with its
    settings over the first sample's scenario. A pair the batch leaves diverged is run by the
    offline engine, which gives its reason (engine ``batch``). When the batch engine refuses the
    batch, the pairs whose controller cannot be built for their scenario run offline alone
    (engine ``offline``, their row says why) and the others are batched again.
    """
    first = build_scenario(samples[0].config(base_config))
    pairs = [(sample, entry) for sample in samples for entry in entries]
    alone = []
    try:
        result = _run_pairs(first, pairs)
    except Exception:  # noqa: B902 (a pair's controller refused its scenario, say: find which)
        builds = [_builds(base_config, *pair) for pair in pairs]
        alone = [pair for pair, ok in zip(pairs, builds) if not ok]
        pairs = [pair for pair, ok in zip(pairs, builds) if ok]
        try:
            result = _run_pairs(first, pairs) if pairs else None
        except Exception:  # noqa: B902 (each pair is then run alone, which names its failure)
            alone, pairs = alone + pairs, []
    rows = [_offline_row(base_config, sample, entry) for sample, entry in alone]
    for i, (sample, entry) in enumerate(pairs):
        if result.finite[i] and result.inside[i]:
            rows.append(_row(sample, entry, 'batch', 'ok', metrics=result.metrics[i]))
        else:
            rows.append(_offline_row(base_config, sample, entry) | {'engine': 'batch'})
    return rows


def _run_pairs(scenario, pairs: list):
    """Return ``run_batch`` of the (sample, entry) pairs, each an instance with its settings."""
    return batch.run_batch(scenario, [batch.Instance(None, entry.name, entry.params,
                                                     sample.settings) for sample, entry in pairs])


def _builds(base_config: dict, sample: Sample, entry: ControllerEntry) -> bool:
    """Tell whether ``entry``'s controller can be built for ``sample``'s scenario."""
    try:
        scenario = build_scenario(sample.config(base_config))
        make_controller(entry.name, scenario, **entry.params)
    except Exception:  # noqa: B902 (whatever it is, the offline run of the pair reports it)
        return False
    return True


def run_task(base_config: dict, task: Task) -> list:
    """Return the rows of ``task`` (run where Dask places it; numbers as a solo run's)."""
    if task.engine == 'batch':
        return _batch_rows(base_config, task.samples, task.controllers)
    return [_offline_row(base_config, s, e) for s in task.samples for e in task.controllers]


def ordered_rows(spec: StudySpec, rows: list) -> list:
    """Return ``rows`` by sample, then in the spec's controller order, each with its command."""
    order = {entry.label: i for i, entry in enumerate(spec.controllers)}
    entries = {entry.label: entry for entry in spec.controllers}
    ordered = sorted(rows, key=lambda row: (row['sample'], order[row['controller']]))
    return [
        row | {'command': spec.command(spec.draw(row['sample']), entries[row['controller']])}
        for row in ordered
    ]
