"""The one controller interface: ``reset()`` and ``compute(t, q, dq, q_d, dq_d, ddq_d) -> tau``.

Each controller declares its constants as ``Parameter`` descriptors (default, description, range); the offline
engine, the CLI and the ROS node shell all build controllers through ``from_scenario`` from those declarations.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import chain

import numpy as np

from cyl_sim.model import NUM_JOINTS


@dataclass(frozen=True)
class Parameter:
    """A controller constant: name, default, description and allowed range or choices."""

    name: str
    default: object               #: a number or string; None when derived from the scenario (see ``defaults``)
    description: str
    minimum: float | None = None  #: inclusive lower bound
    maximum: float | None = None  #: inclusive upper bound
    choices: tuple | None = None  #: allowed string values
    integer: bool = False

    def check(self, value):
        """The value, converted, or ValueError naming the parameter and what it allows."""
        if self.choices is not None:
            if value not in self.choices:
                raise ValueError(f"parameter {self.name} must be one of {', '.join(self.choices)}, got {value!r}")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f'parameter {self.name} must be a finite number, got {value!r}')
        if self.integer and int(value) != value:
            raise ValueError(f'parameter {self.name} must be a whole number, got {value!r}')
        if self.minimum is not None and value < self.minimum:
            raise ValueError(f'parameter {self.name} must be >= {self.minimum}, got {value!r}')
        if self.maximum is not None and value > self.maximum:
            raise ValueError(f'parameter {self.name} must be <= {self.maximum}, got {value!r}')
        return int(value) if self.integer else float(value)


class Controller:
    """Base of every controller: validated inputs in, joint torques [N m, N, N] out."""

    name = ''
    parameters: tuple = ()
    #: ``torque`` receives float arrays of shape (3,); False: lists of three floats, for a law written per
    #: component (which the batch engine also runs on the rows of (3, B) arrays)
    array_inputs = True

    @classmethod
    def defaults(cls, scenario, overrides=None) -> dict:
        """Default parameter values; a controller whose defaults derive from the scenario (and from the
        overridden values) overrides this."""
        return {p.name: p.default for p in cls.parameters}

    @classmethod
    def from_scenario(cls, scenario, **overrides) -> 'Controller':
        """A controller for ``scenario`` (its nominal model and control period) with some parameters overridden."""
        known = {p.name: p for p in cls.parameters}
        unknown = set(overrides) - set(known)
        if unknown:
            raise ValueError(f"unknown {cls.name} parameter {sorted(unknown)[0]}; allowed: {', '.join(known)}")
        values = cls.defaults(scenario, overrides) | overrides
        checked = {name: known[name].check(value) for name, value in values.items()}
        return cls(scenario, **checked)

    def __init__(self, scenario, **values):
        self.nominal = scenario.nominal
        self.period = scenario.period
        self.values = values

    def reset(self) -> None:
        """Forget all internal state (integrators, memories, estimates)."""

    def compute(self, t: float, q, dq, q_d, dq_d, ddq_d) -> np.ndarray:
        """Joint torques for the measured state (q, dq) and the desired (q_d, dq_d, ddq_d) at time t [s]."""
        names = ('q', 'dq', 'q_d', 'dq_d', 'ddq_d')
        try:
            signals = [v.tolist() if isinstance(v, np.ndarray) else list(map(float, v))
                       for v in (q, dq, q_d, dq_d, ddq_d)]
            well_formed = all(len(v) == NUM_JOINTS for v in signals)
            finite = well_formed and all(map(math.isfinite, chain.from_iterable(signals)))
        except (TypeError, ValueError):     # not numbers, or nested (a 2-D array's rows)
            well_formed = False
        if not well_formed:
            raise ValueError(f'controller inputs {", ".join(names)} must each have {NUM_JOINTS} entries, '
                             f'got {[np.shape(v) for v in (q, dq, q_d, dq_d, ddq_d)]}')
        if not (finite and math.isfinite(t)):
            bad = [n for n, v in zip(names, signals) if not all(map(math.isfinite, v))]
            raise ValueError(f"controller input not finite: {', '.join(bad) or 't'}")
        if self.array_inputs:
            signals = [np.array(v) for v in signals]
        return np.array(self.torque(t, *signals))

    def torque(self, t, q, dq, q_d, dq_d, ddq_d):
        """The control law proper, on validated inputs (see ``array_inputs``)."""
        raise NotImplementedError
