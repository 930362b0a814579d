"""FOPID (PI^lambda D^mu) baseline: tau = kp e + ki D^-lambda e + kd D^mu e per joint, e = q_d - q.

Fractional operators are Grünwald–Letnikov on the error sampled at the control period (``cyl_control.fractional``),
first order in the step, with a configurable memory length (default: the whole run). No model terms.
"""
from __future__ import annotations

from ..fractional import GrunwaldLetnikov
from .base import Controller, Parameter


class FopidController(Controller):
    """The paper's FOPID: kp = 30, ki = 2, kd = 30, lambda = 0.5, mu = 0.35."""

    name = 'fopid'
    parameters = (
        Parameter('kp', 30.0, 'proportional gain', minimum=0.0),
        Parameter('ki', 2.0, 'fractional integral gain', minimum=0.0),
        Parameter('kd', 30.0, 'fractional derivative gain', minimum=0.0),
        Parameter('lambda_order', 0.5, 'integral order lambda', minimum=0.0, maximum=2.0),
        Parameter('mu_order', 0.35, 'derivative order mu', minimum=0.0, maximum=2.0),
        Parameter('memory', 0.0, 'GL memory length [s]; 0 keeps the whole run', minimum=0.0),
    )

    def __init__(self, scenario, kp, ki, kd, lambda_order, mu_order, memory):
        super().__init__(scenario, kp=kp, ki=ki, kd=kd, lambda_order=lambda_order, mu_order=mu_order, memory=memory)
        self.kp, self.ki, self.kd = kp, ki, kd
        samples = max(1, round(memory / self.period)) if memory > 0 else None
        self.integral = GrunwaldLetnikov(-lambda_order, self.period, 3, samples)
        self.derivative = GrunwaldLetnikov(mu_order, self.period, 3, samples)

    def reset(self) -> None:
        self.integral.reset()
        self.derivative.reset()

    def torque(self, t, q, dq, q_d, dq_d, ddq_d):
        error = q_d - q
        return self.kp * error + self.ki * self.integral.update(error) + self.kd * self.derivative.update(error)
