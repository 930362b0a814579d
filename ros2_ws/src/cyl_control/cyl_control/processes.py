"""
One OS process per node: the README's ``ros2 run`` recipe automated (``cyl run --processes``).

``run_spec_processes`` writes the run's parameters file (every scenario key, the controller's
constants and a random ``run_id``), starts the recorder, the controller and the trajectory node
as processes of their executables, waits until a node of its own sees each of them subscribed to
/joint_states, then starts the plant (waiting for those three subscribers). Once the plant has
ended the run, it waits until the recorder reports on /diagnostics that it holds every tick's
state, clock and command, stops the other processes with SIGINT (the recorder finalises its bag)
and reads the bag back: the metrics are those of the composed run (``graph.run_spec_graph``). A
process that fails, or a recording that lacks part of the run, is a RunFailed naming the log
(the logs of a failed run are kept).

``run_spec_live`` (``cyl run --live``) is the composed run served to Foxglove by a
``foxglove_bridge`` process.
"""

from __future__ import annotations

import contextlib
from importlib import metadata
import json
from pathlib import Path
import re
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time

from cyl_msgs_util import qos
from cyl_msgs_util.node_support import spin_until
from cyl_sim.safety import RunFailed
from cyl_sim.scenario_parameters import scenario_parameters
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node

from .analysis import metrics_of_recording, read_record
from .graph import isolated_context


DISCOVERY_TIMEOUT = 60.0  #: wall time for the processes to start and subscribe [s]
DRAIN_TIMEOUT = 30.0  #: wall time for the recorder to report the run's last messages [s]
STOP_TIMEOUT = 30.0  #: wall time for a process to end after SIGINT [s]
RECORDED = (qos.JOINT_STATES, qos.CLOCK, qos.JOINT_COMMANDS)
LIVE_SETTLE_TIME = 1.0  #: wall time from a Foxglove client's subscription to the run [s]


class NodeProcess:
    """A node executable (console script ``executable``) of this interpreter, logged to a file."""

    def __init__(self, executable: str, arguments: list, log: Path):
        (entry_point,) = metadata.entry_points(group='console_scripts', name=executable)
        module, _, attr = entry_point.value.partition(':')
        self.name, self.log = executable, log
        with open(log, 'w') as stream:
            self.process = subprocess.Popen(
                [sys.executable, '-c', f'import sys; from {module} import {attr}; '
                 f'sys.exit({attr}())', '--ros-args', *arguments],
                stdout=stream,
                stderr=subprocess.STDOUT,
            )

    def failed(self) -> str:
        """Return why the process is a failure: its exit status and log's last line."""
        lines = self.log.read_text(errors='replace').splitlines() or ['(no output)']
        return f'{self.name} exited with {self.process.returncode}: {lines[-1]} (log {self.log})'

    def stop(self) -> int:
        """SIGINT, then SIGKILL after ``STOP_TIMEOUT`` s; return the exit status."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
        try:
            return self.process.wait(timeout=STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            self.process.kill()
            return self.process.wait()


class Observer(Node):
    """Sees who subscribes to /joint_states and what the run's recorder reports holding."""

    def __init__(self, run_id: str, **node_options):
        super().__init__('cyl_run_observer', **node_options)
        self.run_id, self.recorded = run_id, {}
        self.create_subscription(DiagnosticArray, qos.DIAGNOSTICS, self.on_diagnostics, 10)

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status if msg.header.frame_id == self.run_id else ():
            if status.name.endswith('/recorder'):
                self.recorded = {
                    v.key.removeprefix('recorded '): int(v.value)
                    for v in status.values if v.key.startswith('recorded ')
                }

    def subscribed(self, names) -> bool:
        """Return whether every node in ``names`` subscribes to /joint_states."""
        found = {info.node_name for info in self.get_subscriptions_info_by_topic(qos.JOINT_STATES)}
        return set(names) <= found


def parameters_file(path: Path, scenario, controller: str, overrides: dict, run_id: str) -> Path:
    """Write the run's parameters, for every node (``/**``), to ``path`` (JSON is YAML)."""
    values = scenario_parameters(scenario.config) | {'run_id': run_id}
    values |= {f'{controller}.{key}': value for key, value in overrides.items()}
    path.write_text(json.dumps({'/**': {'ros__parameters': values}}, indent=1))
    return path


def _wait(executor, condition, timeout: float, failure: str, processes) -> None:
    """
    Spin until ``condition()``; RunFailed with ``failure`` after ``timeout`` s.

    A process of ``processes`` that exits with a non-zero status is a RunFailed naming it at once
    (the trajectory node ends by itself, with 0, once its last point is due).
    """

    def failed():
        return [p for p in processes if p.process.poll() not in (None, 0)]

    spin_until(executor, lambda: condition() or failed(), timeout, period=0.05)
    if not condition():
        raise RunFailed(failed()[0].failed() if failed() else failure)


def record_processes(spec, bag: Path, logs: Path, scenario_overrides=None, timeout=600.0):
    """Run ``spec`` as node processes with a recorder writing ``bag``; logs go to ``logs``."""
    scenario, _ = spec.build(scenario_overrides)
    run_id = secrets.token_hex(8)
    logs.mkdir(parents=True, exist_ok=True)
    params = ['--params-file', str(parameters_file(
        logs / 'parameters.yaml', scenario, spec.controller, spec.overrides, run_id))]
    executable = f'{spec.controller}_controller'
    with isolated_context() as context, contextlib.ExitStack() as stack:
        observer = Observer(run_id, context=context)
        executor = EventsExecutor(context=context)
        executor.add_node(observer)
        stack.callback(observer.destroy_node)
        stack.callback(executor.shutdown)
        processes = []
        stack.callback(lambda: [process.stop() for process in reversed(processes)])
        for name, arguments in (
            ('recorder', ['-p', f'output:={bag}', '-p', f'match_timeout:={DISCOVERY_TIMEOUT}']),
            (executable, []),
            ('trajectory', []),
        ):
            processes.append(NodeProcess(name, params + arguments, logs / f'{name}.log'))
        _wait(executor, lambda: observer.subscribed(['recorder', executable, 'trajectory']),
              DISCOVERY_TIMEOUT, 'the nodes did not subscribe to /joint_states', processes)
        plant = NodeProcess(
            'plant', params + ['-p', 'wait_for_subscribers:=3'], logs / 'plant.log')
        processes.append(plant)
        _wait(executor, lambda: plant.process.poll() is not None, timeout,
              f'the run did not end within {timeout:g} s', processes[:-1])
        if plant.process.returncode != 0:
            raise RunFailed(plant.failed())
        ticks = scenario.num_ticks + 1
        _wait(executor, lambda: min(observer.recorded.get(t, 0) for t in RECORDED) >= ticks,
              DRAIN_TIMEOUT, f'the recorder did not report {ticks} ticks', processes[:1])
        recorder = processes.pop(0)
        if recorder.stop() != 0:
            raise RunFailed(recorder.failed())


def run_spec_processes(spec, scenario_overrides: dict | None = None, out: Path | None = None):
    """
    (record, metrics row) of an experiments.RunSpec run as node processes (module docstring).

    With ``out``, the bag is ``out/bag`` (replacing one there) and the logs are ``out/logs``;
    otherwise both go to a temporary directory, removed after a run that did not fail.
    """
    work = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix='cyl_run_'))
    bag = work / 'bag'
    shutil.rmtree(bag, ignore_errors=True)  # a previous run's
    record_processes(spec, bag, work / 'logs', scenario_overrides)
    record, problems = read_record(bag)
    if problems:
        raise RunFailed(f'the recording of {bag} is incomplete: {"; ".join(problems)}')
    if out is None:
        shutil.rmtree(work)
    scenario, controller = spec.build(scenario_overrides)
    row = spec.describe(controller, scenario) | {'bag': str(bag) if out else None}
    return record, row | metrics_of_recording(record, problems)


@contextlib.contextmanager
def foxglove_bridge(port: int, log: Path):
    """Run a ``foxglove_bridge`` process on ``port`` during the block; yield its WebSocket URL."""
    bridge = NodeProcess('foxglove_bridge', ['-p', f'port:={port}'], log)
    try:
        deadline = time.monotonic() + DISCOVERY_TIMEOUT
        while not (served := re.search(r'serving (ws://\S+)', log.read_text(errors='replace'))):
            if bridge.process.poll() is not None:
                raise RunFailed(bridge.failed())
            if time.monotonic() > deadline:
                raise RunFailed(f'foxglove_bridge did not start (log {log})')
            time.sleep(0.05)
        yield served.group(1)
    finally:
        bridge.stop()


def run_spec_live(spec, scenario_overrides: dict | None = None, port: int = 8765):
    """
    (record, metrics row) of a composed run served to Foxglove (``cyl run --live``).

    A ``foxglove_bridge`` process serves the graph; the run starts ``LIVE_SETTLE_TIME`` s after
    a client has subscribed to /joint_states (the bridge then subscribes), and is the composed
    lockstep run, with its numbers.
    """
    from .graph import Graph

    scenario, controller = spec.build(scenario_overrides)
    with tempfile.TemporaryDirectory(prefix='cyl_live_') as logs, foxglove_bridge(
        port, Path(logs) / 'foxglove_bridge.log'
    ) as url, Graph(scenario, spec.controller, spec.overrides) as graph:
        print(f'cyl: serving the run on {url}: open it in Foxglove (Open connection, Foxglove '
              'WebSocket; layout examples/foxglove_layout.json); the run starts once a client '
              'subscribes to /joint_states', file=sys.stderr, flush=True)

        def bridged():
            infos = graph.plant.get_subscriptions_info_by_topic(qos.JOINT_STATES)
            return 'foxglove_bridge' in {info.node_name for info in infos}

        spin_until(graph.executor, bridged, period=0.1)
        # the plant sees the bridge's subscription before the bridge has matched the publisher
        spin_until(graph.executor, lambda: False, LIVE_SETTLE_TIME)
        record = graph.run()
        time.sleep(LIVE_SETTLE_TIME)  # the bridge sends what it still holds
    return record, spec.describe(controller, scenario) | {'bag': None} | record.metrics()
