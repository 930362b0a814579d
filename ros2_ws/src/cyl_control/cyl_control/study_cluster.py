"""
A study's tasks on Dask: an embedded ``distributed.LocalCluster`` or an existing scheduler.

``study_client(scheduler, workers)`` gives a ``distributed.Client``: of a LocalCluster of
``workers`` processes (default: one per CPU, one thread each) started here and closed on leaving,
however it is left, or of the scheduler at ``tcp://HOST:PORT``. The LocalCluster's workers ignore
SIGINT (``dask_setup``, their preload): a terminal's Ctrl-C reaches the whole process group, and
the client alone answers it, by cancelling the tasks and closing the cluster. ``run_study`` submits
``study.run_task`` per task and gathers the rows as they come; ``estimate`` times a few ticks of
every controller here before the study starts, for the announcement of its time and memory.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
import logging
import os
import signal
import sys
import time
import uuid

from cyl_sim.scenario import build_scenario, merge_config

from . import batch, budget
from .controllers import make_controller
from .engine import run_offline
from .study import ordered_rows, run_task

#: ticks timed per controller for the estimate (and the batch engine's chunk)
CALIBRATION_TICKS = 200
#: a table row kept by the client, generously [bytes]
ROW_BYTES = 4000
#: a Dask worker process before its first task [bytes] (resident size measured: ~110 MB)
WORKER_BYTES = 150 << 20


def dask_setup(worker) -> None:
    """Ignore SIGINT in a LocalCluster worker process (Dask's preload hook, called at start)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def study_client(scheduler: str | None = None, workers: int | None = None):
    """Yield a ``distributed.Client`` of ``scheduler``, or of a LocalCluster of ``workers``."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        client = Client(scheduler, timeout='30s')
        try:
            yield client
        finally:
            client.close()
        return
    cluster = LocalCluster(
        n_workers=workers or os.cpu_count() or 1,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.CRITICAL,  # a closing cluster's heartbeats to closed workers
        preload=[__name__],  # dask_setup
    )
    try:
        with Client(cluster) as client:
            yield client
    finally:
        cluster.close()


def worker_count(client) -> int:
    """Return the number of workers (at least one) the scheduler of ``client`` has now."""
    return max(1, len(client.scheduler_info()['workers']))


@dataclass(frozen=True)
class Estimate:
    """What a study needs: wall time on some workers and peak memory."""

    seconds: float  #: on ``workers`` workers, tasks spread evenly
    memory: float  #: [bytes]: workers at their largest task, the client's table
    workers: int
    task_seconds: tuple  #: each task's on one worker, in the order of the tasks

    def text(self, spec) -> str:
        return (f'study {spec.name}: {spec.samples} samples x {len(spec.controllers)} controllers '
                f'= {spec.runs} runs; about {_duration(self.seconds)} on {self.workers} '
                f'worker{"s" * (self.workers != 1)} and {self.memory / (1 << 20):.0f} MiB')


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f'{seconds:.0f} s'
    return f'{seconds / 60:.0f} min' if seconds < 7200 else f'{seconds / 3600:.1f} h'


def _seconds_per_tick(spec, entries, engine: str) -> float:
    """Time ``CALIBRATION_TICKS`` ticks of ``entries`` (a batch chunk of them, or one run each)."""
    config = merge_config(spec.base_config, {'duration': CALIBRATION_TICKS
                                             * spec.base_config['control_period']})
    scenario = build_scenario(config)
    seconds = []
    for _ in range(2):  # the second, without the first calls' set-up
        started = time.perf_counter()
        if engine == 'batch':
            instances = [batch.Instance(None, e.name, e.params) for e in entries] * spec.chunk
            batch.run_batch(scenario, instances)
        else:
            for entry in entries:
                run_offline(scenario, make_controller(entry.name, scenario, **entry.params))
        seconds.append(time.perf_counter() - started)
    return seconds[-1] / CALIBRATION_TICKS


def _state_bytes(scenario, entries) -> int:
    """Return the bytes of the arrays one sample's controllers of ``entries`` hold."""
    return sum(make_controller(e.name, scenario, **e.params).state_bytes() for e in entries)


def _batch_bytes(spec, task, ticks: int, state: int) -> int:
    """
    Return at most the memory the batch ``task`` takes over ``ticks`` ticks [bytes].

    Each instance ``budget.STUDY_INSTANCE_BYTES``, and ``budget.STATE_COPIES`` times ``state``
    per sample (``_state_bytes``: a fractional operator's history); the sensor noise draws
    (``StackedSensor``: 2 x 3 a tick of each distinct seed, and a copy), taken as one seed per
    sample when a sample's noise is on. tests/test_study.py holds the estimate above the traced
    peak of tasks of every kind.
    """
    instances = budget.STUDY_INSTANCE_BYTES * task.runs
    states = budget.STATE_COPIES * state * len(task.samples)
    enabled = spec.base_config['sensor']['noise']['enabled']
    noisy = any(dict(s.settings).get('sensor.noise.enabled', enabled) for s in task.samples)
    noise = 2 * 6 * 8 * ticks * len(task.samples) if noisy else 0
    return instances + states + noise


def estimate(spec, tasks: list, workers: int) -> Estimate:
    """Return the time and memory ``tasks`` need on ``workers`` workers."""
    scenario = build_scenario(spec.base_config)
    ticks = scenario.num_ticks + 1
    per_tick, largest = {}, 0  # seconds per tick: of an offline run by controller, of a batch
    state = {}  # a batch's controllers' arrays per sample [bytes]
    keys = [(task.engine, task.controllers[0].label if task.engine == 'offline' else '')
            for task in tasks]
    for key, task in zip(keys, tasks):
        if key not in per_tick:
            per_tick[key] = _seconds_per_tick(spec, task.controllers, task.engine)
        if task.engine == 'offline':
            largest = max(largest, budget.OFFLINE_BYTES_PER_TICK * ticks)
        else:
            if key not in state:  # every batch task has the study's batchable controllers
                state[key] = _state_bytes(scenario, task.controllers)
            largest = max(largest, _batch_bytes(spec, task, ticks, state[key]))
    # an offline task: one run per sample; a batch: its tick costs about the same up to its chunk
    task_seconds = tuple(
        ticks * per_tick[key] * (len(task.samples) if task.engine == 'offline' else 1)
        for key, task in zip(keys, tasks)
    )
    memory = workers * (WORKER_BYTES + largest) + ROW_BYTES * spec.runs
    return Estimate(sum(task_seconds) / min(workers, len(tasks)), memory, workers, task_seconds)


class Progress:
    """
    A one-line progress bar on stderr (redrawn on a terminal, every 10 % otherwise).

    Called with the index of each task finished. The bar counts runs; the time left weighs the
    tasks by ``costs`` (``Estimate.task_seconds``; default: by their runs), since a batch task's
    runs cost a fraction of an offline run each.
    """

    WIDTH = 30

    def __init__(self, tasks: list, costs=None, stream=sys.stderr):
        self.runs = [task.runs for task in tasks]
        self.costs = list(self.runs if costs is None else costs)
        self.total, self.total_cost, self.stream = sum(self.runs), sum(self.costs), stream
        self.done, self.cost_done = 0, 0.0
        self.started, self.reported = time.perf_counter(), -10
        self.tty = stream.isatty()

    def __call__(self, index: int) -> None:
        self.done += self.runs[index]
        self.cost_done += self.costs[index]
        done = self.done
        percent = 100 * done // self.total
        if not self.tty and percent < self.reported + 10 and done < self.total:
            return
        self.reported = percent
        elapsed = time.perf_counter() - self.started
        cost_left = self.total_cost - self.cost_done
        left = elapsed * cost_left / self.cost_done if self.cost_done > 0 else float('nan')
        bar = '#' * (self.WIDTH * done // self.total)
        start, end = ('\r', '') if self.tty else ('', '\n')
        self.stream.write(f'{start}study [{bar:<{self.WIDTH}}] {done}/{self.total} runs, '
                          f'{elapsed:.0f} s, ~{left:.0f} s left{end}')
        if self.tty and done == self.total:
            self.stream.write('\n')
        self.stream.flush()


class Interrupted(KeyboardInterrupt):
    """A study stopped before its end (Ctrl-C); ``rows`` are those of the tasks finished."""

    def __init__(self, rows: list, total: int):
        super().__init__(f'{len(rows)} of {total} runs done')
        self.rows, self.total = rows, total


def run_study(spec, tasks: list, client, progress=None) -> list:
    """
    Return every row of ``tasks``, run on ``client``'s workers, in ``study.ordered_rows``' order.

    Ctrl-C cancels what is left and raises ``Interrupted`` with the rows finished.
    """
    from distributed import as_completed

    token = uuid.uuid4().hex[:12]  # keys of this run only, on a scheduler shared with others
    futures = [
        client.submit(run_task, spec.base_config, task, pure=False, key=f'study-{token}-{i}')
        for i, task in enumerate(tasks)
    ]
    index = {future.key: i for i, future in enumerate(futures)}
    rows, total = [], sum(t.runs for t in tasks)
    try:
        for future in as_completed(futures):
            rows += future.result()
            if progress is not None:
                progress(index[future.key])
    except KeyboardInterrupt:
        client.cancel(futures)
        raise Interrupted(ordered_rows(spec, rows), total) from None
    return ordered_rows(spec, rows)
