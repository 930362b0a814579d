"""
The paper's robust controller (Eq. 8, 16, 27-29, 37): sign, linear and boundary-layer switching.

Control law, with the nominal model M0, C0, N0 = G0 (the controller knows no friction and no T_d):

    e = q_d - q,  S = de + c e                                              (Eq. 10, 16)
    ||u_eq|| = rho ||ddq_d|| + alpha ||dq_d|| + beta ||dq|| + d ||de|| + phi   (Eq. 29)
    u = k ||u_eq|| sign(S)       mode 'sign'        (Eq. 27)
    u = k ||u_eq|| S             mode 'linear'      (u_rs, Eq. 37)
    u = k ||u_eq|| sat(S / Phi)  mode 'saturation'  (boundary layer of width Phi; not in the
                                                     paper)
    tau = M0 ddq_d + C0 dq_d + N0 + M0 u                      (Eq. 8, M0 for the unknown M)

Default constants, derived from the scenario's ``design_uncertainty`` (relative mass error s,
friction bounds, disturbance bound, workspace radius r_max and speed bound v_max) and the nominal
model, P0 = m2 + 4 m3:

    mu1   = (1 - s) min(J13, P0, m3)          smallest eigenvalue of the true M (Property 1, Eq. 2)
    d_m   = s max(J13 + P0 r_max^2, P0, m3)   ||Delta M|| (Delta M = s M0 is diagonal)      (Eq. 7)
    d_c   = s P0 r_max sqrt(3) v_max          Frobenius bound of ||Delta C|| = s ||C0||     (Eq. 7)
    d_N   = s m3 g + sqrt(3) F_s + ||T_d||    gravity error, static friction, disturbance   (Eq. 7)
    rho = d_m / mu1,  alpha = d_c / mu1,  beta = F_d / mu1,  phi = d_N / mu1         (Eq. 14-15)
    gamma = (1 + s) P0 r_max sqrt(3) v_max / mu1   bound of ||M^-1 C de|| / ||de||     (Eq. 12)
    d = c + gamma

Eq. 28 writes the M^-1 C de term of Eq. 12 as -gamma ||de||; a bound on ||u_eq|| (Eq. 20) must add
it, so the default is d = c + gamma. Every constant may be overridden.
"""

from __future__ import annotations

import math

from cyl_sim.model import rigid_body_torque, sign
import numpy as np

from .base import Controller, controller_schema


MODES = controller_schema('robust')['mode'].choices


def robust_bounds(scenario, c: float) -> dict:
    """
    Return the default rho, alpha, beta, d, phi of Eq. 29 for ``scenario``'s design uncertainty.

    See the module docstring.
    """
    bounds, nominal = scenario.design_uncertainty, scenario.nominal
    s, radial = bounds.mass_scale, nominal.radial_mass
    if s >= 1.0:
        raise ValueError(
            f'design_uncertainty.mass_scale must be below 1 to bound M away from 0, got {s}'
        )
    mu1 = (1.0 - s) * min(nominal.J13, radial, nominal.m3)
    delta_m = s * max(nominal.J13 + radial * bounds.radial_max**2, radial, nominal.m3)
    coriolis_bound = radial * bounds.radial_max * math.sqrt(3.0) * bounds.speed_max
    delta_n = (
        s * nominal.m3 * nominal.g
        + math.sqrt(3.0) * bounds.static
        + float(np.linalg.norm(bounds.external))
    )
    return {
        'rho': delta_m / mu1,
        'alpha': s * coriolis_bound / mu1,
        'beta': bounds.viscous / mu1,
        'd': c + (1.0 + s) * coriolis_bound / mu1,
        'phi': delta_n / mu1,
    }


def sliding_surface(error, error_rate, c: float):
    """S = de + c e (Eq. 16)."""
    return error_rate + c * error


def norm(vector):
    """
    Return the Euclidean norm of three components.

    The components are floats, or equal-shape arrays: one norm per batch member.
    """
    return (vector[0] * vector[0] + vector[1] * vector[1] + vector[2] * vector[2]) ** 0.5


def saturation(x):
    """sat(x): x clipped to [-1, 1], for a float or a numpy array."""
    if isinstance(x, np.ndarray):
        return np.clip(x, -1.0, 1.0)
    return -1.0 if x < -1.0 else (1.0 if x > 1.0 else x)


class RobustController(Controller):
    """Robust tracking controller of Eq. 27-29 with the switching function chosen by ``mode``."""

    name = 'robust'
    array_inputs = False
    schema = controller_schema(name)

    @classmethod
    def defaults(cls, scenario, overrides=None) -> dict:
        values = super().defaults(scenario) | (overrides or {})
        return values | robust_bounds(scenario, values['c'])

    def equivalent_control_bound(self, dq, dq_d, ddq_d, error_rate):
        """||u_eq|| of Eq. 29."""
        p = self.params
        return (
            p.rho * norm(ddq_d)
            + p.alpha * norm(dq_d)
            + p.beta * norm(dq)
            + p.d * norm(error_rate)
            + p.phi
        )

    def switching(self, surface):
        """sign(S), S or sat(S / Phi) of one component of S, by mode."""
        if self.params.mode == 'sign':
            return sign(surface)
        if self.params.mode == 'linear':
            return surface
        return saturation(surface / self.params.boundary_layer)

    def torque(self, t, q, dq, q_d, dq_d, ddq_d):
        """
        Apply the law per component.

        The inputs are three floats each (``array_inputs`` False), or three arrays in the batch
        engine.
        """
        error = [desired - measured for desired, measured in zip(q_d, q)]
        error_rate = [desired - measured for desired, measured in zip(dq_d, dq)]
        gain = self.params.k * self.equivalent_control_bound(dq, dq_d, ddq_d, error_rate)
        c = self.params.c
        u = [gain * self.switching(sliding_surface(e, de, c)) for e, de in zip(error, error_rate)]
        # Eq. 8 with M0 for M: tau = M0 (ddq_d + u) + C0 dq_d + G0
        return rigid_body_torque(self.nominal, q, dq, dq_d, [a + b for a, b in zip(ddq_d, u)])
