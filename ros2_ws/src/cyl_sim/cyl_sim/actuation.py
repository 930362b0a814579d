"""
The actuator model: the torque the joints receive for a commanded torque, ROS-free.

The plant applies, over [t_k, t_k+1), the command of tick k - d (d = ``delay_periods``, a
transport delay of whole control periods; zero torque for the first d periods, before any command
arrived), limited per joint to |tau_i| <= limit_i (torque saturation). Both are off by default
(scenario keys ``actuator.delay_periods`` and ``actuator.saturation``). ``integrator.Plant`` holds
an ``Actuator`` and steps under its output, so the offline engine and the plant node (and the batch
engine, on (3, B) arrays) apply the same torque.
"""

from __future__ import annotations

from collections import deque

import numpy as np


class Actuator:
    """
    A d-period command delay followed by per-joint saturation (module docstring).

    ``limit``: (3,) [N m, N, N], or a batch's (3, B) of one limit per instance (inf: none).
    """

    def __init__(self, delay_periods: int = 0, limit=None):
        if int(delay_periods) != delay_periods or delay_periods < 0:
            raise ValueError(f'delay_periods must be a whole number >= 0, got {delay_periods!r}')
        self.delay_periods = int(delay_periods)
        self.limit = None if limit is None else np.asarray(limit, dtype=float)  #: [N m, N, N]
        self.reset()

    @property
    def ideal(self) -> bool:
        """Return True when the joints receive the command unchanged."""
        return self.delay_periods == 0 and self.limit is None

    def reset(self) -> None:
        """Forget the commands in transit."""
        self.pending = deque()

    def apply(self, command):
        """
        Return the torque applied over this period for the ``command`` of this tick.

        ``command`` is (3,) or a batch's (3, B) array.
        """
        if self.ideal:
            return command
        command = np.asarray(command, dtype=float)
        self.pending.append(command)
        torque = (
            self.pending.popleft()
            if len(self.pending) > self.delay_periods
            else np.zeros_like(command)
        )
        if self.limit is None:
            return torque
        limit = self.limit
        if limit.ndim < torque.ndim:  # one limit for a whole batch: (3, 1)
            limit = limit.reshape((3,) + (1,) * (torque.ndim - 1))
        return np.clip(torque, -limit, limit)


def actuator_of(config: dict) -> Actuator:
    """Return the ``Actuator`` of a resolved scenario mapping's ``actuator`` keys."""
    saturation = config['saturation']
    return Actuator(
        config['delay_periods'], saturation['limit'] if saturation['enabled'] else None
    )


def stacked_actuator(configs: list, index) -> Actuator:
    """
    Return the actuator of a batch: ``configs`` the distinct ``actuator`` mappings, one delay.

    ``index`` (B,) is each instance's mapping; the instances without saturation get an infinite
    limit. One mapping gives ``actuator_of``'s actuator.
    """
    if len(configs) == 1:
        return actuator_of(configs[0])
    delays = {c['delay_periods'] for c in configs}
    if len(delays) > 1:
        raise ValueError(f'the instances of a batch need one actuator.delay_periods, got {delays}')
    limits = [c['saturation']['limit'] if c['saturation']['enabled'] else [np.inf] * 3
              for c in configs]
    return Actuator(delays.pop(), np.array(limits, dtype=float).T[:, np.asarray(index)])
