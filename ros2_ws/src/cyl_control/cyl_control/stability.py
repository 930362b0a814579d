"""
The stability claim of Eq. 26 measured along a run: Lyapunov function, its rate, reaching, bounds.

For a sliding surface S = de + c e (Eq. 16; computed torque's PD is the surface of c = kp / kd)

    V = S^T M0(q) S / 2

with M0 the nominal inertia (Eq. 31; the controller's model, so V is computable from the record;
the paper's V uses the unknown M, which for the uniformly scaled plant is V times the mass ratio),
and along the run

    dV/dt = S^T M0 dS/dt + S^T (dM0/dt) S / 2,   dS/dt = (ddq_d - ddq) + c (dq_d - dq),
    dM0/dt = diag(2 P0 q2 dq2, 0, 0)   (P0 = m2 + 4 m3),

with ddq the true plant's acceleration (Eq. 1) under the torque applied over [t_k, t_k+1): the
right derivative at t_k (the torque is held per period, so dV/dt jumps at the ticks). The reaching
time is the first t_k after which ||S|| stays below ``REACHING_THRESHOLD``; the ultimate bounds
are the largest ||S|| and ||e|| over the last ``ULTIMATE_WINDOW`` of the run (u_rs, Eq. 37, is
bounded, not asymptotic: S does not go to zero under uncertainty). ||S|| and ||e|| mix units as
the paper's norms: rad/s and m/s, rad and m.
"""

from __future__ import annotations

from cyl_sim.model import inertia_diagonal
import numpy as np

from .metrics import settling_time


REACHING_THRESHOLD = 0.5  #: ||S|| bound of the reaching time [rad/s, m/s mixed]
ULTIMATE_WINDOW = 0.25  #: the fraction of the run, at its end, over which bounds are taken


def surface(record, c: float) -> np.ndarray:
    """Return S = de + c e (Eq. 16) at every tick, (N+1, 3)."""
    return (record.dq_d - record.dq) + c * (record.q_d - record.q)


def lyapunov(nominal, q, s) -> np.ndarray:
    """Return V = S^T M0(q) S / 2 per tick for (N, 3) positions q and surfaces s [J-like units]."""
    inertia = np.stack([inertia_diagonal(nominal, row) for row in q])
    return 0.5 * np.sum(inertia * s * s, axis=1)


def lyapunov_rate(scenario, c: float, time, q, dq, q_d, dq_d, ddq_d, torque) -> np.ndarray:
    """
    Return dV/dt per tick for states (q, dq) at ``time`` under the held ``torque`` (N, 3).

    ``scenario`` gives the nominal model (V's M0) and the true plant (ddq of Eq. 1).
    """
    plant, nominal = scenario.plant, scenario.nominal
    ddq = np.array(
        [plant.joint_acceleration(t, *x, *v, *u) for t, x, v, u in zip(time, q, dq, torque)]
    )
    s = (dq_d - dq) + c * (q_d - q)
    ds = (ddq_d - ddq) + c * (dq_d - dq)
    inertia = np.stack([inertia_diagonal(nominal, row) for row in q])
    inertia_rate = 2.0 * nominal.radial_mass * q[:, 1] * dq[:, 1]
    return np.sum(inertia * s * ds, axis=1) + 0.5 * inertia_rate * s[:, 0] ** 2


def applied_over_periods(record) -> np.ndarray:
    """Return the torque applied over [t_k, t_k+1) for k = 0..N-1, (N, 3)."""
    return record.tau[:-1] if record.tau_applied is None else record.tau_applied[1:]


def stability_signals(record, scenario, c: float) -> dict:
    """
    Return the run's ``time`` (N+1,), ``V`` (N+1,), ``dV`` (N,: at t_0..t_N-1), ``surface_norm``.

    ``record`` is a RunRecord of ``scenario``; ``c`` the surface slope.
    """
    s = surface(record, c)
    periods = slice(0, len(record.time) - 1)
    rate = lyapunov_rate(
        scenario,
        c,
        record.time[periods],
        *(getattr(record, name)[periods] for name in ('q', 'dq', 'q_d', 'dq_d', 'ddq_d')),
        applied_over_periods(record),
    )
    return {
        'time': record.time,
        'V': lyapunov(scenario.nominal, record.q, s),
        'dV': rate,
        'surface_norm': np.linalg.norm(s, axis=1),
    }


def stability_metrics(record, scenario, c: float, signals: dict | None = None) -> dict:
    """
    Return the measured stability of a run (module docstring); ``signals``: its stability_signals.

    Keys: ``c``, ``lyapunov_initial``, ``lyapunov_final``, ``lyapunov_rising_fraction`` (the
    fraction of periods with dV/dt > 0), ``reaching_time`` (None: never), ``surface_bound`` and
    ``error_bound`` (over the last ``ULTIMATE_WINDOW`` of the run).
    """
    signals = stability_signals(record, scenario, c) if signals is None else signals
    tail = slice(int(round((1.0 - ULTIMATE_WINDOW) * (len(record.time) - 1))), None)
    return {
        'c': float(c),
        'lyapunov_initial': float(signals['V'][0]),
        'lyapunov_final': float(signals['V'][-1]),
        'lyapunov_rising_fraction': float(np.mean(signals['dV'] > 0.0)),
        'reaching_time': settling_time(
            record.time, signals['surface_norm'], REACHING_THRESHOLD
        ),
        'surface_bound': float(np.max(signals['surface_norm'][tail])),
        'error_bound': float(np.max(np.linalg.norm(record.error[tail], axis=1))),
    }


def surface_slope(controller) -> float | None:
    """Return the surface slope c of a robust (its c) or computed-torque (kp / kd) controller."""
    values = controller.values
    if controller.name == 'robust':
        return values['c']
    if controller.name == 'computed_torque' and values['kd'] > 0.0:
        return values['kp'] / values['kd']
    return None


def series_stability(specs, records: dict, scenario_overrides: dict | None = None):
    """
    Return ({run: stability_metrics}, {run: stability_signals}) of the runs with a surface.

    ``specs`` are experiments.RunSpec, ``records`` their RunRecords by name; runs whose
    controller has no surface slope (``surface_slope``) are left out.
    """
    metrics, signals = {}, {}
    for spec in specs:
        scenario, controller = spec.build(scenario_overrides)
        c = surface_slope(controller)
        if c is None or spec.name not in records:
            continue
        signals[spec.name] = stability_signals(records[spec.name], scenario, c)
        metrics[spec.name] = stability_metrics(
            records[spec.name], scenario, c, signals[spec.name]
        )
    return metrics, signals
