"""
PID baseline: tau = kp e + ki integral(e) dt + kd de per joint, no model terms.

The error is e = q_d - q (Eq. 10).
"""

from __future__ import annotations

import numpy as np

from .base import Controller, controller_schema


class PidController(Controller):
    """
    The paper's PID with kp, ki, kd = 20, 2, 30 on every joint.

    The integral is the rectangle sum including the current sample, I_k = I_{k-1} + e_k h (h =
    control period); de = dq_d - dq uses the measured velocity, so nothing is differentiated
    numerically.
    """

    name = 'pid'
    schema = controller_schema(name)

    def __init__(self, scenario, params):
        super().__init__(scenario, params)
        self.reset()

    def reset(self) -> None:
        self.error_integral = np.zeros(3)

    def torque(self, t, q, dq, q_d, dq_d, ddq_d):
        error = q_d - q
        self.error_integral += error * self.period
        gains = self.params
        return gains.kp * error + gains.ki * self.error_integral + gains.kd * (dq_d - dq)
