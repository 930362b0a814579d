"""Dynamics of Eq. 30-36: Properties 1-2, Eq. 1 consistency, the linear parameterisation."""

from cyl_sim.model import (
    coriolis_matrix,
    Disturbances,
    gravity_vector,
    inertia_matrix,
    LumpedParameters,
    Manipulator,
    ManipulatorParameters,
    regressor,
    rigid_body_torque,
    sign,
)
import numpy as np
import pytest


RNG = np.random.default_rng(7)
PARAMS = ManipulatorParameters(J13=1.3, m2=0.8, m3=1.1)


def random_states(count=50):
    for _ in range(count):
        yield RNG.uniform(-2, 2, 3), RNG.uniform(-3, 3, 3)


def test_inertia_is_symmetric_positive_definite():
    for q, _ in random_states():
        M = inertia_matrix(PARAMS, q)
        assert np.allclose(M, M.T)
        assert (
            np.linalg.eigvalsh(M).min() >= min(PARAMS.J13, PARAMS.m3, PARAMS.radial_mass) - 1e-12
        )


def test_inertia_derivative_minus_twice_coriolis_is_skew_symmetric():
    for q, dq in random_states():
        # dM/dt by central differences along the motion
        h = 1e-6
        M_dot = (inertia_matrix(PARAMS, q + h * dq) - inertia_matrix(PARAMS, q - h * dq)) / (2 * h)
        N = M_dot - 2 * coriolis_matrix(PARAMS, q, dq)
        assert np.allclose(N + N.T, 0.0, atol=1e-6)
        y = RNG.normal(size=3)
        assert y @ N @ y == pytest.approx(0.0, abs=1e-6)


def test_paper_terms():
    M = inertia_matrix(PARAMS, [0.0, 0.5, 0.0])
    assert M[0, 0] == pytest.approx(1.3 + (0.8 + 4 * 1.1) * 0.25)
    assert M[1, 1] == pytest.approx(0.8 + 4 * 1.1) and M[2, 2] == pytest.approx(1.1)
    assert gravity_vector(PARAMS).tolist() == [0.0, 0.0, pytest.approx(-1.1 * 9.81)]
    assert sign(0.0) == 0.0 and sign(-2.0) == -1.0 and sign(3.0) == 1.0


def test_joint_acceleration_solves_equation_1(paper):
    plant = Manipulator(PARAMS, paper.plant.disturbances)
    for q, dq in random_states():
        ddq = RNG.normal(size=3)
        t = RNG.uniform(0, 10)
        tau = plant.inverse_dynamics(t, q, dq, ddq)
        assert np.allclose(plant.joint_acceleration(t, *q, *dq, *tau), ddq, atol=1e-10)


def test_joint_acceleration_accepts_a_batch(paper):
    plant = Manipulator(PARAMS, paper.plant.disturbances)
    q, dq, tau = RNG.normal(size=(3, 5)), RNG.normal(size=(3, 5)), RNG.normal(size=(3, 5))
    batch = np.array(plant.joint_acceleration(0.3, *q, *dq, *tau))
    for i in range(5):
        assert np.allclose(
            batch[:, i], plant.joint_acceleration(0.3, *q[:, i], *dq[:, i], *tau[:, i])
        )


def test_regressor_is_linear_in_lumped_parameters():
    for q, dq in random_states():
        v, a = RNG.normal(size=3), RNG.normal(size=3)
        expected = (
            inertia_matrix(PARAMS, q) @ a
            + coriolis_matrix(PARAMS, q, dq) @ v
            + gravity_vector(PARAMS)
        )
        assert np.allclose(regressor(PARAMS, q, dq, v, a) @ PARAMS.linear_parameters(), expected)


def test_matrix_functions_give_a_batch_s_matrices_from_array_components():
    q, dq, v, a = (RNG.normal(size=(3, 5)) for _ in range(4))
    scales = RNG.uniform(0.5, 2.0, 5)
    lumped = PARAMS.linear_parameters()
    batch = LumpedParameters(*(np.multiply.outer(lumped, scales)), g=PARAMS.g)
    matrices = {
        'inertia': inertia_matrix(batch, q),
        'coriolis': coriolis_matrix(batch, q, dq),
        'regressor': regressor(batch, q, dq, v, a),
    }
    for i in range(5):
        one = LumpedParameters(*(lumped * scales[i]), g=PARAMS.g)
        expected = {
            'inertia': inertia_matrix(one, q[:, i]),
            'coriolis': coriolis_matrix(one, q[:, i], dq[:, i]),
            'regressor': regressor(one, q[:, i], dq[:, i], v[:, i], a[:, i]),
        }
        for name, matrix in matrices.items():
            assert matrix.shape == (5, 3, 3) and expected[name].shape == (3, 3)
            np.testing.assert_array_equal(matrix[i], expected[name], err_msg=name)


def test_rigid_body_torque_is_the_matrix_form_for_floats_and_batches():
    q, dq, v, a = (RNG.normal(size=(3, 5)) for _ in range(4))
    batched = np.array(rigid_body_torque(PARAMS, q, dq, v, a))
    for i in range(5):
        expected = (
            inertia_matrix(PARAMS, q[:, i]) @ a[:, i]
            + coriolis_matrix(PARAMS, q[:, i], dq[:, i]) @ v[:, i]
            + gravity_vector(PARAMS)
        )
        single = rigid_body_torque(PARAMS, *(x[:, i].tolist() for x in (q, dq, v, a)))
        assert all(isinstance(value, float) for value in single)
        np.testing.assert_allclose(single, expected, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(batched[:, i], expected, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize('field', ['J13', 'm2', 'm3', 'g'])
def test_non_positive_parameters_are_refused(field):
    with pytest.raises(ValueError, match=field):
        ManipulatorParameters(**{field: -1.0})


def test_negative_friction_is_refused():
    with pytest.raises(ValueError, match='non-negative'):
        Disturbances(viscous=(-0.1, 0, 0))
