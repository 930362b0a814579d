"""
The one controller interface: ``reset()`` and ``compute(t, q, dq, q_d, dq_d, ddq_d) -> tau``.

Each controller's constants are declared in its parameter schema
(``cyl_control/parameters/<name>.yaml``: default, description, range); the offline engine, the CLI
and the ROS node shell all build controllers through ``from_scenario``, which checks the values
against the schema and hands the controller its frozen value object ``params``
(``self.params.kp``).
"""

from __future__ import annotations

import dataclasses
from itertools import chain
import math

from cyl_msgs_util.parameters import package_schema, ParameterSchema
from cyl_sim.model import NUM_JOINTS
import numpy as np


def controller_schema(name: str) -> ParameterSchema:
    """
    Return the parameter schema of the controller ``name``.

    The schema is the package's ``cyl_control/parameters/<name>.yaml``.
    """
    return package_schema('cyl_control', name)


class Controller:
    """Base of every controller: validated inputs in, joint torques [N m, N, N] out."""

    name = ''
    schema: ParameterSchema  #: the controller's constants (``controller_schema(name)``)
    #: ``torque`` receives float arrays of shape (3,); False: lists of three floats, for a law
    #: written per component (which the batch engine also runs on the rows of (3, B) arrays)
    array_inputs = True

    @classmethod
    def defaults(cls, scenario, overrides=None) -> dict:
        """
        Return the default parameter values.

        A controller whose defaults derive from the scenario (and from the overridden values)
        overrides this.
        """
        return cls.schema.defaults

    @classmethod
    def from_scenario(cls, scenario, **overrides) -> 'Controller':
        """
        Build a controller for ``scenario`` with some parameters overridden.

        The controller takes the scenario's nominal model and control period. A value the schema
        refuses is a ValueError (ParameterError) naming the parameter.
        """
        checked = cls.schema.check(overrides)
        return cls(scenario, cls.schema.frozen(cls.defaults(scenario, checked) | checked))

    def __init__(self, scenario, params):
        self.nominal = scenario.nominal
        self.period = scenario.period
        self.params = params  #: the frozen constants (``schema.frozen``)

    @property
    def values(self) -> dict:
        """Return the constants by name."""
        return dataclasses.asdict(self.params)

    def reset(self) -> None:
        """Forget all internal state (integrators, memories, estimates)."""

    def state_bytes(self) -> int:
        """
        Return the bytes of the numpy arrays the controller holds, its operators' included.

        A fractional operator's history and tables, say: what one instance of it keeps in memory.
        """
        seen, total, pending = set(), 0, [self]
        while pending:
            value = pending.pop()
            if id(value) in seen:
                continue
            seen.add(id(value))
            if isinstance(value, np.ndarray):
                total += value.nbytes
            elif isinstance(value, (list, tuple)):
                pending += value
            elif hasattr(value, '__dict__') and not isinstance(value, type):
                pending += vars(value).values()
        return total

    def compute(self, t: float, q, dq, q_d, dq_d, ddq_d) -> np.ndarray:
        """
        Return joint torques for the measured state (q, dq) and the desired at time t [s].

        The desired is (q_d, dq_d, ddq_d).
        """
        names = ('q', 'dq', 'q_d', 'dq_d', 'ddq_d')
        try:
            signals = [
                v.tolist() if isinstance(v, np.ndarray) else list(map(float, v))
                for v in (q, dq, q_d, dq_d, ddq_d)
            ]
            well_formed = all(len(v) == NUM_JOINTS for v in signals)
            finite = well_formed and all(map(math.isfinite, chain.from_iterable(signals)))
        except (TypeError, ValueError):  # not numbers, or nested (a 2-D array's rows)
            well_formed = False
        if not well_formed:
            raise ValueError(
                f'controller inputs {", ".join(names)} must each have {NUM_JOINTS} entries, got '
                f'{[np.shape(v) for v in (q, dq, q_d, dq_d, ddq_d)]}'
            )
        if not (finite and math.isfinite(t)):
            bad = [n for n, v in zip(names, signals) if not all(map(math.isfinite, v))]
            raise ValueError(f'controller input not finite: {", ".join(bad) or "t"}')
        if self.array_inputs:
            signals = [np.array(v) for v in signals]
        return np.array(self.torque(t, *signals))

    def torque(self, t, q, dq, q_d, dq_d, ddq_d):
        """Apply the control law proper to validated inputs (see ``array_inputs``)."""
        raise NotImplementedError
