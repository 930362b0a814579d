"""
Recorded runs: ROS graph runs with the recorder, one bag per run, analysed back from its bag.

``paper(out_dir)`` is the main job: the paper's whole series (experiments.PAPER_SERIES) through the
graph, ``out_dir/bags/<run>/`` per run, then ``metrics.json`` (``bag`` relative to ``out_dir``),
the ten figures and ``report.md``, all computed from the bags (or, offline, from the engine's
records).
"""

from __future__ import annotations

import json
from pathlib import Path
import sys
import time

from cyl_msgs_util.recorder_node import RecorderNode
from rclpy.parameter import Parameter

from .analysis import record_from_bag
from .experiments import PAPER_SERIES, run_spec_offline, write_metrics
from .graph import Graph
from .report import paper_figures, write_report


def recorder_factory(bag: Path, compression: str = 'zstd', custom_data: dict | None = None):
    """
    Return an ``extra_nodes`` entry for ``Graph``: a recorder of the graph's run writing ``bag``.

    The recorder writes ``custom_data`` into the bag's metadata.
    """
    pairs = [f'{key}={value}' for key, value in (custom_data or {}).items()] or ['']

    def make(context, run_id: str):
        return RecorderNode(
            context=context,
            parameter_overrides=[
                Parameter('run_id', value=run_id),
                Parameter('output', value=str(bag)),
                Parameter('compression', value=compression),
                Parameter('custom_data', value=pairs),
            ],
        )

    return make


def run_spec_recorded(spec, bag: Path, scenario_overrides: dict | None = None, progress=None):
    """
    Run ``spec`` through the graph with the recorder and analyse its bag.

    Return (record read back from ``bag``, metrics row). The run's description
    (``RunSpec.describe``) goes into the bag's custom_data as JSON values.
    """
    scenario, controller = spec.build(scenario_overrides)
    description = spec.describe(controller, scenario)
    recorder = recorder_factory(
        bag, custom_data={key: json.dumps(value) for key, value in description.items()}
    )
    with Graph(
        scenario, spec.controller, spec.overrides, extra_nodes=[recorder], collect=False
    ) as graph:
        graph.run(progress=progress)
    record = record_from_bag(bag)
    return record, description | {'bag': str(bag)} | record.metrics()


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def paper(
    out_dir: Path,
    scenario_overrides: dict | None = None,
    specs=PAPER_SERIES,
    offline: bool = False,
) -> list:
    """
    Run the main job (module docstring) and return the rows.

    ``offline`` runs the ROS-free engine instead (no bags).
    """
    out_dir = Path(out_dir)
    records, rows = {}, []
    started = time.monotonic()
    for index, spec in enumerate(specs, 1):
        _say(f'[{index}/{len(specs)}] {spec.name} ...')
        run_started = time.monotonic()
        if offline:
            records[spec.name], row = run_spec_offline(spec, scenario_overrides)
        else:
            bag = out_dir / 'bags' / spec.name
            records[spec.name], row = run_spec_recorded(spec, bag, scenario_overrides)
            row['bag'] = str(bag.relative_to(out_dir))
        rows.append(row)
        _say(
            f'[{index}/{len(specs)}] {spec.name} done in {time.monotonic() - run_started:.1f} s '
            f'(total {time.monotonic() - started:.0f} s)'
        )
    scenario_config = specs[0].build(scenario_overrides)[0].config
    write_metrics(out_dir, scenario_config, rows)
    figures = paper_figures(records, out_dir)
    write_report(out_dir, scenario_config, rows, figures)
    return rows
