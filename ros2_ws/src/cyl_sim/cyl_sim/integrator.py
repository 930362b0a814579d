"""
Fixed-step RK4 and the zero-order-hold plant stepper.

Simulation time is counted in integer nanoseconds (tick * period_ns) so that every consumer,
offline or through ROS stamps, derives the identical float time with ``seconds``.
"""

from __future__ import annotations

import math

import numpy as np

from .actuation import Actuator
from .model import Manipulator, NUM_JOINTS


def seconds(time_ns: int) -> float:
    """
    Convert integer nanoseconds to float seconds.

    The one conversion used everywhere (offline and on stamps).
    """
    return time_ns / 1e9


def rk4_step(derivative, t: float, state: list, h: float) -> list:
    """
    One classical Runge-Kutta step of size h [s] for dx/dt = derivative(t, x).

    ``state`` is a list of components (floats, or arrays for a batch); ``derivative`` returns the
    same.
    """
    half = 0.5 * h
    k1 = derivative(t, state)
    k2 = derivative(t + half, [x + half * k for x, k in zip(state, k1)])
    k3 = derivative(t + half, [x + half * k for x, k in zip(state, k2)])
    k4 = derivative(t + h, [x + h * k for x, k in zip(state, k3)])
    sixth = h / 6.0
    return [
        x + sixth * (a + 2.0 * b + 2.0 * c + d) for x, a, b, c, d in zip(state, k1, k2, k3, k4)
    ]


def _check_vector(values, name: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.shape != (NUM_JOINTS,):
        raise ValueError(f'{name} must have shape ({NUM_JOINTS},), got shape {array.shape}')
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{name} must be finite, got {array.tolist()}')
    return array


class Plant:
    """
    The manipulator advanced one control period at a time.

    The torque is held constant over a period (zero-order hold). ``actuator`` (a
    ``cyl_sim.actuation.Actuator``, default ideal) turns each period's command into the torque
    applied, ``applied_torque``.
    """

    def __init__(
        self,
        manipulator: Manipulator,
        period_ns: int,
        q0,
        dq0,
        substeps: int = 1,
        actuator: Actuator | None = None,
    ):
        if int(period_ns) != period_ns or period_ns <= 0:
            raise ValueError(
                f'control period must be a positive whole number of nanoseconds, got {period_ns!r}'
            )
        if int(substeps) != substeps or substeps < 1:
            raise ValueError(f'substeps must be a positive integer, got {substeps!r}')
        self.manipulator = manipulator
        self.period_ns = int(period_ns)
        self.substeps = int(substeps)
        self.actuator = Actuator() if actuator is None else actuator
        self._initial = (_check_vector(q0, 'q0'), _check_vector(dq0, 'dq0'))
        self.reset()

    def reset(self) -> None:
        """Back to the initial state at t = 0."""
        self.tick = 0
        self._state = [float(v) for v in np.concatenate(self._initial)]
        self.actuator.reset()
        #: the torque applied over the period that ended at the current state [N m, N, N]
        self.applied_torque = np.zeros(NUM_JOINTS)

    @property
    def time_ns(self) -> int:
        return self.tick * self.period_ns

    @property
    def q(self) -> np.ndarray:
        """Joint positions [rad, m, m]."""
        return np.array(self._state[:NUM_JOINTS])

    @property
    def dq(self) -> np.ndarray:
        """Joint velocities [rad/s, m/s, m/s]."""
        return np.array(self._state[NUM_JOINTS:])

    def step(self, tau) -> None:
        """
        Advance one control period under the command ``tau`` [N m, N, N].

        The actuator's torque for it is held constant over the period.
        """
        try:
            tau1, tau2, tau3 = map(float, tau.tolist() if isinstance(tau, np.ndarray) else tau)
        except (TypeError, ValueError):
            tau1 = tau2 = tau3 = None
        if tau1 is None or not (
            math.isfinite(tau1) and math.isfinite(tau2) and math.isfinite(tau3)
        ):
            _check_vector(tau, 'tau')  # raises, naming the problem
        applied = self.actuator.apply(np.array((tau1, tau2, tau3)))
        tau1, tau2, tau3 = applied.tolist()
        acceleration = self.manipulator.joint_acceleration

        def derivative(t, x):
            return [x[3], x[4], x[5], *acceleration(t, *x, tau1, tau2, tau3)]

        h = seconds(self.period_ns) / self.substeps
        t0 = seconds(self.time_ns)
        state = self._state
        for j in range(self.substeps):
            state = rk4_step(derivative, t0 + j * h, state, h)
        if not all(map(math.isfinite, state)):
            raise FloatingPointError(
                f'plant state became non-finite at t = {seconds(self.time_ns):.6f} s'
            )
        self._state = state
        self.applied_torque = applied
        self.tick += 1
