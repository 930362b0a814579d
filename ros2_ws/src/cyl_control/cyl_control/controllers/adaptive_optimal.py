"""
Adaptive optimal baseline, after Torres et al.

(2014): LQR gains on the linearised estimated model, plus online estimation of the inertial
parameters theta = [J13, m2 + 4 m3, m3] (the model is linear in them, see
``cyl_sim.model.regressor``).

The law, with x = [q - q_d; dq - dq_d] and hats for the current estimates:

1. Every ``riccati_period`` s, linearise the estimated error dynamics along the measured state, A =
   [[0, I], [0, -M^-1 C](q, dq)],  B = [[0], [M^-1](q)], and solve the continuous algebraic Riccati
   equation A'P + PA - P B R^-1 B' P + Q = 0 (``lqr_gain``) for K = R^-1 B' P = [K_p  K_d], with
   Q = diag(q_position I, q_velocity I), R = r I.
2. Reference velocity dq_r = dq_d - L (q - q_d), L = K_d^-1 K_p, so that -K x = -K_d s with s = dq
   - dq_r = (dq - dq_d) + L (q - q_d).
3. tau = Y(q, dq, dq_r, ddq_r) theta_hat - K x, ddq_r = ddq_d - L (dq - dq_d):
   certainty-equivalence feed-forward of the estimated model plus the optimal feedback.
4. theta_hat <- theta_hat - h Gamma (Y' s + sigma (theta_hat - theta0)) (gradient adaptation with
   sigma-modification toward the nominal theta0, explicit Euler at the control period h), then
   projected onto [theta_min_ratio, theta_max_ratio] x nominal.

With the exact dynamics and K_d positive definite, V = 1/2 s'Ms + 1/2 theta~' Gamma^-1 theta~ has
dV/dt = -s' K_d s (Slotine-Li), so s -> 0 and the estimates stop drifting; with persistent
excitation and no unmodelled friction or disturbance they converge to the true parameters.

Friction and T_d are unmodelled, and the pure gradient law (sigma = 0) integrates them into the
estimates without bound: in the paper's scenario J13 drifts from 1 to about 0.25 against a true
1.2, held only by the projection. The sigma-modification (Ioannou and Kokotovic, 1983; Ioannou and
Sun, Robust Adaptive Control, ch. 8.4) adds the leakage -Gamma sigma (theta_hat - theta0), which
makes the estimation error ultimately bounded whatever the disturbance, at the price of a bias
toward theta0 (the estimates no longer converge exactly under persistent excitation). It is on by
default (sigma = 1 /s): J13 then stays at 0.99 in the paper's scenario, the tracking changes by
1% (rms ||e|| 0.0427 against 0.0423). m3 still moves (to about 0.38) even so: a constant T_d3 is
indistinguishable from a change of the m3 g gravity term the regressor carries.
"""

from __future__ import annotations

from cyl_sim.model import coriolis_matrix, inertia_matrix, LumpedParameters, regressor
import numpy as np

from .base import Controller, controller_schema


#: largest CARE residual, relative to |Q|, accepted from the eigenvector solution
CARE_TOLERANCE = 1e-9


def lqr_gain(A, B, Q, R):
    """
    Return (K, P) of the continuous-time LQR.

    P solves A'P + PA - P B R^-1 B' P + Q = 0, K = R^-1 B' P. P = X2 X1^-1 from the eigenvectors
    [X1; X2] of the Hamiltonian [[A, -B R^-1 B'], [-Q, -A']] whose eigenvalues lie in the open
    left half-plane (about 0.15 ms for the 6-state model, against 1.3 ms for scipy's Schur-based
    ``solve_continuous_are``); when those eigenvectors do not give a P of residual below
    ``CARE_TOLERANCE`` |Q| (a defective Hamiltonian, say), scipy's solver gives it.
    """
    n = A.shape[0]
    G = B @ np.linalg.solve(R, B.T)
    P = None
    eigenvalues, vectors = np.linalg.eig(np.block([[A, -G], [-Q, -A.T]]))
    stable = vectors[:, eigenvalues.real < 0.0]
    if stable.shape[1] == n:
        X1, X2 = stable[:n], stable[n:]
        with np.errstate(all='ignore'):
            candidate = np.linalg.solve(X1.T, X2.T).T.real
        candidate = 0.5 * (candidate + candidate.T)
        residual = A.T @ candidate + candidate @ A - candidate @ G @ candidate + Q
        if np.all(np.isfinite(residual)) and (
            np.abs(residual).max() <= CARE_TOLERANCE * np.abs(Q).max()
        ):
            P = candidate
    if P is None:
        from scipy.linalg import solve_continuous_are  # imported on first use: quick start-up

        P = solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P), P


def linearised_error_dynamics(params, q, dq):
    """
    Return (A, B) of the error dynamics of the model ``params``.

    The dynamics are linearised along the measured (q, dq).
    """
    inverse_inertia = np.linalg.inv(inertia_matrix(params, q))
    A = np.zeros((6, 6))
    A[:3, 3:] = np.eye(3)
    A[3:, 3:] = -inverse_inertia @ coriolis_matrix(params, q, dq)
    B = np.vstack([np.zeros((3, 3)), inverse_inertia])
    return A, B


class AdaptiveOptimalController(Controller):
    """
    LQR feedback re-solved on the estimated model, with gradient estimation of theta.

    See the module docstring.
    """

    name = 'adaptive_optimal'
    schema = controller_schema(name)

    def __init__(self, scenario, params):
        super().__init__(scenario, params)
        self.Q = np.diag([params.q_position] * 3 + [params.q_velocity] * 3)
        self.R = params.r * np.eye(3)
        self.resolve_every = max(1, round(params.riccati_period / self.period))
        theta0 = self.nominal.linear_parameters()
        self.theta_bounds = (params.theta_min_ratio * theta0, params.theta_max_ratio * theta0)
        self.prior = theta0
        self.reset()

    def reset(self) -> None:
        self.theta = self.nominal.linear_parameters()
        self.ticks = 0
        self.gain = self.slope = None

    def estimated_parameters(self) -> LumpedParameters:
        """Return the model with the current estimates theta_hat."""
        return LumpedParameters(*self.theta, g=self.nominal.g)

    def torque(self, t, q, dq, q_d, dq_d, ddq_d):
        model = self.estimated_parameters()
        if self.ticks % self.resolve_every == 0:
            self.gain, _ = lqr_gain(*linearised_error_dynamics(model, q, dq), self.Q, self.R)
            self.slope = np.linalg.solve(self.gain[:, 3:], self.gain[:, :3])  # L = K_d^-1 K_p
        self.ticks += 1
        slope = self.slope
        position_error, velocity_error = q - q_d, dq - dq_d
        dq_r = dq_d - slope @ position_error
        ddq_r = ddq_d - slope @ velocity_error
        Y = regressor(model, q, dq, dq_r, ddq_r)
        tau = Y @ self.theta - self.gain @ np.concatenate([position_error, velocity_error])
        s = dq - dq_r
        leakage = self.params.sigma * (self.theta - self.prior)
        step = self.period * self.params.adaptation_gain * (Y.T @ s + leakage)
        self.theta = np.clip(self.theta - step, *self.theta_bounds)
        return tau
