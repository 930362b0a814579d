"""Desired joint trajectories q_d(t), dq_d(t), ddq_d(t) with analytic derivatives (t in s)."""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from .model import NUM_JOINTS


def _vector(values, name: str) -> np.ndarray:
    array = np.broadcast_to(np.asarray(values, dtype=float), (NUM_JOINTS,)).copy()
    if not np.all(np.isfinite(array)):
        raise ValueError(f'trajectory {name} must be finite, got {values!r}')
    return array


@dataclass(frozen=True)
class SineTerm:
    amplitude: np.ndarray  #: per joint [rad or m]
    frequency: float  #: angular frequency [rad/s]
    phase: float = 0.0  #: [rad]


class SumOfSines:
    """q_d(t) = offset + sum_i A_i sin(w_i t + phi_i)."""

    def __init__(self, offset, terms):
        self.offset = _vector(offset, 'offset')
        self.terms = [SineTerm(_vector(a, 'amplitude'), float(w), float(p)) for a, w, p in terms]
        if not self.terms:
            raise ValueError('a sum of sines needs at least one term')

    def sample(self, t: float):
        """(q_d, dq_d, ddq_d) at time t [s]."""
        return _sines(self.offset, self.terms, t, math.sin, math.cos)


def _sines(offset, terms, t: float, sin, cos) -> tuple:
    """
    Return offset + sum_i A_i sin(w_i t + phi_i) and its first two time derivatives.

    ``terms`` are ``SineTerm``; ``sin`` and ``cos`` are math's for vectors, numpy's when the
    frequencies and phases are arrays (a batch's columns).
    """
    q, dq, ddq = offset, None, None
    for term in terms:
        angle = term.frequency * t + term.phase
        s, c = sin(angle), cos(angle)
        q = q + term.amplitude * s
        velocity = term.amplitude * (term.frequency * c)
        acceleration = term.amplitude * (-(term.frequency**2) * s)
        dq = velocity if dq is None else dq + velocity
        ddq = acceleration if ddq is None else ddq + acceleration
    return q, dq, ddq


def sinusoid(offset, amplitude, frequency: float = 1.0, phase: float = 0.0) -> SumOfSines:
    """
    Return the paper's kind of reference, q_d = offset + A sin(w t + phi).

    It is a one-term ``SumOfSines``.
    """
    return SumOfSines(offset, [(amplitude, frequency, phase)])


class Quintic:
    """
    Point-to-point quintic from ``start`` to ``goal`` in ``duration`` s.

    At rest at both ends, then holding.
    """

    def __init__(self, start, goal, duration: float, start_time: float = 0.0):
        if not duration > 0.0:
            raise ValueError(f'quintic duration must be positive, got {duration!r}')
        self.start, self.goal = _vector(start, 'start'), _vector(goal, 'goal')
        self.duration, self.start_time = float(duration), float(start_time)

    def sample(self, t: float):
        """(q_d, dq_d, ddq_d) at time t [s]; s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5."""
        T = self.duration
        tau = min(max((t - self.start_time) / T, 0.0), 1.0)
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
        ds = 30.0 * tau**2 * (1.0 - tau) ** 2 / T
        dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / T**2
        span = self.goal - self.start
        return self.start + s * span, ds * span, dds * span


class _Shared:
    """One trajectory for a whole batch: its (3,) vectors as (3, 1) columns."""

    def __init__(self, trajectory):
        self.trajectory = trajectory

    def sample(self, t: float):
        return tuple(v[:, None] for v in self.trajectory.sample(t))


class _StackedSumOfSines:
    """Sums of sines of one term count, a column each: ``SumOfSines.sample`` on (3, B) arrays."""

    def __init__(self, distinct: list, index):
        def columns(values):
            return np.stack(values, axis=-1)[..., index]

        self.offset = columns([t.offset for t in distinct])
        self.terms = [  # SineTerm of (3, B) amplitudes and (B,) frequencies and phases
            SineTerm(*(columns([getattr(t.terms[i], name) for t in distinct])
                       for name in ('amplitude', 'frequency', 'phase')))
            for i in range(len(distinct[0].terms))
        ]

    def sample(self, t: float):
        return _sines(self.offset, self.terms, t, np.sin, np.cos)


class _Gathered:
    """Trajectories of any kinds, each sampled and gathered into the columns of its instances."""

    def __init__(self, distinct: list, index):
        self.distinct, self.index = distinct, index

    def sample(self, t: float):
        samples = [trajectory.sample(t) for trajectory in self.distinct]
        return tuple(np.stack(vectors, axis=-1)[:, self.index] for vectors in zip(*samples))


def stacked(distinct: list, index):
    """
    Return the desired of a batch: ``sample(t)`` gives (q_d, dq_d, ddq_d) as (3, B) arrays.

    ``distinct`` are the batch's different trajectories, ``index`` (B,) the one of each instance;
    one trajectory gives (3, 1) columns (broadcasting over the batch).
    """
    if len(distinct) == 1:
        return _Shared(distinct[0])
    if all(isinstance(t, SumOfSines) for t in distinct) and len(
        {len(t.terms) for t in distinct}
    ) == 1:
        return _StackedSumOfSines(distinct, np.asarray(index))
    return _Gathered(distinct, np.asarray(index))


def from_config(config: dict):
    """
    Build a trajectory from a scenario's ``trajectory`` mapping.

    See the scenario YAML files.
    """
    kind = config.get('type')
    if kind == 'sinusoid':
        return sinusoid(
            config['offset'],
            config['amplitude'],
            config.get('frequency', 1.0),
            config.get('phase', 0.0),
        )
    if kind == 'sum_of_sines':
        return SumOfSines(
            config['offset'],
            [
                (term['amplitude'], term['frequency'], term.get('phase', 0.0))
                for term in config['terms']
            ],
        )
    if kind == 'quintic':
        return Quintic(
            config['start'], config['goal'], config['duration'], config.get('start_time', 0.0)
        )
    raise ValueError(
        f'trajectory type must be one of sinusoid, sum_of_sines, quintic; got {kind!r}'
    )
