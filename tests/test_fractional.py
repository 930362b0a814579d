"""
The fast Grünwald–Letnikov form against the exact sum, and the FOPID's forms.

The fast form's documented bound (``FastGrunwaldLetnikov.bound``) holds on random signals for whole
and short memories and for a weighted sum of orders; the Caputo form equals Riemann–Liouville on a
zero initial condition and has no kick from an initial error.
"""

from cyl_control.controllers import make_controller
from cyl_control.engine import run_offline
from cyl_control.fractional import (
    FastGrunwaldLetnikov,
    grunwald_letnikov_weights,
    GrunwaldLetnikov,
    polynomial_responses,
)
import numpy as np
import pytest

STEP = 1e-3


def _signal(count, seed):
    """Return a (count, 3) signal: white noise on a slow sine and an offset."""
    rng = np.random.default_rng(seed)
    slow = np.sin(np.arange(count) / 300.0)[:, None] + [0.5, -1.0, 2.0]
    return slow + rng.normal(size=(count, 3))


@pytest.mark.parametrize(
    'orders, gains, memory',
    [
        ((0.35,), (1.0,), None),
        ((-0.5,), (1.0,), 700),
        ((0.9,), (1.0,), 64 + 17),
        ((-0.95,), (1.0,), None),
        ((1.5,), (1.0,), 500),
        ((-0.5, 0.35), (2.0, 30.0), 1500),
        ((-0.5, 0.35), (2.0, -30.0), None),
    ],
)
def test_fast_form_stays_within_its_bound_of_the_exact_sum(orders, gains, memory):
    count = 3000
    x = _signal(count, seed=len(orders) + (memory or 0))
    exact = [GrunwaldLetnikov(a, STEP, 3, memory) for a in orders]
    fast = FastGrunwaldLetnikov(orders, gains, STEP, 3, memory, horizon=count)
    bound = fast.bound(np.abs(x).max())
    # the largest sum of |terms| the exact sums can meet; their own rounding is 1e-13 of it
    reach = sum(
        abs(g) * STEP**-a * np.abs(grunwald_letnikov_weights(a, count)).sum() * np.abs(x).max()
        for a, g in zip(orders, gains)
    )
    worst = 0.0
    for sample in x:
        reference = sum(g * op.update(sample) for g, op in zip(gains, exact))
        worst = max(worst, np.abs(fast.update(sample) - reference).max())
    assert worst <= bound + 1e-13 * reach
    assert bound < 1e-10 * reach  # the documented size: about 1e-12 of the weights' total


def test_fast_form_restarts_on_reset():
    x = _signal(400, seed=3)
    fast = FastGrunwaldLetnikov((-0.5, 0.35), (2.0, 30.0), STEP, 3, 200)
    first = [fast.update(s) for s in x]
    fast.reset()
    assert np.array_equal([fast.update(s) for s in x], first)


def test_fast_form_refuses_what_it_cannot_fit():
    with pytest.raises(ValueError, match='order -1.2'):
        FastGrunwaldLetnikov((-1.2,), (1.0,), STEP, 3, 100)
    with pytest.raises(ValueError, match='exceed its window'):
        FastGrunwaldLetnikov((0.5,), (1.0,), STEP, 3, 16)
    with pytest.raises(ValueError, match='horizon'):
        FastGrunwaldLetnikov((0.5,), (1.0,), STEP, 3)


@pytest.mark.parametrize('memory', [None, 40])
def test_polynomial_responses_are_the_gl_of_one_and_of_t(memory):
    alpha, count = 1.4, 120
    of_one, of_t = polynomial_responses(alpha, STEP, count, memory)
    ones, ramp = GrunwaldLetnikov(alpha, STEP, 1, memory), GrunwaldLetnikov(alpha, STEP, 1, memory)
    for k in range(count):
        assert of_one[k] == pytest.approx(ones.update([1.0])[0], rel=1e-12, abs=1e-12)
        assert of_t[k] == pytest.approx(ramp.update([k * STEP])[0], rel=1e-12, abs=1e-12)


def _torques(scenario, **params):
    return run_offline(scenario, make_controller('fopid', scenario, **params)).tau


def test_fopid_fast_form_is_within_its_bound_of_exact(paper):
    """A whole paper run, whole memory and 2 s memory: the torques agree within the bound."""
    for memory in (0.0, 2.0):
        fast = make_controller('fopid', paper, memory=memory)
        fast_tau = run_offline(paper, fast).tau
        exact = run_offline(paper, make_controller('fopid', paper, memory=memory, gl_form='exact'))
        error = exact.q_d - exact.q
        # the runs diverge by at most what the torque bound lets through; compare the torques of
        # the exact run's own errors fed to the fast operator
        replay = make_controller('fopid', paper, memory=memory)
        replayed = np.array([
            replay.compute(t, q, dq, q_d, dq_d, ddq_d)
            for t, q, dq, q_d, dq_d, ddq_d in zip(
                exact.time, exact.q, exact.dq, exact.q_d, exact.dq_d, exact.ddq_d
            )
        ])
        bound = replay.fractional.bound(np.abs(error).max())
        assert 0.0 < np.abs(replayed - exact.tau).max() <= bound + 1e-12
        assert np.abs(fast_tau - exact.tau).max() < 1e-6


def test_caputo_equals_riemann_liouville_from_a_zero_initial_error(excited):
    for mu in (0.35, 1.3):
        for gl_form in ('fast', 'exact'):
            kwargs = {'mu_order': mu, 'gl_form': gl_form}
            rl = _torques(excited, **kwargs)
            caputo = _torques(excited, derivative_form='caputo', **kwargs)
            assert np.abs(caputo - rl).max() <= 1e-9 * np.abs(rl).max()


def test_caputo_has_no_kick_from_an_initial_error(paper):
    """The paper starts off its reference: RL kicks kd h^-mu e(0) at t = 0, Caputo does not."""
    for gl_form in ('fast', 'exact'):
        rl = make_controller('fopid', paper, gl_form=gl_form)
        caputo = make_controller('fopid', paper, gl_form=gl_form, derivative_form='caputo')
        q, dq = paper.q0, paper.dq0
        q_d, dq_d, ddq_d = paper.trajectory.sample(0.0)
        error = q_d - q
        assert np.any(error != 0.0)
        gains = rl.params
        integral = gains.ki * paper.period**gains.lambda_order * error
        kick = gains.kd * paper.period**-gains.mu_order * error
        assert caputo.compute(0.0, q, dq, q_d, dq_d, ddq_d) == pytest.approx(
            gains.kp * error + integral, abs=1e-12
        )
        assert rl.compute(0.0, q, dq, q_d, dq_d, ddq_d) == pytest.approx(
            gains.kp * error + integral + kick, abs=1e-12
        )
        # a constant error keeps a zero Caputo derivative: the torque is kp e + ki D^-lambda e
        integral_only = GrunwaldLetnikov(-gains.lambda_order, paper.period, 3)
        integral_only.update(error)
        for k in range(1, 50):
            expected = gains.kp * error + gains.ki * integral_only.update(error)
            got = caputo.compute(k * paper.period, q, dq, q_d, dq_d, ddq_d)
            assert got == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_caputo_derivative_of_order_above_one_ignores_a_ramp(paper):
    """For 1 < mu < 2 a ramp e(0) + t de(0) has a zero Caputo derivative."""
    controller = make_controller(
        'fopid', paper, mu_order=1.3, derivative_form='caputo', gl_form='exact'
    )
    gains, h = controller.params, paper.period
    q_d, dq_d, ddq_d = np.array([0.1, 0.4, 0.3]), np.array([0.2, -0.1, 0.05]), np.zeros(3)
    error0, rate0 = np.array([0.02, -0.01, 0.03]), np.array([0.5, 0.2, -0.4])
    integral_only = GrunwaldLetnikov(-gains.lambda_order, h, 3)
    for k in range(60):
        error = error0 + k * h * rate0
        expected = gains.kp * error + gains.ki * integral_only.update(error)
        got = controller.compute(k * h, q_d - error, dq_d - rate0, q_d, dq_d, ddq_d)
        assert got == pytest.approx(expected, rel=1e-9, abs=1e-9)
