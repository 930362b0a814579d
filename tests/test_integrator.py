"""RK4 order against scipy, the zero-order-hold plant and its input checks."""

from cyl_sim.integrator import Plant, rk4_joint_step, seconds
from cyl_sim.model import Disturbances, Manipulator, ManipulatorParameters
import numpy as np
import pytest
from scipy.integrate import solve_ivp


# smooth case: viscous friction and T_d, no static friction (its sign() is not smooth)
SMOOTH = Manipulator(
    ManipulatorParameters(), Disturbances(viscous=(0.9,) * 3, external=(10.0,) * 3)
)
TAU = (2.0, 1.0, -8.0)
X0 = [0.1, 0.3, 0.2, 0.5, -0.2, 0.1]
T_END = 1.0


def derivative(t, x):
    return list(x[3:]) + list(SMOOTH.joint_acceleration(t, *x, *TAU))


def rk4_solution(steps):
    h, x = T_END / steps, tuple(X0)
    for j in range(steps):
        x = rk4_joint_step(SMOOTH.joint_acceleration, j * h, x, h, TAU)
    return np.array(x)


def textbook_rk4_step(f, t, x, h):
    """Classical RK4 on a state vector: the definition the per-component form writes out."""
    k1 = f(t, x)
    k2 = f(t + h / 2, [a + 0.5 * h * k for a, k in zip(x, k1)])
    k3 = f(t + h / 2, [a + 0.5 * h * k for a, k in zip(x, k2)])
    k4 = f(t + h, [a + h * k for a, k in zip(x, k3)])
    return [a + h / 6.0 * (p + 2.0 * q + 2.0 * r + s) for a, p, q, r, s in zip(x, k1, k2, k3, k4)]


def test_rk4_joint_step_is_textbook_rk4_to_the_bit():
    plant = Manipulator(
        ManipulatorParameters(1.2, 0.9, 1.1),
        Disturbances(viscous=(0.9,) * 3, static=(0.5, 0.4, 0.3), external=(10.0, 2.0, 1.0)),
    )

    def f(t, x):
        return list(x[3:]) + list(plant.joint_acceleration(t, *x, *TAU))

    x = list(X0)
    for j in range(200):
        expected = textbook_rk4_step(f, j * 1e-3, x, 1e-3)
        got = rk4_joint_step(plant.joint_acceleration, j * 1e-3, tuple(x), 1e-3, TAU)
        assert list(got) == expected
        x = expected


def test_rk4_converges_at_fourth_order():
    reference = solve_ivp(derivative, (0, T_END), X0, method='DOP853', rtol=1e-10, atol=1e-12).y[
        :, -1
    ]
    errors = [np.linalg.norm(rk4_solution(n) - reference) for n in (20, 40, 80)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert errors[-1] < 1e-7
    assert np.all(np.abs(orders - 4.0) < 0.3), orders


def test_plant_holds_torque_over_the_period_and_substeps_refine():
    coarse = Plant(SMOOTH, period_ns=50_000_000, q0=X0[:3], dq0=X0[3:], substeps=1)
    fine = Plant(SMOOTH, period_ns=50_000_000, q0=X0[:3], dq0=X0[3:], substeps=4)
    for _ in range(20):
        coarse.step(TAU)
        fine.step(TAU)
    reference = rk4_solution(800)
    assert coarse.time_ns == 1_000_000_000 and seconds(coarse.time_ns) == 1.0
    assert np.linalg.norm(np.r_[fine.q, fine.dq] - reference) < np.linalg.norm(
        np.r_[coarse.q, coarse.dq] - reference
    )
    assert np.allclose(np.r_[fine.q, fine.dq], reference, atol=1e-6)


def test_plant_reset_returns_to_initial_state():
    plant = Plant(SMOOTH, 1_000_000, X0[:3], X0[3:])
    plant.step(TAU)
    plant.reset()
    assert plant.tick == 0 and plant.q.tolist() == X0[:3] and plant.dq.tolist() == X0[3:]


@pytest.mark.parametrize(
    'tau, message', [([1.0, 2.0], 'shape'), ([1.0, float('nan'), 0.0], 'finite')]
)
def test_bad_torque_is_refused(tau, message):
    plant = Plant(SMOOTH, 1_000_000, X0[:3], X0[3:])
    with pytest.raises(ValueError, match=message):
        plant.step(tau)
    assert plant.tick == 0


def test_bad_plant_configuration_is_refused():
    with pytest.raises(ValueError, match='nanoseconds'):
        Plant(SMOOTH, 0, X0[:3], X0[3:])
    with pytest.raises(ValueError, match='substeps'):
        Plant(SMOOTH, 1_000_000, X0[:3], X0[3:], substeps=0)
    with pytest.raises(ValueError, match='q0'):
        Plant(SMOOTH, 1_000_000, [0.0, float('inf'), 0.0], X0[3:])
