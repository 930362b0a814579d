"""
The fair comparison (not in the paper): the robust law against computed torque on the same model.

The paper compares its robust law, model feed-forward plus an effective PD of about k ||u_eq||
(de + c e) (||u_eq|| about 27 in the paper's scenario), with a PID of kp = 20: the PID's error is
mostly T_d / kp. Here the robust run of Figs. 9-10 (``robust``: u_rs, c = 15, k = 1) meets
``computed_torque`` (``controllers/computed_torque.py``): the same feed-forward M0 ddq_d + C0 dq_d
+ G0 with a fixed PD on M0, at

- matched gains (``computed_torque``): kd = k mean ||u_eq||, kp = c kd, the robust law's mean
  effective PD, so the difference is what the state-dependent robust term adds;
- a matched peak-torque budget (``computed_torque_budget``): both PD gains scaled by one factor,
  the largest found for which computed torque's peak torque stays within the robust run's on every
  joint (``budget_gain``), so the two spend the same actuator peak.
"""

from __future__ import annotations

from dataclasses import replace

from .controllers import make_controller
from .experiments import run_spec_offline, RunSpec


ROBUST_RUN = 'robust'  #: the paper's run the comparison is made against (Figs. 9-10)
MATCHED = RunSpec('computed_torque', 'computed_torque', 'paper', {'c': 15.0, 'k': 1.0})
BUDGET_RUN = 'computed_torque_budget'
BUDGET_TOLERANCE = 1e-3  #: the budget run's largest peak / budget lies in [1 - this, 1]
BUDGET_ITERATIONS = 8


def budget_gain(peak_budget, scenario_overrides: dict | None = None) -> tuple[float, list]:
    """
    Return (factor, peaks): computed torque's gain factor k for ``peak_budget`` [N m, N, N].

    Secant steps on the offline engine: k <- k min_i(budget_i / peak_i(k)) from k = 1, shortened
    by half the tolerance so that it approaches from below, until the tightest joint's peak is in
    [1 - BUDGET_TOLERANCE, 1] of its budget. The peak is nearly proportional to k (it comes from
    the initial error), so two or three steps do. Returns the largest factor within the budget
    found and its peaks; k = 0 (feed-forward alone) when none is.
    """
    factor, best = 1.0, (0.0, None)
    for _ in range(BUDGET_ITERATIONS):
        spec = replace(MATCHED, overrides=MATCHED.overrides | {'k': factor})
        peaks = run_spec_offline(spec, scenario_overrides)[1]['peak_torque']
        ratio = min(budget / peak for budget, peak in zip(peak_budget, peaks))
        if ratio >= 1.0 and factor > best[0]:
            best = (factor, peaks)
        if 1.0 <= ratio <= 1.0 / (1.0 - BUDGET_TOLERANCE):
            break
        factor *= ratio * (1.0 - BUDGET_TOLERANCE / 2)
    return best


def fair_specs(robust_row: dict, scenario_overrides: dict | None = None) -> list:
    """Return the two computed-torque runs for the robust run's metrics row ``robust_row``."""
    factor, _ = budget_gain(robust_row['peak_torque'], scenario_overrides)
    budget = RunSpec(BUDGET_RUN, 'computed_torque', 'paper', MATCHED.overrides | {'k': factor})
    return [MATCHED, budget]


def gains(spec: RunSpec, scenario) -> dict:
    """Return the kp [1/s^2] and kd [1/s] a computed-torque run uses (its defaults included)."""
    values = make_controller(spec.controller, scenario, **spec.overrides).values
    return {'kp': values['kp'], 'kd': values['kd'], 'gain_factor': values['k']}
