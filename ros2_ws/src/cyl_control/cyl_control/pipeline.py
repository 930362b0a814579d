"""
Recorded runs: ROS graph runs with the recorder, one bag per run, analysed back from its bag.

``paper(out_dir)`` is the main job: the paper's whole series (experiments.PAPER_SERIES) through the
graph, ``out_dir/bags/<run>/`` per run, then ``metrics.json`` (``bag`` relative to ``out_dir``),
the ten figures and ``report.md``, all computed from the bags (or, offline, from the engine's
records); then the fair comparison (``cyl_control.fair``), recorded alike, in its own section.

A bag is recorded in ``out_dir/partial/<run>/`` and moved to ``out_dir/bags/<run>/`` (replacing a
previous job's) only once its run has ended and the recorder has closed it without error, so an
interrupted job leaves no bag under ``bags/`` that looks whole, and a rerun into the same
``out_dir`` starts afresh. A recorder error (disk full) fails the run (RunFailed) within
``PROGRESS_PERIOD`` s.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
import shutil
import sys
import time

from cyl_msgs_util import qos
from cyl_msgs_util.node_support import spin_until
from cyl_msgs_util.recorder_node import RecorderNode
from cyl_sim.safety import RunFailed
from rclpy.parameter import Parameter

from .analysis import metrics_of_recording, read_record
from .experiments import PAPER_SERIES, run_spec_offline, write_metrics
from .fair import fair_specs, gains, ROBUST_RUN
from .graph import Graph
from .report import (
    fair_figure,
    fair_section,
    paper_figures,
    stability_figure,
    stability_section,
    write_report,
)
from .stability import series_stability


DRAIN_TIMEOUT = 30.0  #: wall time for the recorder to take the run's last messages [s]


def recorder_factory(
    bag: Path, compression: str = 'zstd', custom_data: dict | None = None, made=None
):
    """
    Return an ``extra_nodes`` entry for ``Graph``: a recorder of the graph's run writing ``bag``.

    The recorder writes ``custom_data`` into the bag's metadata; ``made`` (a list), if given,
    receives the recorder node.
    """
    pairs = [f'{key}={value}' for key, value in (custom_data or {}).items()] or ['']

    def make(context, run_id: str):
        recorder = RecorderNode(
            context=context,
            parameter_overrides=[
                Parameter('run_id', value=run_id),
                Parameter('output', value=str(bag)),
                Parameter('compression', value=compression),
                Parameter('custom_data', value=pairs),
            ],
        )
        if made is not None:
            made.append(recorder)
        return recorder

    return make


def _check_recorder(recorder: RecorderNode) -> None:
    """Raise RunFailed once the recorder has stopped with an error (it logged the reason)."""
    if recorder.finished.done() and recorder.finished.result() != 0:
        raise RunFailed(f'recorder failed: {recorder.failure}')


def _drain(graph, recorder: RecorderNode) -> None:
    """
    Spin until the recorder holds every tick's state, clock and command.

    In lockstep each of the run's ticks publishes one of each at least.
    """
    ticks = graph.scenario.num_ticks + 1
    topics = (qos.JOINT_STATES, qos.CLOCK, qos.JOINT_COMMANDS)
    spin_until(
        graph.executor,
        lambda: recorder.finished.done() or min(recorder.counts[t] for t in topics) >= ticks,
        DRAIN_TIMEOUT,
        period=0.01,
    )


def _record_run(spec, bag: Path, scenario_overrides, progress) -> None:
    """Run ``spec`` through the graph with a recorder writing ``bag``; RunFailed on any error."""
    scenario, controller = spec.build(scenario_overrides)
    description = spec.describe(controller, scenario)
    made = []
    recorder = recorder_factory(
        bag, custom_data={key: json.dumps(value) for key, value in description.items()}, made=made
    )

    def watch(tick, total):
        _check_recorder(made[0])
        if progress is not None:
            progress(tick, total)

    with Graph(
        scenario, spec.controller, spec.overrides, extra_nodes=[recorder], collect=False
    ) as graph:
        graph.run(progress=watch)
        _drain(graph, made[0])
        _check_recorder(made[0])
        made[0].close()
    _check_recorder(made[0])


def run_spec_recorded(spec, bag: Path, scenario_overrides: dict | None = None, progress=None):
    """
    Run ``spec`` through the graph with the recorder and analyse its bag.

    Return (record read back from ``bag``, metrics row with ``incomplete``). The run's
    description (``RunSpec.describe``) goes into the bag's custom_data as JSON values. RunFailed
    when the run or the recorder fails.
    """
    _record_run(spec, bag, scenario_overrides, progress)
    scenario, controller = spec.build(scenario_overrides)
    record, problems = read_record(bag)
    row = spec.describe(controller, scenario) | {'bag': str(bag)}
    return record, row | metrics_of_recording(record, problems)


def record_into_place(spec, out_dir: Path, scenario_overrides: dict | None = None):
    """
    Run ``run_spec_recorded`` into ``out_dir/partial/<run>``, then move the bag to its place.

    Its place is ``out_dir/bags/<run>`` (a previous bag there is replaced); return (record, row)
    with ``bag`` relative to ``out_dir``.
    """
    partial = out_dir / 'partial' / spec.name
    shutil.rmtree(partial, ignore_errors=True)  # a bag left by an interrupted job
    record, row = run_spec_recorded(spec, partial, scenario_overrides)
    bag = out_dir / 'bags' / spec.name
    bag.parent.mkdir(parents=True, exist_ok=True)
    shutil.rmtree(bag, ignore_errors=True)
    os.replace(partial, bag)
    with contextlib.suppress(OSError):
        partial.parent.rmdir()  # when it was the last one
    return record, row | {'bag': str(bag.relative_to(out_dir))}


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _run(spec, out_dir: Path, scenario_overrides, offline: bool, label: str):
    """Return (record, row) of ``spec``, recorded into its place or offline; say progress."""
    _say(f'[{label}] {spec.name} ...')
    started = time.monotonic()
    if offline:
        result = run_spec_offline(spec, scenario_overrides)
    else:
        result = record_into_place(spec, out_dir, scenario_overrides)
    _say(f'[{label}] {spec.name} done in {time.monotonic() - started:.1f} s')
    return result


def paper(
    out_dir: Path,
    scenario_overrides: dict | None = None,
    specs=PAPER_SERIES,
    offline: bool = False,
    fair: bool = True,
) -> list:
    """
    Run the main job (module docstring) and return the rows.

    ``offline`` runs the ROS-free engine instead (no bags). ``fair`` adds the fair comparison
    (``fair``: two computed-torque runs against the ``robust`` run, when it is among ``specs``):
    their rows go to metrics.json's ``fair_comparison``, a section and a figure to the report.
    The measured stability of every run with a sliding surface (``stability``) goes to
    metrics.json's ``stability``, a section and ``stability_lyapunov.png``.
    """
    out_dir = Path(out_dir)
    records, rows = {}, []
    started = time.monotonic()
    for index, spec in enumerate(specs, 1):
        records[spec.name], row = _run(
            spec, out_dir, scenario_overrides, offline, f'{index}/{len(specs)}'
        )
        rows.append(row)
    scenario = specs[0].build(scenario_overrides)[0]
    figures = paper_figures(records, out_dir)
    by_name, fair_rows, fair_runs, sections = {row['name']: row for row in rows}, [], [], []
    if fair and ROBUST_RUN in by_name:
        fair_runs = fair_specs(by_name[ROBUST_RUN], scenario_overrides)
        for index, spec in enumerate(fair_runs, 1):
            records[spec.name], row = _run(
                spec, out_dir, scenario_overrides, offline, f'fair {index}/{len(fair_runs)}'
            )
            fair_rows.append(row | gains(spec, scenario))
        sections.append(fair_section(by_name[ROBUST_RUN], fair_rows))
        compared = {name: records[name] for name in [ROBUST_RUN] + [s.name for s in fair_runs]}
        figures.append(fair_figure(compared, out_dir))
    _say(f'all runs done in {time.monotonic() - started:.0f} s')
    every = list(specs) + (fair_runs if fair_rows else [])
    stability, signals = series_stability(every, records, scenario_overrides)
    if stability:
        sections.append(stability_section(stability, rows + fair_rows))
        figures.append(stability_figure(signals, out_dir))
    write_metrics(out_dir, scenario.config, rows, fair_rows, stability)
    write_report(out_dir, scenario.config, rows, figures, sections)
    return rows + fair_rows
