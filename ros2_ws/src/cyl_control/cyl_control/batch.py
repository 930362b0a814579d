"""
Batch engine: many instances of one scenario's closed loop integrated together.

The integration is vectorised over the batch. An instance is the batch's scenario with its own
scenario settings (``settings``: dotted keys as ``cyl run --set``; any key but ``SHARED_KEYS``: the
true masses, initial state, friction, disturbance, trajectory, design uncertainty, sensor and
actuator saturation may differ per instance) or only its own true mass scale (``mass_scale``: J13,
m2, m3 = scale x nominal), and its own controller constants (robust: mode, k, c, ...; pid,
computed_torque and fopid: kp, ki, kd; adaptive_optimal: its weights, gains and bounds). Every
instance runs exactly the tick sequence of the offline engine (``engine.run_offline``) on its own
scenario: at t_k the controller's torque for (q_k, dq_k) and the desired at t_k (the state as the
instance's sensor measures it), clamped to the plant's torque limits
(``cyl_sim.safety.SafetyLimits``) and passed through the instance's actuator (delay, saturation),
is held over [t_k, t_k+1) with RK4 (``cyl_sim.integrator.rk4_joint_step``, ``substeps`` per
period). A term every instance shares stays one value (the ``Sensor``, ``Actuator`` and trajectory
of the scenario on (3, B) arrays); a term that differs is a (B,) or (3, B) array
(``StackedDisturbances``, ``trajectories.stacked``, ``StackedSensor``, ``stacked_actuator``). The
results equal running each instance alone through the offline engine (tests/test_batch.py: every
state to 1e-9).

Arrays are joint-major: a batch state is (6, B) (q1..q3, dq1..dq3 rows), torques (3, B);
per-instance constants are (B,) arrays broadcasting along the joint axis. The scalar modules' code
does the work wherever it is written for arrays: the plant is ``Manipulator.joint_acceleration``
with per-instance masses (``LumpedParameters`` of arrays), the robust law is
``RobustController.torque`` (written per component) with the derived constants of ``robust_bounds``
(through ``from_scenario``), PID is ``PidController.torque``, computed torque
``ComputedTorqueController.torque``, FOPID ``FopidController.torque`` (instances of one set of
orders and memory together, their fractional terms one unit-gain operator per order on the 3 B
error columns) and adaptive optimal ``AdaptiveOptimalController.torque`` (written on stacks of
matrices: one Riccati solve per instance, (B, 3) estimates); all unchanged.

Those axes stay inside the engine; what leaves it has the axes of ``engine.RunRecord``: with
``record=True`` the result's ``record`` is one RunRecord of the batch, signals (B, N+1, 3), and
``record.instance(i)`` is instance i's run.

Metrics are accumulated tick by tick (``StreamingMetrics``: the definitions of
``metrics.compute_metrics``, tested equal to it on recorded runs); with ``record=True`` the whole
run is kept and ``compute_metrics`` itself is used. Instances are integrated in chunks of ``chunk``
instances (default 8192, the fastest of the sizes 4096-24576 tried on the 2-core development
machine: a chunk's (B,) arrays are 64 kB); ``workers`` > 1 runs chunks in that many processes.

    from cyl_control.batch import grid, run_batch
    instances = grid(mass_scale=[1.0, 1.2], k=[0.5, 1, 2], c=[10, 15])
    result = run_batch(load_scenario('paper'), instances)
    result.rows()   # per instance: controller, mode, k, c, mass_scale, finite, saturated, metrics

The batched controllers (``BATCH_CLASSES``) are ``BatchController`` subclasses of the scalar
classes, every one built as ``cls(scenario, size, params)`` by ``batch_controller``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import json
import math
import time

from cyl_sim import trajectories
from cyl_sim.actuation import stacked_actuator
from cyl_sim.integrator import rk4_joint_step, seconds
from cyl_sim.model import LumpedParameters, Manipulator, StackedDisturbances
from cyl_sim.safety import SafetyLimits
from cyl_sim.scenario import build_scenario, config_value, merge_config, settings_overrides
from cyl_sim.sensing import stacked_sensor
import numpy as np

from .controllers import make_controller
from .controllers.adaptive_optimal import AdaptiveOptimalController
from .controllers.computed_torque import ComputedTorqueController
from .controllers.fopid import FopidController
from .controllers.pid import PidController
from .controllers.robust import RobustController
from .engine import actuator_limit, RunRecord
from .metrics import METRIC_KEYS, SETTLING_THRESHOLD


DEFAULT_CHUNK = 8192
#: The scenario keys (dotted prefixes) this engine integrates as the offline engine does: a
#: scenario that differs from paper's in another key needs the offline engine
#: (``cyl_control.study`` decides so by ``integrates``).
SCENARIO_KEYS = (
    'name',
    'duration',
    'control_period',
    'substeps',
    'initial',
    'nominal',
    'true_mass_scale',
    'disturbances.viscous',
    'disturbances.static',
    'disturbances.external',
    'trajectory',
    'design_uncertainty',
    'sensor',
    'actuator',
)
#: The scenario keys every instance of one batch shares (the batch's scenario's); an instance's
#: ``settings`` may change any other key of SCENARIO_KEYS.
SHARED_KEYS = ('duration', 'control_period', 'substeps', 'nominal', 'actuator.delay_periods')


def integrates(key: str) -> bool:
    """Return True when the dotted scenario ``key`` is one this engine integrates."""
    return any(key == prefix or key.startswith(prefix + '.') for prefix in SCENARIO_KEYS)


def shared_part(config: dict) -> dict:
    """Return the values of ``SHARED_KEYS`` in a resolved scenario mapping: equal in one batch."""
    return {key: config_value(config, key) for key in SHARED_KEYS}


@dataclass(frozen=True)
class Instance:
    """
    One member of a batch: a scenario under a controller's constants.

    The batch's scenario with the (dotted key, value) ``settings`` (``cyl run --set``'s, any key
    but ``SHARED_KEYS``) and masses ``mass_scale`` x nominal (None: the scenario's own
    ``true_mass_scale``), under ``controller`` with the constants ``params`` (any of its declared
    parameters).
    """

    mass_scale: float | None = None
    controller: str = 'robust'
    params: dict = field(default_factory=dict)
    settings: tuple = ()

    def scenario_overrides(self) -> dict:
        """
        Return what makes this instance's scenario out of the batch's (a nested mapping).

        It is for running the instance alone (``merge_config`` over the batch's scenario).
        """
        overrides = settings_overrides(self.settings)
        if self.mass_scale is not None:
            overrides['true_mass_scale'] = float(self.mass_scale)
        return overrides


def grid(mass_scale=(None,), k=(None,), c=(None,), mode=('linear',)) -> list:
    """
    Return robust-controller instances for every combination of the given values.

    A value of None stands for the default.
    """
    return [
        Instance(
            s,
            'robust',
            {
                name: value
                for name, value in (('mode', m), ('k', kk), ('c', cc))
                if value is not None
            },
        )
        for m in mode
        for cc in c
        for kk in k
        for s in mass_scale
    ]


def sample(
    count: int, mass_range=(0.8, 1.2), seed: int = 0, k=(None,), c=(None,), mode=('linear',)
) -> list:
    """
    Return ``count`` mass scales, each under every combination of k, c and mode.

    The mass scales are drawn uniformly from ``mass_range`` (numpy default_rng(seed)).
    """
    low, high = (float(v) for v in mass_range)
    if count < 1:
        raise ValueError(f'the number of samples must be positive, got {count}')
    if not 0.0 < low <= high or not math.isfinite(high):
        raise ValueError(f'mass range must be 0 < low <= high, got {list(mass_range)}')
    scales = np.random.default_rng(seed).uniform(low, high, count)
    return grid([float(s) for s in scales], k, c, mode)


class BatchController:
    """
    Mixin of the batched controllers, listed before the scalar class it batches.

    ``class BatchPid(BatchController, PidController)``: that class's constants as (B,) arrays (a
    string constant one value for the batch), its signals (3, B) arrays.

    Built as ``cls(scenario, size, params)``, ``params`` the scalar class's frozen constants with
    (B,) arrays (but for the text ones and ``SHARED``: one value for the batch); ``size`` (B) is
    set before the scalar ``__init__`` runs, so a ``reset`` sizing internal state by it works from
    construction on.
    """

    #: numeric constants every instance of one batched controller shares (grouped by them)
    SHARED: tuple = ()

    def __init__(self, scenario, size: int, params):
        self.size = size
        super().__init__(scenario, params)


class BatchRobust(BatchController, RobustController):
    """
    ``RobustController`` over a batch of one mode.

    The law is the scalar controller's own, run on the three (B,) rows.
    """

    def torque(self, t, q, dq, q_d, dq_d, ddq_d):
        return np.array(super().torque(t, q, dq, q_d, dq_d, ddq_d))


class BatchPid(BatchController, PidController):
    """``PidController`` (its ``torque`` unchanged) with (B,) gains and a (3, B) error integral."""

    def reset(self) -> None:
        self.error_integral = np.zeros((3, self.size))


class BatchComputedTorque(BatchPid, ComputedTorqueController):
    """``ComputedTorqueController`` (its ``torque``), the (B,) gains and integral of BatchPid."""

    def torque(self, t, q, dq, q_d, dq_d, ddq_d):
        return np.array(super().torque(t, q, dq, q_d, dq_d, ddq_d))


class _PerInstanceGains:
    """
    sum_i g_i D^alpha_i of a (3, B) signal, g_i (B,) gains: a unit-gain operator per order.

    Each operator (``FopidController.fractional_operator``) runs on the 3 B columns flattened.
    """

    def __init__(self, operators: list, gains):
        self.operators, self.gains = operators, gains

    def reset(self) -> None:
        for operator in self.operators:
            operator.reset()

    def update(self, sample) -> np.ndarray:
        flat = sample.reshape(-1)
        return sum(g * op.update(flat).reshape(sample.shape)
                   for g, op in zip(self.gains, self.operators))


class BatchFopid(BatchController, FopidController):
    """
    ``FopidController`` (its ``torque``) with (B,) gains kp, ki, kd; one set of orders and memory.

    Its fractional terms are ki D^-lambda e + kd D^mu e on (3, B) errors (``_PerInstanceGains``).
    """

    SHARED = ('lambda_order', 'mu_order', 'memory')

    def fractional_operator(self, orders, gains, width: int):
        unit = [super(BatchFopid, self).fractional_operator((alpha,), (1.0,), width * self.size)
                for alpha in orders]
        return _PerInstanceGains(unit, gains)


class BatchAdaptiveOptimal(BatchController, AdaptiveOptimalController):
    """
    ``AdaptiveOptimalController`` (its ``torque``, written on stacks) with (B,) constants.

    Its estimates are (B, 3), its gains (B, 3, 6): one Riccati solve per instance at the ticks of
    the one ``riccati_period`` the instances share.
    """

    SHARED = ('riccati_period',)


BATCH_CLASSES = {
    cls.name: cls
    for cls in (BatchRobust, BatchPid, BatchComputedTorque, BatchFopid, BatchAdaptiveOptimal)
}
BATCH_CONTROLLERS = tuple(BATCH_CLASSES)


def batch_controller(scenario, controllers: list):
    """
    Return one batched controller for scalar ``controllers`` of one class (and, robust, one mode).

    Every numeric constant is stacked into a (B,) array.
    """
    first = controllers[0]
    if first.name not in BATCH_CLASSES:
        raise ValueError(
            f'the batch engine runs {", ".join(BATCH_CONTROLLERS)} controllers, not {first.name!r}'
        )
    values, shared = {}, BATCH_CLASSES[first.name].SHARED
    for name, value in first.values.items():
        if isinstance(value, str) or name in shared:
            if any(c.values[name] != value for c in controllers):
                raise ValueError(f'a batched controller needs one {name}, got several')
            values[name] = value
        else:
            values[name] = np.array([c.values[name] for c in controllers], dtype=float)
    params = replace(first.params, **values)
    return BATCH_CLASSES[first.name](scenario, len(controllers), params)


class StreamingMetrics:
    """
    The metrics of ``compute_metrics`` for B instances, accumulated one tick at a time.

    ``update(t, error, torque, applied)`` with (3, B) arrays at every tick k = 0..N, t_k = k h
    (``applied``: the torque applied over the period that ended at t_k); ``result()`` gives the
    (B,) or (3, B) arrays of every METRIC_KEYS entry (settling_time NaN where ``compute_metrics``
    gives None, saturation_fraction None without a ``torque_limit``). ``torque_limit``: (3,) for
    every instance, or (3, B) of each instance's (NaN: none; its saturation_fraction NaN).
    """

    def __init__(self, size: int, torque_limit=None):
        self.size = size
        self.limit = None if torque_limit is None else np.asarray(torque_limit, float)
        if self.limit is not None and self.limit.ndim == 1:
            self.limit = self.limit[:, None]
        self.sum_applied2, self.peak_applied = np.zeros((3, size)), np.zeros((3, size))
        self.saturated_periods = np.zeros((3, size))
        self.ticks = 0
        zeros = np.zeros
        self.sum_norm2, self.iae, self.ise, self.itae = (
            zeros(size),
            zeros(size),
            zeros(size),
            zeros(size),
        )
        self.max_abs, self.sum_tau2, self.peak = (
            zeros((3, size)),
            zeros((3, size)),
            zeros((3, size)),
        )
        self.variation = zeros(size)
        self.last_above = np.full(size, -1, dtype=np.int64)
        self.prev = None  # (t, norm, norm^2, t norm, torque) of the previous tick

    def update(self, t: float, error, torque, applied) -> None:
        if self.ticks:  # row 0 of the applied torque precedes every period
            self.sum_applied2 += applied * applied
            magnitude = np.abs(applied)
            np.maximum(self.peak_applied, magnitude, out=self.peak_applied)
            if self.limit is not None:
                self.saturated_periods += magnitude >= self.limit
        norm2 = np.add.reduce(error * error, axis=0)
        norm = np.sqrt(norm2)
        weighted = t * norm
        if self.prev is not None:
            t0, norm0, norm20, weighted0, torque0 = self.prev
            dt = t - t0
            self.iae += 0.5 * (norm + norm0) * dt
            self.ise += 0.5 * (norm2 + norm20) * dt
            self.itae += 0.5 * (weighted + weighted0) * dt
            self.variation += np.add.reduce(np.abs(torque - torque0), axis=0)
        self.sum_norm2 += norm * norm
        np.maximum(self.max_abs, np.abs(error), out=self.max_abs)
        self.sum_tau2 += torque * torque
        np.maximum(self.peak, np.abs(torque), out=self.peak)
        self.last_above[norm >= SETTLING_THRESHOLD] = self.ticks
        self.prev = (
            t,
            norm,
            norm2,
            weighted,
            torque,
        )  # the caller hands a new torque array every tick
        self.ticks += 1

    def result(self, period_ns: int) -> dict:
        """
        Return every METRIC_KEYS entry as an array over the batch.

        ``period_ns`` places the settling tick (t_0 = 0).
        """
        count = self.ticks
        settled = self.last_above + 1
        settling = np.where(
            self.last_above == count - 1, np.nan, settled * period_ns / 1e9
        )  # t_k = k h
        return {
            'rms_error': np.sqrt(self.sum_norm2 / count),
            'iae': self.iae.copy(),
            'ise': self.ise.copy(),
            'itae': self.itae.copy(),
            'max_abs_error': self.max_abs.copy(),
            'final_error_norm': self.prev[1].copy(),
            'settling_time': settling,
            'rms_torque': np.sqrt(self.sum_tau2 / count),
            'peak_torque': self.peak.copy(),
            'torque_total_variation': self.variation.copy(),
            'rms_torque_applied': np.sqrt(self.sum_applied2 / (count - 1)),
            'peak_torque_applied': self.peak_applied.copy(),
            'saturation_fraction': None
            if self.limit is None
            else np.where(np.isnan(self.limit), np.nan, self.saturated_periods / (count - 1)),
        }


def _metric_dicts(arrays: dict, size: int) -> list:
    """
    Return per-instance metric dicts from ``StreamingMetrics.result`` arrays.

    The dicts have the shape of ``compute_metrics``.
    """
    rows = []
    for i in range(size):
        row = {}
        for key in METRIC_KEYS:
            if arrays[key] is None:
                row[key] = None
                continue
            value = arrays[key][..., i]
            if key in ('settling_time', 'saturation_fraction') and np.isnan(value).any():
                row[key] = None  # never settled; no actuator limit
            elif value.ndim:
                row[key] = value.tolist()
            else:
                row[key] = float(value)
        rows.append(row)
    return rows


@dataclass
class BatchResult:
    """What ``run_batch`` returns, in the order of the instances given."""

    instances: list  #: the ``Instance`` objects
    mass_scales: np.ndarray  #: (B,) the effective true mass scales
    values: list  #: per instance, the controller's validated constants (defaults included)
    time: np.ndarray  #: t_k [s], (N+1,)
    metrics: list  #: one ``compute_metrics``-shaped dict per instance
    finite: np.ndarray  #: (B,) bool: the state stayed finite (else its metrics are meaningless)
    inside: np.ndarray  #: (B,) bool: q2, q3 stayed in the workspace box of ``limits`` every tick
    saturated: np.ndarray  #: (B,) ticks at which the torque limit clamped the command
    wall_time: float  #: seconds spent integrating (controllers, plant, metrics)
    record: RunRecord | None = None  #: with record=True: every run, (B, N+1, 3); else None

    @property
    def plant_steps_per_s(self) -> float:
        """Instances x control ticks integrated per wall second."""
        return len(self.instances) * (len(self.time) - 1) / self.wall_time

    def rows(self) -> list:
        """
        Return one dict per instance.

        Its keys: controller, mode, k, c (the values used, defaults included), mass_scale (the
        effective one), finite, inside, saturated and the metrics (non-finite values as None).
        """
        rows = []
        for instance, scale, values, metrics, finite, inside, saturated in zip(
            self.instances,
            self.mass_scales,
            self.values,
            self.metrics,
            self.finite,
            self.inside,
            self.saturated,
        ):
            row = {
                'controller': instance.controller,
                'mode': values.get('mode'),
                'k': values.get('k'),
                'c': values.get('c'),
                'mass_scale': float(scale),
                'finite': bool(finite),
                'inside': bool(inside),
                'saturated': int(saturated),
            }
            rows.append(row | {key: _finite_or_none(value) for key, value in metrics.items()})
        return rows


def _finite_or_none(value):
    if isinstance(value, list):
        return [_finite_or_none(v) for v in value]
    return value if value is None or math.isfinite(value) else None


def _controllers(own: list, instances) -> list:
    """
    Return a validated scalar controller per instance, for its own scenario (``own``).

    There is one object per distinct (controller, params, scenario).
    """
    built, result = {}, []
    for scenario, instance in zip(own, instances):
        if instance.controller not in BATCH_CONTROLLERS:
            raise ValueError(
                f'the batch engine runs {", ".join(BATCH_CONTROLLERS)} controllers, not '
                f'{instance.controller!r}'
            )
        key = (instance.controller, tuple(sorted(instance.params.items())), id(scenario))
        if key not in built:
            built[key] = make_controller(instance.controller, scenario, **instance.params)
        result.append(built[key])
    return result


def _group_key(controller) -> tuple:
    """Return (name, the constants its batched controller shares) of a scalar controller."""
    shared = BATCH_CLASSES[controller.name].SHARED
    return (controller.name, *(
        (name, value) for name, value in controller.values.items()
        if isinstance(value, str) or name in shared
    ))


def _instance_scenarios(scenario, instances) -> list:
    """
    Return each instance's own scenario: ``scenario`` with its ``settings`` (one per settings).

    An instance changing a key of ``SHARED_KEYS`` is a ValueError naming the key.
    """
    shared = shared_part(scenario.config)
    built, own = {repr(()): scenario}, []
    for instance in instances:
        key = repr(instance.settings)  # (dotted key, value) pairs: numbers, lists, text
        if key not in built:
            config = merge_config(scenario.config, settings_overrides(instance.settings))
            for name, value in shared_part(config).items():
                if value != shared[name]:
                    raise ValueError(
                        f'the instances of a batch share {name} (the batch: {shared[name]!r}), '
                        f'an instance sets {value!r}'
                    )
            built[key] = build_scenario(config)
        own.append(built[key])
    return own


def _distinct(values: list, key=id) -> tuple:
    """Return (the distinct ``values`` by ``key``, the (B,) index of each value among them)."""
    found, distinct = {}, []
    index = np.empty(len(values), dtype=np.intp)
    for i, value in enumerate(values):
        first = found.setdefault(key(value), len(distinct))
        if first == len(distinct):
            distinct.append(value)
        index[i] = first
    return distinct, index


class _ChunkScenarios:
    """
    The scenarios of a chunk's instances, as the terms of its plant, sensor and actuator.

    A term every instance shares stays one value (a float, the scenario's own object); a term
    that differs is one entry per instance: a (B,) array, a (3, B) array or a stacked object.
    """

    def __init__(self, own: list, ticks: int):
        self.scenarios, self.index = _distinct(own)
        self.ticks = ticks

    def column(self, values: list):
        """Return one value per distinct scenario as a float (all equal) or a (B,) array."""
        if all(v == values[0] for v in values):
            return float(values[0])
        return np.array(values, dtype=float)[self.index]

    def by_key(self, name: str) -> tuple:
        """Return (the scenarios of distinct ``name`` mappings, each instance's index in them)."""
        distinct, index = _distinct(
            self.scenarios, key=lambda s: json.dumps(s.config[name], sort_keys=True)
        )
        return distinct, index[self.index]

    def disturbances(self) -> StackedDisturbances:
        terms = [s.plant.disturbances for s in self.scenarios]
        return StackedDisturbances(*(
            tuple(self.column([getattr(d, name)[j] for d in terms]) for j in range(3))
            for name in ('viscous', 'static', 'external')
        ))

    def initial_state(self) -> np.ndarray:
        """Return the (6, B) initial state."""
        state = np.stack([np.concatenate([s.q0, s.dq0]) for s in self.scenarios], axis=1)
        return state[:, self.index]

    def trajectory(self):
        distinct, index = self.by_key('trajectory')
        return trajectories.stacked([s.trajectory for s in distinct], index)

    def sensor(self):
        distinct, index = self.by_key('sensor')
        return stacked_sensor([s.config['sensor'] for s in distinct], index, self.ticks)

    def actuator(self):
        distinct, index = self.by_key('actuator')
        return stacked_actuator([s.config['actuator'] for s in distinct], index)

    def metric_limit(self):
        """Return the actuator limit of the metrics: (3,), None, or (3, B) (NaN: none)."""
        distinct, index = self.by_key('actuator')
        limits = [actuator_limit(s) for s in distinct]
        if len(limits) == 1:
            return limits[0]
        return np.array([[math.nan] * 3 if x is None else x for x in limits]).T[:, index]


def _step(acceleration, X, torque, t0: float, h: float, substeps: int):
    """
    Step a (6, B) state as ``Plant.step`` does.

    It runs ``rk4_joint_step`` on its six rows (each a (B,) array) under the held torque.
    """
    state = tuple(X)
    for j in range(substeps):
        state = rk4_joint_step(acceleration, t0 + j * h, state, h, torque)
    return np.stack(state)


def _run_chunk(
    scenario, own, masses, groups, limits, time_axis, record, progress=None, done=0, total=0
):
    """
    Integrate the instances of scenarios ``own`` and true masses ``masses`` x nominal.

    The ticks are at ``time_axis`` [s]. Return (StreamingMetrics.result arrays, finite (B,),
    inside (B,), saturated (B,), the chunk's RunRecord or None); inside: q2 and q3 stayed in the
    workspace box of ``limits`` after every step, which the offline engine checks (a NaN is
    outside).
    """
    size, count = len(masses), len(time_axis)
    nominal, chunk = scenario.nominal, _ChunkScenarios(own, scenario.num_ticks)
    J13, m2, m3 = (
        nominal.J13 * masses,
        nominal.m2 * masses,
        nominal.m3 * masses,
    )  # ManipulatorParameters.scaled
    plant = Manipulator(
        LumpedParameters(J13=J13, radial_mass=m2 + 4.0 * m3, m3=m3, g=nominal.g),
        chunk.disturbances(),
    )
    X = chunk.initial_state()
    limit = np.asarray(limits.torque_limit, dtype=float)[:, None]
    saturated = np.zeros(size, dtype=np.int64)
    inside = np.ones(size, dtype=bool)
    (r_low, r_high), (z_low, z_high) = limits.radial_range, limits.vertical_range
    metrics = StreamingMetrics(size, chunk.metric_limit())
    sensor, actuator = chunk.sensor(), chunk.actuator()
    applied = np.zeros((3, size))  # the torque applied over the period that ended at t_k
    # while integrating: (N+1, 3, B) buffers, each tick's (3, B) signals stored contiguously
    names = RunRecord.SIGNALS + RunRecord.OPTIONAL_SIGNALS
    recorded = {name: np.empty((count, 3, size)) for name in names} if record else None
    substeps = scenario.substeps
    h = seconds(scenario.period_ns) / substeps
    sample = chunk.trajectory().sample
    for k, t in enumerate(time_axis.tolist()):
        q, dq = X[:3], X[3:]
        desired = sample(t)  # (3, 1) columns, or (3, B) when the instances' trajectories differ
        q_m, dq_m = sensor.measure(k, q, dq)
        if len(groups) == 1:
            torque = groups[0][1].torque(t, q_m, dq_m, *desired)
        else:
            torque = np.empty((3, size))
            for columns, controller in groups:
                mine = desired if desired[0].shape[1] == 1 else [v[:, columns] for v in desired]
                torque[:, columns] = controller.torque(
                    t, q_m[:, columns], dq_m[:, columns], *mine
                )
        q_d, dq_d, ddq_d = desired
        metrics.update(t, q_d - q, torque, applied)
        if record:
            for name, value in zip(recorded, (q, dq, q_d, dq_d, ddq_d, torque, applied)):
                recorded[name][k] = value
        if k < count - 1:
            clamped = np.clip(torque, -limit, limit)
            saturated += np.any(clamped != torque, axis=0)
            applied = actuator.apply(clamped)
            X = _step(plant.joint_acceleration, X, applied, t, h, substeps)
            inside &= (r_low <= X[1]) & (X[1] <= r_high) & (z_low <= X[2]) & (X[2] <= z_high)
        if progress is not None and k % 1000 == 0:
            progress(done + size * k, total)
    finite = np.all(np.isfinite(X), axis=0)
    chunk_record = (
        None
        if not record
        else RunRecord(
            time=time_axis,
            torque_limit=actuator_limit(chunk.scenarios[0]),  # every instance's (run_batch)
            **{name: values.transpose(2, 0, 1) for name, values in recorded.items()},
        )
    )
    return metrics.result(scenario.period_ns), finite, inside, saturated, chunk_record


def _chunk_groups(scenario, controllers, keys, members) -> list:
    """
    Return (columns, batched controller) for each run of equal keys in ``members``.

    The keys are ``_group_key``'s.
    """
    groups, first = [], 0
    while first < len(members):
        last = first
        while last < len(members) and keys[members[last]] == keys[members[first]]:
            last += 1
        group = [controllers[i] for i in members[first:last]]
        groups.append((slice(first, last), batch_controller(scenario, group)))
        first = last
    return groups


def _worker_ready(pause: float) -> int:
    """
    Return the process id after sleeping ``pause`` s: a pool worker's first task.

    This module is imported by then; the pause keeps the task off other workers.
    """
    time.sleep(pause)
    import os

    return os.getpid()


def run_batch(
    scenario,
    instances,
    record: bool = False,
    limits: SafetyLimits = SafetyLimits(),
    chunk: int = DEFAULT_CHUNK,
    progress=None,
    workers: int = 1,
) -> BatchResult:
    """
    Integrate every instance of ``instances`` on ``scenario``.

    For the instances see ``Instance``, ``grid`` and ``sample``.

    ``record`` keeps every tick of every instance as the result's ``record``, a RunRecord with
    (B, N+1, 3) signals (memory 6 x B x (N+1) x 3 floats: for small batches), and takes the
    metrics from its ``metrics()``; otherwise they are streamed.
    ``progress(instance_ticks_done, total)`` is called every 1000 ticks (with ``workers`` > 1:
    after each chunk). A non-finite state does not stop the batch: that instance is ``finite``
    False; one that leaves the workspace box (where the offline engine stops) is ``inside``
    False. ``workers`` > 1 integrates the chunks in that many processes (spawned, then warmed up
    before the clock of ``wall_time`` starts); the results are the same.
    """
    instances = list(instances)
    if not instances:
        raise ValueError('a batch needs at least one instance')
    for name, value in (('chunk', chunk), ('workers', workers)):
        if isinstance(value, bool) or int(value) != value or value < 1:
            raise ValueError(f'{name} must be a positive integer, got {value!r}')
    own = _instance_scenarios(scenario, instances)
    scales = np.array([
        float(s.config['true_mass_scale'] if i.mass_scale is None else i.mass_scale)
        for s, i in zip(own, instances)
    ])
    if not (np.all(np.isfinite(scales)) and np.all(scales > 0)):
        raise ValueError(
            'mass scales must be positive finite numbers, got '
            f'{scales[~(scales > 0)][:3].tolist()}'
        )
    torque_limits = {actuator_limit(s) for s in own}
    if record and len(torque_limits) > 1:
        raise ValueError('record=True needs one actuator.saturation for the whole batch '
                         '(the record has one torque limit)')
    controllers = _controllers(own, instances)
    # integrate grouped by controller and the constants one batched controller shares (its text
    # ones, mode say, and SHARED) so that a group's instances are contiguous columns
    keys = [_group_key(c) for c in controllers]
    order = sorted(range(len(instances)), key=lambda i: keys[i])
    count = scenario.num_ticks + 1
    time_axis = np.array([seconds(k * scenario.period_ns) for k in range(count)])
    size = len(instances)
    chunk = min(int(chunk), -(-size // int(workers)))
    jobs = []
    for start in range(0, size, chunk):
        members = order[start:start + chunk]
        jobs.append(
            (
                members,
                (
                    scenario,
                    [own[i] for i in members],
                    scales[members],
                    _chunk_groups(scenario, controllers, keys, members),
                    limits,
                    time_axis,
                    record,
                ),
            )
        )
    total = size * (count - 1)
    if workers == 1:
        started = time.perf_counter()
        outputs = [
            _run_chunk(*job, progress, start * (count - 1), total)
            for start, (_, job) in zip(range(0, size, chunk), jobs)
        ]
        wall_time = time.perf_counter() - started
    else:
        from concurrent.futures import ProcessPoolExecutor
        import multiprocessing

        with ProcessPoolExecutor(
            max_workers=int(workers), mp_context=multiprocessing.get_context('spawn')
        ) as pool:
            list(pool.map(_worker_ready, [0.2] * int(workers)))
            started = time.perf_counter()
            futures = [pool.submit(_run_chunk, *job, None, 0, total) for _, job in jobs]
            outputs, done = [], 0
            for (members, _), future in zip(jobs, futures):
                outputs.append(future.result())
                done += len(members) * (count - 1)
                if progress is not None:
                    progress(done, total)
            wall_time = time.perf_counter() - started
    metric_arrays, saturated = {}, np.empty(size, np.int64)
    finite, inside = np.empty(size, bool), np.empty(size, bool)
    names = RunRecord.SIGNALS + RunRecord.OPTIONAL_SIGNALS
    signals = {name: np.empty((size, count, 3)) for name in names} if record else None
    for (members, _), output in zip(jobs, outputs):
        arrays, chunk_finite, chunk_inside, chunk_saturated, chunk_record = output
        for key, value in arrays.items():
            if value is None:  # none of the chunk's instances has it (an actuator limit): NaN
                metric_arrays.setdefault(key, None)
                continue
            if metric_arrays.get(key) is None:
                metric_arrays[key] = np.full(value.shape[:-1] + (size,), math.nan)
            metric_arrays[key][..., members] = value
        finite[members], inside[members] = chunk_finite, chunk_inside
        saturated[members] = chunk_saturated
        if record:
            for name, values in signals.items():
                values[members] = getattr(chunk_record, name)
    batch_record = (
        RunRecord(time=time_axis, torque_limit=torque_limits.pop(), **signals)
        if record
        else None
    )
    metrics = batch_record.metrics() if record else _metric_dicts(metric_arrays, size)
    return BatchResult(
        instances=instances,
        mass_scales=scales,
        values=[dict(c.values) for c in controllers],
        time=time_axis,
        metrics=metrics,
        finite=finite,
        inside=inside,
        saturated=saturated,
        wall_time=wall_time,
        record=batch_record,
    )


def format_sweep_table(rows: list) -> str:
    """
    Return a plain-text table of a sweep, one line per instance.

    The lines are the rows of ``BatchResult.rows``.
    """
    header = (
        f'{"mode":<11}{"k":>6}{"c":>7}{"mass":>8}  '
        f'{"rms_error":>10}{"iae":>9}{"itae":>9}{"final":>10}'
        f'{"settle_s":>9}{"peak_tau1":>10}{"torque_tv":>11}'
    )
    lines = [header, '-' * len(header)]

    def number(value, spec):
        return '-' if value is None else format(value, spec)

    for row in rows:
        peak = row['peak_torque'][0] if row['peak_torque'] else None
        lines.append(
            f'{row["mode"] or row["controller"]:<11}'
            f'{number(row["k"], "g"):>6}{number(row["c"], "g"):>7}'
            f'{row["mass_scale"]:>8.4g}  '
            f'{number(row["rms_error"], ".5f"):>10}{number(row["iae"], ".4f"):>9}'
            f'{number(row["itae"], ".4f"):>9}{number(row["final_error_norm"], ".5f"):>10}'
            f'{number(row["settling_time"], ".3f"):>9}{number(peak, ".4g"):>10}'
            f'{number(row["torque_total_variation"], ".4g"):>11}'
            + ('' if row['finite'] else '  diverged')
            + ('' if row['inside'] or not row['finite'] else '  left the workspace')
        )
    return '\n'.join(lines)
