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


def rk4_joint_step(acceleration, t: float, state, h: float, torque) -> tuple:
    """
    One classical Runge-Kutta step of size h [s] of q' = dq, dq' = ddq for three joints.

    ``state`` is (q1, q2, q3, dq1, dq2, dq3), floats (one robot) or equal-shape arrays (a batch);
    ``acceleration(t, q1, q2, q3, dq1, dq2, dq3, tau1, tau2, tau3)`` returns (ddq1, ddq2, ddq3)
    under the held ``torque`` (tau1, tau2, tau3). Written out per component (the positions' slopes
    are the stages' velocities): the same operations, in the same order, as RK4 on the
    six-component state, with no intermediate lists. Returns the new state.
    """
    half, sixth = 0.5 * h, h / 6.0
    tau1, tau2, tau3 = torque
    q1, q2, q3, v1, v2, v3 = state
    a1, b1, c1 = acceleration(t, q1, q2, q3, v1, v2, v3, tau1, tau2, tau3)
    p1, p2, p3 = q1 + half * v1, q2 + half * v2, q3 + half * v3
    w1, w2, w3 = v1 + half * a1, v2 + half * b1, v3 + half * c1
    a2, b2, c2 = acceleration(t + half, p1, p2, p3, w1, w2, w3, tau1, tau2, tau3)
    r1, r2, r3 = q1 + half * w1, q2 + half * w2, q3 + half * w3
    u1, u2, u3 = v1 + half * a2, v2 + half * b2, v3 + half * c2
    a3, b3, c3 = acceleration(t + half, r1, r2, r3, u1, u2, u3, tau1, tau2, tau3)
    s1, s2, s3 = q1 + h * u1, q2 + h * u2, q3 + h * u3
    z1, z2, z3 = v1 + h * a3, v2 + h * b3, v3 + h * c3
    a4, b4, c4 = acceleration(t + h, s1, s2, s3, z1, z2, z3, tau1, tau2, tau3)
    return (
        q1 + sixth * (v1 + 2.0 * w1 + 2.0 * u1 + z1),
        q2 + sixth * (v2 + 2.0 * w2 + 2.0 * u2 + z2),
        q3 + sixth * (v3 + 2.0 * w3 + 2.0 * u3 + z3),
        v1 + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
        v2 + sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4),
        v3 + sixth * (c1 + 2.0 * c2 + 2.0 * c3 + c4),
    )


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
        acceleration, torque = self.manipulator.joint_acceleration, applied.tolist()
        h = seconds(self.period_ns) / self.substeps
        t0 = seconds(self.time_ns)
        state = self._state
        for j in range(self.substeps):
            state = rk4_joint_step(acceleration, t0 + j * h, state, h, torque)
        if not all(map(math.isfinite, state)):
            raise FloatingPointError(
                f'plant state became non-finite at t = {seconds(self.time_ns):.6f} s'
            )
        self._state = state
        self.applied_torque = applied
        self.tick += 1
