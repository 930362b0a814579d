"""
Tests of the four controllers.

Laws, stability, fractional operator, Riccati, estimation, input checks.
"""

import math

from cyl_control.controllers import CONTROLLERS, make_controller
from cyl_control.controllers.adaptive_optimal import linearised_error_dynamics, lqr_gain
from cyl_control.controllers.robust import robust_bounds, sliding_surface
from cyl_control.engine import run_offline
from cyl_control.fractional import GrunwaldLetnikov
from cyl_sim.model import LumpedParameters
from cyl_sim.scenario import load_scenario
import numpy as np
import pytest
from scipy.special import gamma


STATE = {
    't': 0.0,
    'q': [0.1, 0.3, 0.2],
    'dq': [0.0, 0.0, 0.0],
    'q_d': [0.0, 0.4, 0.3],
    'dq_d': [0.5, 0.1, 0.1],
    'ddq_d': [0.0, 0.0, 0.0],
}


def test_pid_law(paper):
    pid = make_controller('pid', paper)
    tau = pid.compute(**STATE)
    error = np.subtract(STATE['q_d'], STATE['q'])
    expected = 20 * error + 2 * error * paper.period + 30 * np.subtract(STATE['dq_d'], STATE['dq'])
    assert np.allclose(tau, expected)


def test_computed_torque_law_is_its_closed_form(paper):
    controller = make_controller('computed_torque', paper, kp=400.0, kd=40.0, ki=10.0)
    q, dq = np.array(STATE['q']), np.array([0.2, -0.1, 0.3])
    q_d, dq_d, ddq_d = (np.array(STATE[name]) for name in ('q_d', 'dq_d', 'ddq_d'))
    e, de = q_d - q, dq_d - dq
    a = ddq_d + 40.0 * de + 400.0 * e + 10.0 * e * paper.period
    radial = 5.0  # m2 + 4 m3 of the nominal model
    expected = [
        (1.0 + radial * q[1] ** 2) * a[0] + radial * q[1] * (dq[1] * dq_d[0] + dq[0] * dq_d[1]),
        radial * a[1] - radial * q[1] * dq[0] * dq_d[0],
        a[2] - 9.81,
    ]
    np.testing.assert_allclose(controller.compute(0.0, q, dq, q_d, dq_d, ddq_d), expected)


def test_computed_torque_defaults_to_the_robust_effective_pd(paper):
    controller = make_controller('computed_torque', paper)
    bounds = robust_bounds(paper, 15.0)
    times = np.arange(paper.num_ticks + 1) * paper.period
    samples = [paper.trajectory.sample(t) for t in times]
    mean_bound = np.mean(
        [
            bounds['rho'] * np.linalg.norm(ddq_d)
            + (bounds['alpha'] + bounds['beta']) * np.linalg.norm(dq_d)
            + bounds['phi']
            for _, dq_d, ddq_d in samples
        ]
    )
    assert controller.values['kd'] == pytest.approx(mean_bound, rel=1e-12)
    assert controller.values['kp'] == pytest.approx(15.0 * mean_bound, rel=1e-12)
    doubled = make_controller('computed_torque', paper, k=2.0, c=10.0)
    assert doubled.values['kd'] == pytest.approx(2.0 * mean_bound, rel=1e-12)
    assert doubled.values['kp'] == pytest.approx(20.0 * mean_bound, rel=1e-12)


def test_robust_law_by_mode(paper):
    error = np.subtract(STATE['q_d'], STATE['q'])
    error_rate = np.subtract(STATE['dq_d'], STATE['dq'])
    surface = sliding_surface(error, error_rate, 15.0)
    bounds = robust_bounds(paper, 15.0)
    u_eq = (
        bounds['alpha'] * np.linalg.norm(STATE['dq_d'])
        + bounds['d'] * np.linalg.norm(error_rate)
        + bounds['phi']
    )
    q2 = STATE['q'][1]
    inertia = np.array([1.0 + 5.0 * q2**2, 5.0, 1.0])
    coriolis_ff = np.array([5.0 * q2 * 0.0 * 0.5, -5.0 * q2 * 0.0 * 0.5, 0.0])  # dq = 0
    gravity = np.array([0.0, 0.0, -9.81])
    for mode, switch in [
        ('sign', np.sign(surface)),
        ('linear', surface),
        ('saturation', np.clip(surface / 0.05, -1, 1)),
    ]:
        tau = make_controller('robust', paper, mode=mode).compute(**STATE)
        assert np.allclose(tau, inertia * u_eq * switch + coriolis_ff + gravity), mode


def test_robust_defaults_follow_the_design_uncertainty(paper):
    bounds = robust_bounds(paper, 15.0)
    mu1 = 0.8 * 1.0
    assert bounds['rho'] == pytest.approx(0.2 * max(1.0 + 5.0 * 0.36, 5.0) / mu1)
    assert bounds['beta'] == pytest.approx(0.9 / mu1)
    assert bounds['phi'] == pytest.approx((0.2 * 9.81 + math.sqrt(3) * 0.9 + math.sqrt(300)) / mu1)
    assert bounds['d'] > 15.0
    overridden = make_controller('robust', paper, phi=3.0, c=10.0)
    assert overridden.params.phi == 3.0
    assert overridden.params.d == pytest.approx(robust_bounds(paper, 10.0)['d'])


def test_lyapunov_function_decreases_in_sign_mode(nominal):
    """
    Check that V = 1/2 S'S decreases every tick of the reaching phase.

    After the reaching phase, V stays in the discretisation band.
    """
    controller = make_controller('robust', nominal, mode='sign', c=15.0)
    record = run_offline(nominal, controller)
    error_rate = record.dq_d - record.dq
    V = 0.5 * np.sum(sliding_surface(record.error, error_rate, 15.0) ** 2, axis=1)
    largest_step = np.max(
        np.abs(np.diff(record.dq, axis=0))
    )  # per-tick velocity change: the chattering scale
    band = 0.5 * 3 * (2 * largest_step) ** 2
    reached = int(np.argmax(V < band))
    assert 0 < reached * nominal.period < 1.0
    assert np.all(np.diff(V[:reached]) < 0)
    assert np.all(V[reached:] < band)


def test_grunwald_letnikov_matches_power_law_to_first_order():
    """D^alpha t^p = Gamma(p+1) / Gamma(p+1-alpha) t^(p-alpha) at t = 1, error O(h)."""
    for alpha, p in [(0.35, 2.0), (-0.5, 1.0), (0.5, 1.5)]:
        exact = gamma(p + 1) / gamma(p + 1 - alpha)
        errors = []
        for steps in (200, 400, 800):
            h = 1.0 / steps
            operator = GrunwaldLetnikov(alpha, h, 1, capacity=16)
            for k in range(steps + 1):
                value = operator.update([(k * h) ** p])[0]
            errors.append(abs(value - exact))
        ratios = np.array(errors[:-1]) / np.array(errors[1:])
        assert np.all(np.abs(ratios - 2.0) < 0.25), (alpha, p, ratios)
        assert errors[-1] < 5e-3


def test_grunwald_letnikov_short_memory_uses_the_last_samples():
    full = GrunwaldLetnikov(0.5, 0.01, 1)
    short = GrunwaldLetnikov(0.5, 0.01, 1, memory=3)
    samples = [1.0, 2.0, 4.0, 8.0, 16.0]
    for x in samples:
        full.update([x])
        value = short.update([x])[0]
    w = full._weights[:3]
    assert value == pytest.approx(0.01**-0.5 * (w[0] * 16 + w[1] * 8 + w[2] * 4))


def test_riccati_residual_is_zero(paper):
    controller = make_controller('adaptive_optimal', paper)
    A, B = linearised_error_dynamics(
        paper.nominal, np.array([0.1, 0.4, 0.2]), np.array([0.5, -0.3, 0.2])
    )
    K, P = lqr_gain(A, B, controller.Q, controller.R)
    residual = A.T @ P + P @ A - P @ B @ np.linalg.solve(controller.R, B.T) @ P + controller.Q
    assert np.max(np.abs(residual)) < 1e-8 * np.max(np.abs(P))
    assert np.all(np.linalg.eigvals(A - B @ K).real < 0)


def test_riccati_solution_is_scipy_s_and_falls_back_to_it(paper, monkeypatch):
    from cyl_control.controllers import adaptive_optimal
    from scipy.linalg import solve_continuous_are

    controller = make_controller('adaptive_optimal', paper)
    Q, R = controller.Q, controller.R
    rng = np.random.default_rng(11)
    states = [(np.zeros(3), np.zeros(3))]  # at rest: three decoupled double integrators
    states += [(rng.uniform([-1, 0.1, 0], [1, 0.6, 0.5]), rng.normal(size=3)) for _ in range(20)]
    for scale in (0.2, 1.0, 5.0):  # estimates from the projection floor to its ceiling
        model = LumpedParameters(*(scale * paper.nominal.linear_parameters()), g=9.81)
        for q, dq in states:
            A, B = linearised_error_dynamics(model, q, dq)
            K, P = lqr_gain(A, B, Q, R)
            reference = solve_continuous_are(A, B, Q, R)
            scale_p = np.abs(reference).max()
            np.testing.assert_allclose(P, reference, rtol=1e-9, atol=1e-9 * scale_p)
    monkeypatch.setattr(adaptive_optimal, 'CARE_TOLERANCE', -1.0)  # no eigenvector P accepted
    K, P = lqr_gain(A, B, Q, R)
    np.testing.assert_array_equal(P, solve_continuous_are(A, B, Q, R))


def test_riccati_of_a_stack_is_each_system_s(paper, monkeypatch):
    from scipy.linalg import solve_continuous_are

    rng = np.random.default_rng(5)
    scales = rng.uniform(0.2, 5.0, 6)
    model = LumpedParameters(*np.multiply.outer(paper.nominal.linear_parameters(), scales),
                             g=9.81)
    q, dq = rng.uniform([-1, 0.1, 0], [1, 0.6, 0.5], (6, 3)).T, rng.normal(size=(3, 6))
    A, B = linearised_error_dynamics(model, q, dq)
    weights = rng.uniform(0.5, 2.0, 6)  # each system its own Q and R
    Q = np.array([np.diag([1e4 * w] * 3 + [w] * 3) for w in weights])
    R = np.array([0.1 * w * np.eye(3) for w in weights])
    assert A.shape == (6, 6, 6) and B.shape == (6, 6, 3)
    K, P = lqr_gain(A, B, Q, R)
    for i in range(6):
        one = LumpedParameters(*(paper.nominal.linear_parameters() * scales[i]), g=9.81)
        A_i, B_i = linearised_error_dynamics(one, q[:, i], dq[:, i])
        np.testing.assert_array_equal(A[i], A_i)
        np.testing.assert_array_equal(B[i], B_i)
        K_i, P_i = lqr_gain(A_i, B_i, Q[i], R[i])
        np.testing.assert_allclose(P[i], P_i, rtol=1e-12, atol=1e-12 * np.abs(P_i).max())
        np.testing.assert_allclose(K[i], K_i, rtol=1e-12, atol=1e-12 * np.abs(K_i).max())
    # system 2's eigenvalues all made stable: not n of them, so its eigenvector P is refused;
    # scipy's P for it, the others' unchanged
    eig = np.linalg.eig

    def corrupted(matrices):
        values, vectors = eig(matrices)
        values[2] = -np.abs(values[2].real)
        return values, vectors

    monkeypatch.setattr(np.linalg, 'eig', corrupted)
    K_mixed, P_mixed = lqr_gain(A, B, Q, R)
    for i in range(6):
        if i == 2:
            reference = solve_continuous_are(A[i], B[i], Q[i], R[i])
            assert not np.array_equal(P[i], reference)  # else the fallback would not show
            np.testing.assert_array_equal(P_mixed[i], reference)
        else:
            np.testing.assert_array_equal(P_mixed[i], P[i])


def test_parameter_estimates_move_toward_the_true_values(excited):
    true = excited.plant.params.linear_parameters()
    initial_gap = np.linalg.norm(excited.nominal.linear_parameters() - true)
    for gain, shrink in [(2.0, 0.5), (10.0, 0.05)]:  # the pure gradient law: no leakage
        controller = make_controller('adaptive_optimal', excited, adaptation_gain=gain, sigma=0.0)
        run_offline(excited, controller)
        assert np.linalg.norm(controller.theta - true) < shrink * initial_gap, gain


def test_sigma_modification_leaks_the_estimates_toward_the_nominal(paper):
    controller = make_controller('adaptive_optimal', paper, sigma=3.0, adaptation_gain=2.0)
    prior = paper.nominal.linear_parameters()
    controller.theta = 1.5 * prior
    q_d, dq_d, ddq_d = paper.trajectory.sample(0.0)
    controller.compute(0.0, q_d, dq_d, q_d, dq_d, ddq_d)  # on the reference: s = 0, Y' s = 0
    expected = 1.5 * prior - paper.period * 2.0 * 3.0 * (0.5 * prior)
    np.testing.assert_allclose(controller.theta, expected, rtol=1e-12)


def test_sigma_modification_keeps_the_estimates_off_the_projection_floor():
    scenario = load_scenario({'duration': 2.0})
    estimates = {}
    for sigma in (0.0, 1.0):
        controller = make_controller('adaptive_optimal', scenario, sigma=sigma)
        run_offline(scenario, controller)
        estimates[sigma] = controller.theta / scenario.nominal.linear_parameters()
    assert estimates[0.0][0] < 0.7  # J13: drifting toward the floor of 0.2 x nominal
    assert estimates[1.0][0] > 0.8 and abs(estimates[1.0][1] - 1.0) < 0.05  # near theta0


def test_paper_ranking(paper):
    rms = {}
    for name, overrides in [('sign', {'mode': 'sign'}), ('linear', {'mode': 'linear'})]:
        rms[name] = run_offline(paper, make_controller('robust', paper, **overrides)).metrics()[
            'rms_error'
        ]
    for name in ('pid', 'fopid'):
        rms[name] = run_offline(paper, make_controller(name, paper)).metrics()['rms_error']
    assert rms['sign'] < rms['linear'] < rms['pid']
    assert rms['linear'] < rms['fopid']


@pytest.mark.parametrize('name', list(CONTROLLERS))
def test_bad_inputs_are_named(paper, name):
    controller = make_controller(name, paper)
    with pytest.raises(ValueError, match='3 entries'):
        controller.compute(0.0, [0.0, 0.0], [0.0] * 3, [0.0] * 3, [0.0] * 3, [0.0] * 3)
    with pytest.raises(ValueError, match='not finite: dq'):
        controller.compute(
            0.0, [0.0] * 3, [0.0, float('nan'), 0.0], [0.0] * 3, [0.0] * 3, [0.0] * 3
        )


@pytest.mark.parametrize(
    'name, parameter',
    [('pid', 'kp'), ('fopid', 'kd'), ('robust', 'k'), ('adaptive_optimal', 'adaptation_gain')],
)
def test_negative_gains_are_refused(paper, name, parameter):
    with pytest.raises(ValueError, match=f'parameter {parameter} must be >= 0'):
        make_controller(name, paper, **{parameter: -1.0})


def test_unknown_parameter_and_mode_are_refused(paper):
    with pytest.raises(ValueError, match='unknown pid parameter kq'):
        make_controller('pid', paper, kq=1.0)
    with pytest.raises(ValueError, match='must be one of sign, linear, saturation'):
        make_controller('robust', paper, mode='tanh')
    with pytest.raises(ValueError, match="unknown controller 'lqr'"):
        make_controller('lqr', paper)


@pytest.mark.parametrize('alpha', [0.35, 0.8, -0.5, -1.2])
def test_grunwald_letnikov_agrees_with_differint(alpha):
    """
    Check that differint's GL at the end of the domain equals the streaming operator's value.

    differint is an independent check of the streaming operator.
    """
    from differint.differint import GL

    def signal(t):
        return np.sin(3 * t) + t**2 + 0.5

    for end in (0.25, 1.0):
        grid = np.linspace(0.0, end, 400)
        operator = GrunwaldLetnikov(alpha, grid[1] - grid[0], 1)
        ours = [operator.update([signal(t)])[0] for t in grid][-1]
        assert ours == pytest.approx(GL(alpha, signal, 0.0, end, 400)[-1], rel=1e-12)
