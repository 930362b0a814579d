"""
Computed-torque baseline: the robust law's nominal feed-forward with a PD (and optional I) on M0.

The textbook law (Spong, Hutchinson and Vidyasagar, Robot Modeling and Control, ch. 8; Lynch and
Park, Modern Robotics, ch. 11.4), with the nominal model M0, C0, G0 the robust law uses (Eq. 8):

    e = q_d - q,  de = dq_d - dq                                            (Eq. 10)
    a = ddq_d + kd de + kp e + ki integral(e) dt
    tau = M0(q) a + C0(q, dq) dq_d + G0                                     (Eq. 8's form)

so it differs from the robust law (Eq. 27-29, 37) only in u: a fixed PD in place of the
state-dependent k ||u_eq|| S. Unset, kd and kp are the robust law's effective PD at the constants
``c`` and ``k``: in ``linear`` mode u = k ||u_eq|| (de + c e), and along the desired trajectory
(e = 0, dq = dq_d) ||u_eq|| of Eq. 29 is rho ||ddq_d|| + (alpha + beta) ||dq_d|| + phi; its mean
over the run's control ticks, times k, is kd, and kp = c kd. The comparison with the robust law at
these gains isolates what the robust term adds. The integral is the rectangle sum including the
current sample, the PID's (``PidController``, whose law gives the feedback part).
"""

from __future__ import annotations

import functools
import json
import math

from cyl_sim import trajectories
from cyl_sim.integrator import seconds
from cyl_sim.model import rigid_body_torque

from .base import controller_schema
from .pid import PidController
from .robust import robust_bounds


def robust_effective_gain(scenario, c: float, k: float) -> float:
    """
    Return k times the mean ||u_eq|| of Eq. 29 along the desired trajectory [1/s].

    With e = 0 and dq = dq_d, over the control ticks t_k = k h of ``scenario``; rho, alpha, beta,
    phi are the robust law's defaults for ``c`` (``robust_bounds``).
    """
    bounds = robust_bounds(scenario, c)
    speed, acceleration = mean_desired_norms(
        json.dumps(scenario.config['trajectory'], sort_keys=True),
        scenario.period_ns,
        scenario.num_ticks,
    )
    return k * (
        bounds['rho'] * acceleration + (bounds['alpha'] + bounds['beta']) * speed + bounds['phi']
    )


@functools.lru_cache(maxsize=1024)
def mean_desired_norms(trajectory: str, period_ns: int, ticks: int) -> tuple:
    """
    Return the means of ||dq_d|| and ||ddq_d|| over ticks t_k = k h, k = 0..N.

    ``trajectory`` is a scenario's ``trajectory`` mapping as JSON; cached, since every controller
    of a study's samples of one trajectory asks the same.
    """
    desired = trajectories.from_config(json.loads(trajectory))
    speed = acceleration = 0.0
    for tick in range(ticks + 1):
        _, dq_d, ddq_d = desired.sample(seconds(tick * period_ns))
        speed += math.hypot(*dq_d.tolist())
        acceleration += math.hypot(*ddq_d.tolist())
    return speed / (ticks + 1), acceleration / (ticks + 1)


class ComputedTorqueController(PidController):
    """
    Nominal computed torque with PD(+I) gains on the acceleration (module docstring).

    The PID law of ``PidController`` (its integral too) gives the acceleration's feedback part.
    """

    name = 'computed_torque'
    schema = controller_schema(name)

    @classmethod
    def defaults(cls, scenario, overrides=None) -> dict:
        values = super().defaults(scenario) | (overrides or {})
        if 'kd' not in values:
            values['kd'] = robust_effective_gain(scenario, values['c'], values['k'])
        if 'kp' not in values:
            values['kp'] = values['c'] * values['kd']
        return values

    def torque(self, t, q, dq, q_d, dq_d, ddq_d):
        pid = super().torque(t, q, dq, q_d, dq_d, ddq_d)  # kp e + ki int(e) + kd de, on M0 below
        return rigid_body_torque(self.nominal, q, dq, dq_d, ddq_d + pid)
