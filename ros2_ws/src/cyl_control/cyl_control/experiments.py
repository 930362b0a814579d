"""
Named runs (controller + scenario + overrides), the paper's run series, ``metrics.json`` output.

The paper's series: Figs. 1-4 use c = 10, k = 1 (sign, then smooth u_rs); Figs. 5-8 u_rs with k in
{0.5, 1, 2} without, then with uncertainty; Figs. 9-10 compare u_rs at c = 15, k = 1 against PID,
FOPID and adaptive optimal.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
from pathlib import Path

from cyl_sim.scenario import build_scenario, load_scenario, merge_config

from .controllers import make_controller
from .engine import actuator_limit, run_offline


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop run: a named controller configuration on a scenario."""

    name: str
    controller: str
    scenario: str = 'paper'
    overrides: dict = field(default_factory=dict)
    figures: tuple = ()  #: paper figure numbers this run appears in

    def build(self, scenario_overrides: dict | None = None):
        """
        Build (scenario, controller) for this run.

        ``scenario_overrides``, a partial nested mapping (a duration, ``cyl run --set``'s keys),
        are merged key by key over the scenario.
        """
        scenario = load_scenario(self.scenario)
        if scenario_overrides:
            scenario = build_scenario(merge_config(scenario.config, scenario_overrides))
        return scenario, make_controller(self.controller, scenario, **self.overrides)

    def describe(self, controller, scenario) -> dict:
        """Return the run's identifying fields of metrics.json."""
        robust = self.controller == 'robust'
        return {
            'name': self.name,
            'controller': self.controller,
            'mode': controller.values['mode'] if robust else None,
            'k': controller.values['k'] if robust else None,
            'c': controller.values['c'] if robust else None,
            'scenario': scenario.name,
            'uncertain': scenario.uncertain,
            'torque_limit': actuator_limit(scenario),
        }


def _gain_series(prefix: str, scenario: str, figures: tuple) -> list:
    return [
        RunSpec(
            f'{prefix}_k{k:g}', 'robust', scenario, {'mode': 'linear', 'c': 10.0, 'k': k}, figures
        )
        for k in (0.5, 1.0, 2.0)
    ]


PAPER_SERIES = (
    [
        RunSpec('robust_sign', 'robust', 'paper', {'mode': 'sign', 'c': 10.0, 'k': 1.0}, (1, 2)),
        RunSpec(
            'robust_linear', 'robust', 'paper', {'mode': 'linear', 'c': 10.0, 'k': 1.0}, (3, 4)
        ),
    ]
    + _gain_series('nominal', 'nominal', (5, 6))
    + _gain_series('uncertain', 'paper', (7, 8))
    + [
        RunSpec('robust', 'robust', 'paper', {'mode': 'linear', 'c': 15.0, 'k': 1.0}, (9, 10)),
        RunSpec('pid', 'pid', 'paper', {}, (9, 10)),
        RunSpec('fopid', 'fopid', 'paper', {}, (9, 10)),
        RunSpec('adaptive_optimal', 'adaptive_optimal', 'paper', {}, (9, 10)),
    ]
)


def run_spec_offline(spec: RunSpec, scenario_overrides: dict | None = None):
    """(record, metrics row) of ``spec`` run by the offline engine."""
    scenario, controller = spec.build(scenario_overrides)
    record = run_offline(scenario, controller)
    return record, spec.describe(controller, scenario) | {'bag': None} | record.metrics()


def write_metrics(
    out_dir: Path, scenario_config: dict, rows: list, fair_rows=(), stability=None
) -> Path:
    """
    Write ``out_dir/metrics.json`` = {"scenario": ..., "runs": [...]}; returns its path.

    ``fair_rows``, if any, go to the key "fair_comparison" (``cyl_control.fair``), ``stability``
    ({run: ``stability.stability_metrics``}), if any, to "stability".
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / 'metrics.json'
    data = {'scenario': scenario_config, 'runs': rows}
    if fair_rows:
        data['fair_comparison'] = list(fair_rows)
    if stability:
        data['stability'] = stability
    path.write_text(json.dumps(data, indent=2) + '\n')
    return path


def format_table(rows: list) -> str:
    """Return a plain-text table of the main metrics, one line per run."""
    header = (
        f'{"run":<24}{"controller":<18}{"mode":<11}{"k":>5}{"c":>6}  '
        f'{"rms_error":>10}{"iae":>9}{"itae":>9}{"final":>9}{"settle_s":>9}{"torque_tv":>12}'
    )
    lines = [header, '-' * len(header)]
    for row in rows:
        settle = '-' if row['settling_time'] is None else f'{row["settling_time"]:.3f}'
        k = '-' if row['k'] is None else f'{row["k"]:g}'
        c = '-' if row['c'] is None else f'{row["c"]:g}'
        lines.append(
            f'{row["name"]:<24}{row["controller"] or "-":<18}{row["mode"] or "-":<11}{k:>5}{c:>6} '
            ' '
            f'{row["rms_error"]:>10.5f}{row["iae"]:>9.4f}{row["itae"]:>9.4f}'
            f'{row["final_error_norm"]:>9.5f}{settle:>9}{row["torque_total_variation"]:>12.4g}'
        )
    return '\n'.join(lines)
