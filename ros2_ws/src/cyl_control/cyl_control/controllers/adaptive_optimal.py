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

from cyl_sim.model import coriolis_matrix, inertia_diagonal, LumpedParameters, regressor
import numpy as np

from .base import Controller, controller_schema


#: largest CARE residual, relative to |Q|, accepted from the eigenvector solution
CARE_TOLERANCE = 1e-9


def _transposed(matrices):
    """Return the transposes of a matrix or of a stack of them (the last two axes)."""
    return np.swapaxes(matrices, -1, -2)


def _times(matrices, vectors):
    """Return M v of a matrix and a vector, or of stacks of them ((..., n, m) and (..., m))."""
    if vectors.ndim == 1:
        return matrices @ vectors
    return (matrices @ vectors[..., None])[..., 0]


def _diagonal(entries):
    """Return the diagonal matrix of ``entries`` (..., n) [(..., n, n)]."""
    entries = np.asarray(entries, dtype=float)
    n = entries.shape[-1]
    matrix = np.zeros(entries.shape + (n,))
    matrix[..., range(n), range(n)] = entries
    return matrix


def lqr_gain(A, B, Q, R):
    """
    Return (K, P) of the continuous-time LQR, of one system or of a stack of them.

    P solves A'P + PA - P B R^-1 B' P + Q = 0, K = R^-1 B' P. P = X2 X1^-1 from the eigenvectors
    [X1; X2] of the Hamiltonian [[A, -B R^-1 B'], [-Q, -A']] whose eigenvalues lie in the open
    left half-plane (about 0.15 ms for the 6-state model, against 1.3 ms for scipy's Schur-based
    ``solve_continuous_are``); when those eigenvectors do not give a P of residual below
    ``CARE_TOLERANCE`` |Q| (a defective Hamiltonian, say), scipy's solver gives it.

    A (..., n, n), B (..., n, m), Q (..., n, n), R (..., m, m): one system, or a stack of them
    along the same leading axes, each solved alone as here.
    """
    n, stack = A.shape[-1], A.shape[:-2]
    G = B @ np.linalg.solve(R, _transposed(B))
    eigenvalues, vectors = np.linalg.eig(
        np.concatenate([np.concatenate([A, -G], -1), np.concatenate([-Q, -_transposed(A)], -1)],
                       -2)
    )
    stable = eigenvalues.real < 0.0
    # the stable eigenvectors, in their order among all (an argsort that keeps ties in order)
    chosen = np.argsort(~stable, axis=-1, kind='stable')[..., None, :n]
    X = np.take_along_axis(vectors, chosen, axis=-1)
    with np.errstate(all='ignore'):
        try:
            P = _transposed(np.linalg.solve(_transposed(X[..., :n, :]),
                                            _transposed(X[..., n:, :]))).real
        except np.linalg.LinAlgError:  # a singular X1 in the stack: scipy's for every one
            P = np.full(stack + (n, n), np.nan)
        P = 0.5 * (P + _transposed(P))
        residual = _transposed(A) @ P + P @ A - P @ G @ P + Q
    worst = np.abs(residual).max(axis=(-2, -1))  # NaN when not finite: then not accepted
    accepted = (np.count_nonzero(stable, axis=-1) == n) & (
        worst <= CARE_TOLERANCE * np.abs(Q).max(axis=(-2, -1))
    )
    if not np.all(accepted):
        from scipy.linalg import solve_continuous_are  # imported on first use: quick start-up

        for index in zip(*np.nonzero(~accepted)) if stack else [()]:
            P[index] = solve_continuous_are(A[index], B[index], Q[index], R[index])
    return np.linalg.solve(R, _transposed(B) @ P), P


def linearised_error_dynamics(params, q, dq):
    """
    Return (A, B) of the error dynamics of the model ``params``.

    The dynamics are linearised along the measured (q, dq): A (6, 6) and B (6, 3), or (B, 6, 6)
    and (B, 6, 3) for a batch (``params``, ``q`` and ``dq`` of (B,) components).
    """
    inverse_inertia = 1.0 / inertia_diagonal(params, q)  # M is diagonal
    coriolis = coriolis_matrix(params, q, dq)
    A = np.zeros(coriolis.shape[:-2] + (6, 6))
    A[..., range(3), range(3, 6)] = 1.0
    A[..., 3:, 3:] = -np.moveaxis(inverse_inertia, 0, -1)[..., None] * coriolis
    B = np.zeros(coriolis.shape[:-2] + (6, 3))
    for i in range(3):
        B[..., 3 + i, i] = inverse_inertia[i]
    return A, B


def _column(value):
    """Return a constant (a float, or (B,) values) broadcasting along the joints of vectors."""
    return value if np.ndim(value) == 0 else np.asarray(value, dtype=float)[:, None]


class AdaptiveOptimalController(Controller):
    """
    LQR feedback re-solved on the estimated model, with gradient estimation of theta.

    See the module docstring. The law is written on stacks: one robot's vectors are (3,) and
    matrices (3, 3); a batch's constants are (B,) arrays and its vectors (B, 3), the transposes of
    the (3, B) signals it takes and returns (``batch.BatchAdaptiveOptimal``).
    """

    name = 'adaptive_optimal'
    schema = controller_schema(name)

    def __init__(self, scenario, params):
        super().__init__(scenario, params)
        self.Q = _diagonal(np.stack([params.q_position] * 3 + [params.q_velocity] * 3, -1))
        self.R = np.multiply.outer(params.r, np.eye(3))
        self.resolve_every = max(1, round(params.riccati_period / self.period))
        theta0 = self.nominal.linear_parameters()
        self.theta_bounds = tuple(np.multiply.outer(ratio, theta0)
                                  for ratio in (params.theta_min_ratio, params.theta_max_ratio))
        self.prior = np.broadcast_to(theta0, self.theta_bounds[0].shape)
        self._leakage_rate = _column(params.sigma)
        self._step_gain = self.period * _column(params.adaptation_gain)
        self.reset()

    def reset(self) -> None:
        self.theta = self.prior.copy()
        self.ticks = 0
        self.gain = self.slope = None

    def estimated_parameters(self) -> LumpedParameters:
        """Return the model with the current estimates theta_hat."""
        return LumpedParameters(*self.theta.T, g=self.nominal.g)

    def torque(self, t, q, dq, q_d, dq_d, ddq_d):
        q, dq, q_d, dq_d, ddq_d = q.T, dq.T, q_d.T, dq_d.T, ddq_d.T
        model = self.estimated_parameters()
        if self.ticks % self.resolve_every == 0:
            self.gain, _ = lqr_gain(
                *linearised_error_dynamics(model, q.T, dq.T), self.Q, self.R
            )
            # L = K_d^-1 K_p
            self.slope = np.linalg.solve(self.gain[..., 3:], self.gain[..., :3])
        self.ticks += 1
        slope = self.slope
        position_error, velocity_error = q - q_d, dq - dq_d
        dq_r = dq_d - _times(slope, position_error)
        ddq_r = ddq_d - _times(slope, velocity_error)
        Y = regressor(model, q.T, dq.T, dq_r.T, ddq_r.T)
        tau = _times(Y, self.theta) - _times(
            self.gain, np.concatenate([position_error, velocity_error], -1)
        )
        s = dq - dq_r
        leakage = self._leakage_rate * (self.theta - self.prior)
        step = self._step_gain * (_times(_transposed(Y), s) + leakage)
        self.theta = np.clip(self.theta - step, *self.theta_bounds)
        return tau.T
