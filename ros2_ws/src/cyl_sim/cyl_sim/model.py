"""
Dynamics of the cylindrical manipulator with friction and disturbances (Eq. 1, 30-36).

Joints: q1 base rotation [rad], q2 radial extension [m], q3 vertical stroke [m]. Torques/forces in
N m or N. The q3 axis points down: with G = [0, 0, -m3 g] (Eq. 33) and zero torque, Eq. 1 gives
ddq3 = +g, so gravity pulls q3 positive (the paper's Eq. 33 either measures q3 downward or has
its sign flipped; the model keeps Eq. 33 as printed), and holding the link takes tau3 = -m3 g.

Every dynamics term is a named function returning numpy arrays (for analysis, controllers and
tests). ``joint_acceleration`` is the plant's hot path: it evaluates Eq. 1 component-wise, so it
accepts Python floats (one robot) or numpy arrays (a batch of robots, one entry per instance) for
every state component.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math

import numpy as np


NUM_JOINTS = 3


@dataclass(frozen=True)
class ManipulatorParameters:
    """Inertial parameters of Eq. 31-33."""

    J13: float = 1.0  #: base rotation inertia [kg m^2]
    m2: float = 1.0  #: radial link mass [kg]
    m3: float = 1.0  #: vertical link mass [kg]
    g: float = 9.81  #: gravitational acceleration [m/s^2]

    def __post_init__(self):
        for name in ('J13', 'm2', 'm3', 'g'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(
                    f'manipulator parameter {name} must be a positive finite number, got {value!r}'
                )

    @property
    def radial_mass(self) -> float:
        """Return the ``m2 + 4 m3`` term of Eq. 31-32 [kg]."""
        return self.m2 + 4.0 * self.m3

    def scaled(self, factor: float) -> 'ManipulatorParameters':
        """
        Return the same robot with J13, m2 and m3 multiplied by ``factor``.

        Used for the mass parameter variation.
        """
        return replace(self, J13=self.J13 * factor, m2=self.m2 * factor, m3=self.m3 * factor)

    def linear_parameters(self) -> np.ndarray:
        """Parameters theta = [J13, m2 + 4 m3, m3] the dynamics are linear in (``regressor``)."""
        return np.array([self.J13, self.radial_mass, self.m3])


@dataclass(frozen=True)
class LumpedParameters:
    """
    The model in its identifiable form theta = [J13, m2 + 4 m3, m3] (what an estimator finds).

    Every dynamics function below accepts it in place of ``ManipulatorParameters``.
    """

    J13: float  #: [kg m^2]
    radial_mass: float  #: m2 + 4 m3 [kg]
    m3: float  #: [kg]
    g: float  #: [m/s^2]


def _three(values, name: str) -> tuple:
    array = np.asarray(values, dtype=float)
    if array.shape != (NUM_JOINTS,) or not np.all(np.isfinite(array)):
        raise ValueError(f'{name} must be {NUM_JOINTS} finite numbers, got {values!r}')
    return tuple(float(v) for v in array)


@dataclass(frozen=True)
class Disturbances:
    """
    Friction and external disturbance terms of Eq. 1 (Eq. 34-36).

    A zero coefficient switches a term off.
    """

    viscous: tuple = (0.0, 0.0, 0.0)  #: diagonal of F_d [N s/m or N m s/rad] (Eq. 34)
    static: tuple = (
        0.0,
        0.0,
        0.0,
    )  #: F_s magnitudes, applied as F_s * sign(dq) [N or N m] (Eq. 35)
    external: tuple = (
        0.0,
        0.0,
        0.0,
    )  #: T_d amplitudes: T_d(t) = [a1 sin t, a2, a3] [N m or N] (Eq. 36)

    def __post_init__(self):
        for name in ('viscous', 'static', 'external'):
            object.__setattr__(self, name, _three(getattr(self, name), f'disturbance {name}'))
        if min(self.viscous) < 0.0 or min(self.static) < 0.0:
            raise ValueError('friction coefficients must be non-negative')


@dataclass(frozen=True)
class StackedDisturbances:
    """
    The ``Disturbances`` of a batch of robots, for ``Manipulator.joint_acceleration``.

    Each term is three entries, each a float (shared by the batch) or a (B,) array (one value per
    robot). Unchecked: built from ``Disturbances`` that were checked (the batch engine's).
    """

    viscous: tuple  #: [N s/m or N m s/rad] (Eq. 34)
    static: tuple  #: [N or N m] (Eq. 35)
    external: tuple  #: [N m or N] (Eq. 36)


def inertia_diagonal(params: ManipulatorParameters, q) -> np.ndarray:
    """Return the diagonal of M(q) (Eq. 31 is diagonal) [kg m^2, kg, kg]."""
    radial = params.radial_mass
    return np.array([params.J13 + radial * q[1] ** 2, radial, params.m3])


def _matrix(rows) -> np.ndarray:
    """
    Return the 3x3 matrix of ``rows`` (three rows of three entries).

    Float entries give one (3, 3) matrix; (B,) arrays among them a batch's (B, 3, 3) matrices.
    """
    arrays = [value for row in rows for value in row if isinstance(value, np.ndarray)]
    if not arrays:
        return np.array(rows)
    matrix = np.empty(np.broadcast(*arrays).shape + (3, 3))
    for i, row in enumerate(rows):
        for j, value in enumerate(row):
            matrix[..., i, j] = value
    return matrix


def inertia_matrix(params: ManipulatorParameters, q) -> np.ndarray:
    """
    M(q) of Eq. 31 [kg, kg m^2].

    As every matrix function here: the components of ``q`` (and of the other vectors) are floats
    (one robot, a (3, 3) matrix) or (B,) arrays (a batch, (B, 3, 3) matrices).
    """
    radial = params.radial_mass
    return _matrix([
        [params.J13 + radial * q[1] ** 2, 0.0, 0.0],
        [0.0, radial, 0.0],
        [0.0, 0.0, params.m3],
    ])


def coriolis_matrix(params: ManipulatorParameters, q, dq) -> np.ndarray:
    """C(q, dq) of Eq. 32 (C dq are the Coriolis and centripetal forces)."""
    radial_q2 = params.radial_mass * q[1]
    return _matrix([
        [radial_q2 * dq[1], radial_q2 * dq[0], 0.0],
        [-radial_q2 * dq[0], 0.0, 0.0],
        [0.0, 0.0, 0.0],
    ])


def gravity_vector(params: ManipulatorParameters, q=None) -> np.ndarray:
    """G(q) of Eq. 33 [N]: gravity acts on the vertical joint only."""
    return np.array([0.0, 0.0, -params.m3 * params.g])


def rigid_body_torque(params: ManipulatorParameters, q, dq, velocity, acceleration) -> tuple:
    """
    Return M(q) acceleration + C(q, dq) velocity + G(q) of Eq. 31-33 [N m, N, N].

    Eq. 31-33 are written out per component (M is diagonal, C has three non-zero entries).

    Each argument is three components: floats (one robot) or equal-shape arrays (a batch; a (3, B)
    array is three (B,) rows). Returns the three components of the torque.
    """
    radial = params.radial_mass
    radial_q2 = radial * q[1]
    return (
        (params.J13 + radial * q[1] * q[1]) * acceleration[0]
        + radial_q2 * (dq[1] * velocity[0] + dq[0] * velocity[1]),
        radial * acceleration[1] - radial_q2 * dq[0] * velocity[0],
        params.m3 * (acceleration[2] - params.g),
    )


def float_sign(x: float) -> float:
    """Return the sign of a float: 1.0, -1.0, or 0.0 at 0 (and for NaN)."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def sign(x):
    """Return the sign of x, 0 at 0, for a float or a numpy array."""
    if isinstance(x, np.ndarray):
        return np.sign(x)
    return float_sign(x)


def viscous_friction(disturbances: Disturbances, dq) -> np.ndarray:
    """F_d dq (Eq. 34)."""
    return np.asarray(disturbances.viscous) * np.asarray(dq, dtype=float)


def static_friction(disturbances: Disturbances, dq) -> np.ndarray:
    """F_s sign(dq) with sign(0) = 0 (Eq. 35)."""
    return np.asarray(disturbances.static) * np.sign(np.asarray(dq, dtype=float))


def external_disturbance(disturbances: Disturbances, t: float) -> np.ndarray:
    """T_d(t) = [a1 sin t, a2, a3] (Eq. 36), t in s."""
    a1, a2, a3 = disturbances.external
    return np.array([a1 * math.sin(t), a2, a3])


def regressor(params: ManipulatorParameters, q, dq, velocity, acceleration) -> np.ndarray:
    """
    Y with M(q) a + C(q, dq) v + G(q) = Y theta for theta = [J13, m2 + 4 m3, m3].

    (3, 3), or (B, 3, 3) for (B,) components (``inertia_matrix``).
    """
    q2 = q[1]
    return _matrix([
        [
            acceleration[0],
            q2**2 * acceleration[0] + q2 * (dq[1] * velocity[0] + dq[0] * velocity[1]),
            0.0,
        ],
        [0.0, acceleration[1] - q2 * dq[0] * velocity[0], 0.0],
        [0.0, 0.0, acceleration[2] - params.g],
    ])


@dataclass(frozen=True)
class Manipulator:
    """
    The true plant: inertial parameters plus disturbances.

    It evaluates Eq. 1 for the joint accelerations. A batch's plant takes ``LumpedParameters`` and
    ``StackedDisturbances`` of (B,) arrays.
    """

    params: ManipulatorParameters = field(default_factory=ManipulatorParameters)
    disturbances: Disturbances = field(default_factory=Disturbances)

    def __post_init__(self):
        p, d = (
            self.params,
            self.disturbances,
        )  # the constants of joint_acceleration, looked up once
        object.__setattr__(
            self,
            '_constants',
            (p.J13, p.radial_mass, p.m3, p.m3 * p.g, *d.viscous, *d.static, *d.external),
        )

    def joint_acceleration(self, t, q1, q2, q3, dq1, dq2, dq3, tau1, tau2, tau3):
        """
        Return the acceleration ddq of Eq. 1 solved for it; M is diagonal, so component-wise.

        Arguments are floats (one robot) or equal-shape arrays (a batch); t in s is shared. Returns
        (ddq1, ddq2, ddq3).
        """
        J13, radial, m3, weight, fv1, fv2, fv3, fs1, fs2, fs3, a1, a2, a3 = self._constants
        sign = np.sign if isinstance(dq1, np.ndarray) else float_sign
        # Eq. 1: M ddq = tau - C dq - G - F_d dq - F_s sign(dq) - T_d
        coriolis1 = radial * q2 * (dq2 * dq1 + dq1 * dq2)  # row 1 of C(q, dq) dq, Eq. 32
        coriolis2 = -radial * q2 * dq1 * dq1  # row 2 of C(q, dq) dq
        ddq1 = (tau1 - coriolis1 - fv1 * dq1 - fs1 * sign(dq1) - a1 * math.sin(t)) / (
            J13 + radial * q2 * q2
        )
        ddq2 = (tau2 - coriolis2 - fv2 * dq2 - fs2 * sign(dq2) - a2) / radial
        ddq3 = (
            tau3 + weight - fv3 * dq3 - fs3 * sign(dq3) - a3
        ) / m3  # G3 = -m3 g (weight m3 g), Eq. 33
        return ddq1, ddq2, ddq3

    def inverse_dynamics(self, t: float, q, dq, ddq) -> np.ndarray:
        """
        Return the torque tau of Eq. 1 for a given motion.

        It is used to check ``joint_acceleration``.
        """
        return (
            inertia_matrix(self.params, q) @ ddq
            + coriolis_matrix(self.params, q, dq) @ dq
            + gravity_vector(self.params, q)
            + viscous_friction(self.disturbances, dq)
            + static_friction(self.disturbances, dq)
            + external_disturbance(self.disturbances, t)
        )
