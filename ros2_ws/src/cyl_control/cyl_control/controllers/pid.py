"""PID baseline: tau = kp e + ki integral(e) dt + kd de per joint, no model terms; e = q_d - q (Eq. 10)."""
from __future__ import annotations

import numpy as np

from .base import Controller, Parameter


class PidController(Controller):
    """The paper's PID with kp, ki, kd = 20, 2, 30 on every joint.

    The integral is the rectangle sum including the current sample, I_k = I_{k-1} + e_k h (h = control period);
    de = dq_d - dq uses the measured velocity, so nothing is differentiated numerically.
    """

    name = 'pid'
    parameters = (
        Parameter('kp', 20.0, 'proportional gain [N/m or N m/rad]', minimum=0.0),
        Parameter('ki', 2.0, 'integral gain [N/(m s) or N m/(rad s)]', minimum=0.0),
        Parameter('kd', 30.0, 'derivative gain [N s/m or N m s/rad]', minimum=0.0),
    )

    def __init__(self, scenario, kp: float, ki: float, kd: float):
        super().__init__(scenario, kp=kp, ki=ki, kd=kd)
        self.kp, self.ki, self.kd = kp, ki, kd
        self.reset()

    def reset(self) -> None:
        self.error_integral = np.zeros(3)

    def torque(self, t, q, dq, q_d, dq_d, ddq_d):
        error = q_d - q
        self.error_integral += error * self.period
        return self.kp * error + self.ki * self.error_integral + self.kd * (dq_d - dq)
