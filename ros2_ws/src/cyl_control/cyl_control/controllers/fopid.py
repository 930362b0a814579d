"""
FOPID (PI^lambda D^mu) baseline: tau = kp e + ki D^-lambda e + kd D^mu e per joint, e = q_d - q.

Fractional operators are Grünwald–Letnikov on the error sampled at the control period
(``cyl_control.fractional``), first order in the step, with a configurable memory length (default:
the whole run). No model terms.
"""

from __future__ import annotations

from .base import Controller, controller_schema
from ..fractional import GrunwaldLetnikov


class FopidController(Controller):
    """The paper's FOPID: kp = 30, ki = 2, kd = 30, lambda = 0.5, mu = 0.35."""

    name = 'fopid'
    schema = controller_schema(name)

    def __init__(self, scenario, params):
        super().__init__(scenario, params)
        samples = max(1, round(params.memory / self.period)) if params.memory > 0 else None
        self.integral = GrunwaldLetnikov(-params.lambda_order, self.period, 3, samples)
        self.derivative = GrunwaldLetnikov(params.mu_order, self.period, 3, samples)

    def reset(self) -> None:
        self.integral.reset()
        self.derivative.reset()

    def torque(self, t, q, dq, q_d, dq_d, ddq_d):
        error = q_d - q
        gains = self.params
        return (
            gains.kp * error
            + gains.ki * self.integral.update(error)
            + gains.kd * self.derivative.update(error)
        )
