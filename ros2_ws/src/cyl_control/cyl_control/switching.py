"""
Bumpless hand-over between controllers at run time.

When a new controller takes over at time t_s, its torque is offset by the difference between the
torque the previous controller commanded last and the new controller's first torque; the offset
decays as exp(-(t - t_s) / handover_time). The torque at the switch tick therefore equals the last
torque commanded (no jump), and after a few ``handover_time`` the new controller acts alone.
``handover_time`` = 0 switches abruptly.
"""

from __future__ import annotations

import math

import numpy as np


class BumplessSwitch:
    """Hosts the active controller; ``switch`` hands over to another at the next ``compute``."""

    def __init__(self, controller, handover_time: float):
        if not handover_time >= 0.0:
            raise ValueError(f'handover_time must be >= 0, got {handover_time!r}')
        self.active = controller
        self.handover_time = handover_time
        self.reset()

    def reset(self) -> None:
        self.active.reset()
        self.last_torque = None
        self._incoming = None
        self._offset = None  # (switch time [s], torque offset)
        self.last_switch_time = None  #: when the last hand-over happened [s]

    def switch(self, controller) -> None:
        """Hand over to ``controller`` (reset first) from the next tick on."""
        controller.reset()
        self._incoming = controller

    def compute(self, t: float, q, dq, q_d, dq_d, ddq_d) -> np.ndarray:
        if self._incoming is not None:
            self.active, self._incoming = self._incoming, None
            self.last_switch_time = t
            torque = self.active.compute(t, q, dq, q_d, dq_d, ddq_d)
            if self.last_torque is not None and self.handover_time > 0.0:
                self._offset = (t, self.last_torque - torque)
        else:
            torque = self.active.compute(t, q, dq, q_d, dq_d, ddq_d)
        if self._offset is not None:
            switch_time, offset = self._offset
            decay = math.exp(-(t - switch_time) / self.handover_time)
            torque = torque + decay * offset
            if decay < 1e-12:
                self._offset = None
        self.last_torque = torque
        return torque
