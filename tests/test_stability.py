"""Tests of the measured stability: V, dV/dt against a finite difference, reaching and bounds."""

from cyl_control.controllers import make_controller
from cyl_control.engine import run_offline
from cyl_control.experiments import PAPER_SERIES
from cyl_control.stability import (
    applied_over_periods,
    lyapunov_rate,
    series_stability,
    stability_metrics,
    stability_signals,
)
from cyl_sim.scenario import load_scenario
import numpy as np
import pytest


def smooth_run(period: float):
    """Return (scenario, record) of u_rs, 0.5 s, without the static friction's sign(dq)."""
    scenario = load_scenario(
        {'duration': 0.5, 'control_period': period, 'disturbances': {'static': {'enabled': False}}}
    )
    return scenario, run_offline(scenario, make_controller('robust', scenario, mode='linear'))


def trapezoid_defect(period: float):
    """
    Return max |(V_k+1 - V_k) / h - (dV/dt(t_k+) + dV/dt(t_k+1-)) / 2| and max |dV/dt|.

    Over each period the torque is constant, so V is smooth there and the trapezoid rule of its
    derivative at both ends is second-order exact.
    """
    scenario, record = smooth_run(period)
    signals = stability_signals(record, scenario, 15.0)
    later = slice(1, None)
    left = lyapunov_rate(  # at t_k+1, under the torque of the period that ends there
        scenario,
        15.0,
        record.time[later],
        *(getattr(record, name)[later] for name in ('q', 'dq', 'q_d', 'dq_d', 'ddq_d')),
        applied_over_periods(record),
    )
    difference = np.diff(signals['V']) / scenario.period
    return np.max(np.abs(difference - 0.5 * (signals['dV'] + left))), np.max(np.abs(difference))


def test_lyapunov_function_at_the_start_is_its_closed_form():
    scenario, record = smooth_run(1e-3)
    # S(0) = dq_d(0) + 15 (q_d(0) - q0) = [0.5, 0.1, 0.1] + 15 [-0.1, 0.1, 0.1]; M0 = [1.45, 5, 1]
    surface = np.array([-1.0, 1.6, 1.6])
    expected = 0.5 * np.sum(np.array([1.0 + 5.0 * 0.3**2, 5.0, 1.0]) * surface**2)
    assert stability_signals(record, scenario, 15.0)['V'][0] == pytest.approx(expected, rel=1e-12)


def test_lyapunov_rate_agrees_with_the_finite_difference_to_second_order():
    defect, scale = trapezoid_defect(1e-3)
    halved, _ = trapezoid_defect(5e-4)
    assert defect <= 2e-4 * scale
    assert 3.5 <= defect / halved <= 4.5  # O(h^2): half the period, a quarter of the defect


def test_reaching_time_and_ultimate_bounds_of_u_rs():
    scenario = load_scenario({'duration': 2.0})
    record = run_offline(scenario, make_controller('robust', scenario, mode='linear'))
    metrics = stability_metrics(record, scenario, 15.0)
    signals = stability_signals(record, scenario, 15.0)
    reached = round(metrics['reaching_time'] / scenario.period)
    norm = signals['surface_norm']
    assert np.all(norm[reached:] < 0.5) and norm[reached - 1] >= 0.5
    tail = signals['surface_norm'][1500:]
    assert metrics['surface_bound'] == tail.max() and 0.0 < tail.min() < tail.max()  # a band
    assert metrics['lyapunov_final'] < metrics['lyapunov_initial']


def test_series_stability_covers_the_runs_with_a_surface():
    specs = [spec for spec in PAPER_SERIES if spec.name in ('robust', 'pid')]
    records = {spec.name: run_offline(*spec.build({'duration': 0.2})) for spec in specs}
    metrics, signals = series_stability(specs, records, {'duration': 0.2})
    assert set(metrics) == set(signals) == {'robust'} and metrics['robust']['c'] == 15.0
