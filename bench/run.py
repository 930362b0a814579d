#!/usr/bin/env python3
"""
``make bench``: the workbench's performance figures -> bench/results.json and bench/results.md.

Every figure is the median over ``--repeats`` runs (default 3); every ratio is formed from figures
measured in this same invocation, repeats interleaved so that a change of machine load hits both
sides alike. Sections:

- offline: the ROS-free engine on one 10 s paper run (robust, linear), its speed-up over a plain
  scipy ``solve_ivp`` closed loop (RK45, rtol 1e-8, scipy's default atol 1e-6, zero-order hold
  between ticks), and the accuracy of both against the RK4 engine with 64 sub-steps per tick (its
  own error estimated against 16 sub-steps);
- latency: p50 / p99 of every controller's ``compute`` and of ``Plant.step`` over full 10 s paper
  runs;
- batch: ``cyl_control.batch`` throughput (instances x ticks per wall second) in one process and in
  two, and its deviation from the offline engine on a few instances;
- study: ``cyl study`` throughput (controller-runs per wall second) on a LocalCluster of one and of
  two workers, and of one batch-engine task against the same runs one offline run each;
- pingpong: the rclpy ceiling, a two-node sensor_msgs/JointState round trip in one process;
- graph: the lockstep graph composed in one process without and with the recorder, and as one
  process per node (``ros2 run``), each on its own ROS_DOMAIN_ID, discovery on localhost;
- recorder: messages per second into a RecorderNode in-process, bag bytes per simulated second, per
  compression.

Usage: ``.venv/bin/python bench/run.py [--repeats N] [--quick] [--only SECTION ...]``; progress
goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import platform
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import time
import traceback

import numpy as np
import psutil


BENCH = Path(__file__).resolve().parent
ROOT = BENCH.parent
VENV_BIN = Path(sys.executable).parent
CPUS = os.cpu_count() or 1
SECTIONS = (
    'offline', 'latency', 'batch', 'study', 'pingpong', 'refusal', 'graph', 'bridge',
    'multiprocess',
    'recorder',
)

#: key (dotted for a nested figure) -> (comparison, target)
TARGETS = {
    'graph_rtf_composed_recorder': ('>=', 10.0),
    'graph_rtf_composed': ('>=', 12.0),
    'graph_rtf_multiprocess': ('>=', 3.0),
    'graph_steps_fraction_of_raw_pingpong': ('>=', 0.4),
    'cli_run_rtf': ('>=', 8.0),
    'graph_rtf_idle_bridge_ratio': ('>=', 0.9),
    'offline_rtf': ('>=', 50.0),
    'batch_plant_steps_per_s': ('>=', 5e6),
    'latency_us.fopid.p99': ('<=', 100.0),
    'study_speedup_2_workers': ('>=', 1.6),
}

#: what each key measures, for results.md
DESCRIPTIONS = {
    'graph_rtf_composed_recorder': 'lockstep graph + recorder (zstd), one process: simulated s '
                                   'per wall s',
    'graph_rtf_composed': 'lockstep graph, one process, no recorder: simulated s per wall s',
    'graph_rtf_multiprocess': 'plant, trajectory, robust_controller as 3 `ros2 run` processes: '
                              'simulated s per wall s',
    'pingpong_roundtrips_per_s_single_threaded': 'two-node JointState round trips per s, '
                                                 'SingleThreadedExecutor',
    'pingpong_roundtrips_per_s_events': 'two-node JointState round trips per s, EventsExecutor',
    'pingpong_roundtrips_per_s_raw': 'two-node JointState round trips per s, EventsExecutor, '
                                     'raw subscriptions republishing bytes',
    'pingpong_roundtrips_per_s_processes_typed': 'JointState round trips per s between two '
                                                 'processes (bench/pong.py), EventsExecutor, '
                                                 'typed messages',
    'pingpong_roundtrips_per_s_processes_raw': 'the same with raw subscriptions republishing '
                                               'bytes: the ceiling of a multi-process graph',
    'graph_steps_fraction_of_raw_processes_pingpong': 'graph_rtf_multiprocess steps/s / '
                                                      'pingpong_roundtrips_per_s_processes_raw',
    'graph_rtf_idle_bridge_ratio': 'graph_rtf_composed with a foxglove_bridge process serving the '
                                   'domain and no client / without it (runs alternated)',
    'cli_run_rtf': 'a whole `cyl run --duration 60` process (start-up included): simulated s '
                   'per wall s',
    'graph_steps_fraction_of_pingpong': 'graph_rtf_composed steps/s / '
                                        'pingpong_roundtrips_per_s_events',
    'graph_steps_fraction_of_raw_pingpong': 'graph_rtf_composed steps/s / '
                                            'pingpong_roundtrips_per_s_raw',
    'offline_rtf': 'offline engine, 10 s paper run, robust linear: simulated s per wall s',
    'offline_vs_solve_ivp_speedup': 'wall time of the solve_ivp closed loop / wall time of the '
                                    'offline engine',
    'offline_max_error': 'max |q - q_ref| of the offline engine (ref: RK4, 64 sub-steps) [rad, m]',
    'solve_ivp_max_error': 'max |q - q_ref| of the solve_ivp closed loop (ref: RK4, 64 '
                           'sub-steps) [rad, m]',
    'batch_plant_steps_per_s': 'batch engine, instances x ticks per wall s (best of 1 and 2 '
                               'processes)',
    'study_runs_per_s_1_worker': '`cyl study` on a LocalCluster of 1 worker: controller-runs per '
                                 'wall s (every controller, cluster started before)',
    'study_runs_per_s_2_workers': 'the same study on 2 workers: controller-runs per wall s',
    'study_speedup_2_workers': 'study_runs_per_s_2_workers / study_runs_per_s_1_worker (runs '
                               'alternated)',
    'study_batch_task_runs_per_s': 'one batch-engine task of the study (its chunk of samples x '
                                   'every controller: robust in every mode, PID, computed '
                                   'torque, FOPID and adaptive optimal), in process: runs per '
                                   'wall s',
    'study_steal_fraction_2_workers': 'CPU time the host of the virtual machine took (steal) '
                                      'during the 2-worker study, as a fraction of all CPUs x '
                                      'wall time',
    'study_host_capacity_2_processes': 'the work two plain processes get from the CPUs at once, '
                                       'in units of one process alone (a batch task of the '
                                       'study in each; 2.0 on two free cores): the ceiling of '
                                       'study_speedup_2_workers',
    'study_speedup_of_host_capacity': 'study_speedup_2_workers / '
                                      'study_host_capacity_2_processes, per repeat: the share '
                                      'of the host ceiling the 2-worker study reaches',
    'study_varied_batch_task_runs_per_s': 'the same with friction, disturbance amplitude and '
                                          'reference frequency drawn per sample too (each '
                                          'instance its own scenario): runs per wall s',
    'study_offline_task_runs_per_s': 'the same runs as one offline run each, in process: runs '
                                     'per wall s',
}


# -----------------------------------------------------------------------------------------------
# utilities

_T0 = time.monotonic()


def say(text: str) -> None:
    print(f'[{time.monotonic() - _T0:6.1f} s] {text}', file=sys.stderr, flush=True)


def wait_or_kill(process: subprocess.Popen, timeout: float = 10.0) -> None:
    """Wait for ``process`` to end (after a signal); kill it after ``timeout`` s."""
    try:
        process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


def median(values) -> float:
    return float(statistics.median(values))


class Domains:
    """A fresh ROS_DOMAIN_ID for every run (random base, never the caller's own domain)."""

    def __init__(self):
        self.next = random.Random().randrange(100, 180)

    def take(self) -> int:
        self.next = 100 + (self.next - 100 + 1) % 130
        return self.next


def paper_scenario(duration: float | None = None):
    from cyl_sim.scenario import load_scenario

    scenario = load_scenario('paper')
    return (
        scenario if duration is None else load_scenario(scenario.config | {'duration': duration})
    )


def directory_bytes(path: Path) -> int:
    return sum(f.stat().st_size for f in Path(path).rglob('*') if f.is_file())


# -------------------------------------------------------------------------------------------------
# offline


class SolveIvpPlant:
    """
    The scenario's plant integrated by scipy's solve_ivp (RK45) over each zero-order-hold period.

    It is integrated the straightforward way: one solve_ivp call per tick. It has ``Plant``'s
    interface, for ``run_offline(plant=...)``.
    """

    def __init__(self, scenario, rtol=1e-8, atol=1e-6):
        self.scenario, self.rtol, self.atol = scenario, rtol, atol
        self.state = np.concatenate((scenario.q0, scenario.dq0))
        self.tick = 0
        self.applied_torque = np.zeros(3)

    @property
    def time_ns(self):
        return self.tick * self.scenario.period_ns

    @property
    def q(self):
        return self.state[:3].copy()

    @property
    def dq(self):
        return self.state[3:].copy()

    def step(self, tau):
        from cyl_sim.integrator import seconds
        from scipy.integrate import solve_ivp

        acceleration = self.scenario.plant.joint_acceleration

        def derivative(t, x):
            return np.concatenate((x[3:], acceleration(t, *x, *tau)))

        span = (seconds(self.time_ns), seconds(self.time_ns + self.scenario.period_ns))
        self.state = solve_ivp(
            derivative, span, self.state, method='RK45', rtol=self.rtol, atol=self.atol
        ).y[:, -1]
        self.applied_torque = np.asarray(tau, dtype=float)
        self.tick += 1


def solve_ivp_closed_loop(scenario, controller, rtol=1e-8, atol=1e-6):
    """Run the offline engine's tick sequence with the plant integrated by ``SolveIvpPlant``."""
    from cyl_control.engine import run_offline

    return run_offline(scenario, controller, plant=SolveIvpPlant(scenario, rtol, atol))


def bench_offline(args, results, samples):
    from cyl_control.controllers import make_controller
    from cyl_control.engine import run_offline
    from cyl_sim.scenario import load_scenario

    scenario = paper_scenario(args.duration)
    controller = make_controller('robust', scenario, mode='linear')
    rtf, speedup, ivp_rtf = [], [], []
    record = ivp_record = None
    for r in range(args.repeats):
        started = time.perf_counter()
        record = run_offline(scenario, controller)
        offline_wall = time.perf_counter() - started
        started = time.perf_counter()
        ivp_record = solve_ivp_closed_loop(scenario, controller)
        ivp_wall = time.perf_counter() - started
        rtf.append(scenario.duration / offline_wall)
        ivp_rtf.append(scenario.duration / ivp_wall)
        speedup.append(ivp_wall / offline_wall)
        say(
            f'offline {r + 1}/{args.repeats}: engine {offline_wall:.2f} s (rtf {rtf[-1]:.1f}), '
            f'solve_ivp {ivp_wall:.2f} s (speed-up {speedup[-1]:.1f})'
        )
    say('offline: references (RK4 with 16 and 64 sub-steps per tick)')
    references = {}
    for substeps in (16, 64):
        fine = load_scenario(scenario.config | {'substeps': substeps})
        references[substeps] = run_offline(fine, make_controller('robust', fine, mode='linear'))
    reference = references[64]
    results['offline_rtf'] = median(rtf)
    results['offline_vs_solve_ivp_speedup'] = median(speedup)
    results['offline_max_error'] = float(np.max(np.abs(record.q - reference.q)))
    results['solve_ivp_max_error'] = float(np.max(np.abs(ivp_record.q - reference.q)))
    results['details']['offline'] = {
        'scenario': 'paper',
        'duration_s': scenario.duration,
        'controller': 'robust linear (c 15, k 1)',
        'solve_ivp': 'RK45, rtol 1e-8, atol 1e-6 (scipy default), one call per control period',
        'solve_ivp_rtf': median(ivp_rtf),
        'reference': 'offline engine with RK4, 64 sub-steps per control period',
        'reference_error_estimate': float(np.max(np.abs(references[16].q - references[64].q))),
        'offline_vs_solve_ivp_max_difference': float(np.max(np.abs(record.q - ivp_record.q))),
    }
    samples['offline_rtf'], samples['offline_vs_solve_ivp_speedup'] = rtf, speedup
    results['_offline_record'] = record  # for the graph's equality check; removed before writing


# -------------------------------------------------------------------------------------------------
# latency


def timed_loop(scenario, controller, time_plant: bool):
    """
    Run the offline engine's loop with ``compute`` (and ``Plant.step``) timed.

    Each call is timed one at a time [ns].
    """
    from cyl_sim.integrator import seconds
    from cyl_sim.safety import CommandGate, SafetyLimits

    plant, gate = scenario.make_plant(), CommandGate(SafetyLimits())
    controller.reset()
    count = scenario.num_ticks + 1
    compute_ns, step_ns = np.empty(count, dtype=np.int64), np.empty(count - 1, dtype=np.int64)
    clock = time.perf_counter_ns
    for k in range(count):
        t = seconds(plant.time_ns)
        q_d, dq_d, ddq_d = scenario.trajectory.sample(t)
        q, dq = plant.q, plant.dq
        start = clock()
        tau = controller.compute(t, q, dq, q_d, dq_d, ddq_d)
        compute_ns[k] = clock() - start
        if k < count - 1:
            tau = gate.clamp(tau)
            start = clock()
            plant.step(tau)
            step_ns[k] = clock() - start
    return compute_ns, step_ns if time_plant else None


LATENCY_CASES = (
    ('robust_sign', 'robust', {'mode': 'sign'}),
    ('robust_linear', 'robust', {'mode': 'linear'}),
    ('robust_saturation', 'robust', {'mode': 'saturation'}),
    ('pid', 'pid', {}),
    ('fopid', 'fopid', {'memory': 10.0}),
    ('fopid_exact', 'fopid', {'memory': 10.0, 'gl_form': 'exact'}),
    ('adaptive_optimal', 'adaptive_optimal', {}),
)


def bench_latency(args, results, samples):
    from cyl_control.controllers import make_controller

    scenario = paper_scenario(args.duration)
    runs = {name: [] for name, _, _ in LATENCY_CASES} | {'plant_step': []}
    for r in range(args.repeats):
        for name, controller_name, overrides in LATENCY_CASES:
            controller = make_controller(controller_name, scenario, **overrides)
            compute_ns, step_ns = timed_loop(
                scenario, controller, time_plant=name == 'robust_linear'
            )
            runs[name].append(np.percentile(compute_ns, [50, 99]) / 1e3)
            if step_ns is not None:
                runs['plant_step'].append(np.percentile(step_ns, [50, 99]) / 1e3)
        say(
            f'latency {r + 1}/{args.repeats}: '
            + ', '.join(f'{n} {v[-1][0]:.0f}/{v[-1][1]:.0f}' for n, v in runs.items())
            + ' us (p50/p99)'
        )
    results['latency_us'] = {
        name: {'p50': median(v[0] for v in values), 'p99': median(v[1] for v in values)}
        for name, values in runs.items()
    }
    results['details']['latency'] = {
        'runs': f'{scenario.duration:g} s paper runs ({scenario.num_ticks + 1} calls each), the '
                'offline tick sequence; plant_step timed in the robust_linear run; fopid '
                '(fast GL form) and fopid_exact (the exact sum) with memory = 10 s'
    }
    samples['latency_us'] = {name: [v.tolist() for v in values] for name, values in runs.items()}


# ---------------------------------------------------------------------------------------------------
# batch


def bench_batch(args, results, samples):
    from cyl_control.batch import DEFAULT_CHUNK, Instance, run_batch, sample
    from cyl_control.controllers import make_controller
    from cyl_control.engine import run_offline
    from cyl_sim.scenario import load_scenario

    scenario = paper_scenario(args.batch_duration)
    instances = sample(args.batch_size, (0.8, 1.2), seed=0, mode=('linear',))
    throughput = {1: [], 2: []}
    for r in range(args.repeats):
        for workers in (1, 2):
            result = run_batch(scenario, instances, workers=workers)
            throughput[workers].append(result.plant_steps_per_s)
            say(
                f'batch {r + 1}/{args.repeats}: {len(instances)} instances x '
                f'{scenario.num_ticks} ticks, {workers} process(es): {result.wall_time:.2f} s, '
                f'{throughput[workers][-1]:.3g} steps/s'
            )
    single, double = median(throughput[1]), median(throughput[2])
    results['batch_plant_steps_per_s'] = max(single, double)
    # deviation from the offline engine, a few instances of different masses, gains and modes
    check = [
        Instance(1.0, 'robust', {'mode': 'sign', 'k': 1.0, 'c': 10.0}),
        Instance(1.3, 'robust', {'mode': 'linear', 'k': 2.0, 'c': 15.0}),
        Instance(0.8, 'robust', {'mode': 'saturation', 'k': 0.5, 'c': 12.0}),
        Instance(1.1, 'pid', {}),
    ]
    short = paper_scenario(2.0)
    batch = run_batch(short, check, record=True)
    deviation = 0.0
    for index, instance in enumerate(check):
        own = load_scenario(short.config | instance.scenario_overrides())
        alone = run_offline(own, make_controller(instance.controller, own, **instance.params))
        mine = batch.record.instance(index)
        deviation = max(
            deviation,
            *(
                float(np.max(np.abs(getattr(mine, n) - getattr(alone, n))))
                for n in ('q', 'dq', 'tau')
            ),
        )
    results['details']['batch'] = {
        'instances': len(instances),
        'ticks': scenario.num_ticks,
        'scenario': f'paper, {scenario.duration:g} s',
        'controller': 'robust linear, mass scales uniform in [0.8, 1.2]',
        'chunk': DEFAULT_CHUNK,
        'steps_per_s_one_process': single,
        'steps_per_s_two_processes': double,
        'max_deviation_from_offline_engine': deviation,
        'deviation_check': '4 instances (sign, linear, saturation, pid; masses 0.8-1.3), 2 s: '
                           'max |q, dq, tau|',
    }
    samples['batch_plant_steps_per_s'] = {
        'one_process': throughput[1],
        'two_processes': throughput[2],
    }


#: distributions of the bench's varied study, drawn per sample besides the mass scale
VARIED_DISTRIBUTIONS = {
    'disturbances.viscous.coefficients[0]': {'uniform': [0.0, 2.0]},
    'disturbances.external.amplitude[0]': {'normal': [10.0, 3.0]},
    'trajectory.frequency': {'uniform': [0.5, 2.0]},
}


_START = None  # a pool process's barrier (set by its initializer)


def _share_start(barrier) -> None:
    global _START
    _START = barrier


def _timed_task(base_config, task, together: bool) -> float:
    """
    Return the wall time of ``study.run_task`` on ``task`` in this pool process [s].

    ``together``: start with the other process, each taking one task (the barrier holds the first
    until the second arrives).
    """
    from cyl_control.study import run_task

    if together:
        _START.wait()
    started = time.perf_counter()
    run_task(base_config, task)
    return time.perf_counter() - started


def host_capacity(pool, base_config, task, rounds: int = 3) -> float:
    """
    Return how many processes' worth of work the CPUs give two processes at once.

    Each round runs ``task`` once alone in one of ``pool``'s two processes, then once in each at
    the same time: the sum of the two processes' speeds over the speed alone; the median of
    ``rounds`` rounds. 2.0 on two free cores; less when the cores share a physical core or the
    host takes their time. No study on two workers can scale beyond it.
    """
    ratios = []
    for _ in range(rounds):
        alone = pool.submit(_timed_task, base_config, task, False).result()
        together = [f.result() for f in [pool.submit(_timed_task, base_config, task, True)
                                         for _ in range(2)]]
        ratios.append(sum(alone / seconds for seconds in together))
    return median(ratios)


def bench_study(args, results, samples):
    from concurrent.futures import ProcessPoolExecutor
    import multiprocessing

    from cyl_control.study import make_spec, run_task, Task
    from cyl_control.study_cluster import run_study, study_client

    data = {
        'name': 'bench',
        'samples': args.study_samples,
        'chunk': 16,  # 8 batch tasks of 16 samples x 7 controllers
        'set': {'duration': args.batch_duration},
        'distributions': {'true_mass_scale': {'uniform': [0.6, 1.8]}},
    }
    spec = make_spec(data)
    tasks = spec.tasks()
    warm = make_spec(data | {'samples': 2, 'set': {'duration': 0.01}, 'batch_min': 1})
    throughput, stolen, capacity = {1: [], 2: []}, {1: [], 2: []}, []
    probe = tasks[0]
    spawn = multiprocessing.get_context('spawn')
    pool = ProcessPoolExecutor(2, spawn, initializer=_share_start, initargs=(spawn.Barrier(2),))
    # both clusters up at once and their runs alternated: the host's speed drifts over minutes
    with pool, study_client(workers=1) as one_worker, study_client(workers=2) as two_workers:
        clients = {1: one_worker, 2: two_workers}
        for client in clients.values():
            run_study(warm, warm.tasks(), client)  # the workers' imports, first calls
        host_capacity(pool, spec.base_config, probe, 1)  # both processes' imports, first calls
        for r in range(args.repeats):
            capacity.append(host_capacity(pool, spec.base_config, probe))
            say(f'study {r + 1}/{args.repeats}: two processes at once get '
                f'{capacity[-1]:.2f}x the work of one from the CPUs')
            for workers, client in clients.items():
                steal = psutil.cpu_times().steal
                started = time.perf_counter()
                rows = run_study(spec, tasks, client)
                wall = time.perf_counter() - started
                throughput[workers].append(len(rows) / wall)
                stolen[workers].append((psutil.cpu_times().steal - steal) / (wall * CPUS))
                say(f'study {r + 1}/{args.repeats}, {workers} worker(s): {len(rows)} runs of '
                    f'{args.batch_duration:g} s, {throughput[workers][-1]:.3g} runs/s (the host '
                    f'took {stolen[workers][-1]:.0%} of the CPUs meanwhile)')
    batch_task = next(t for t in tasks if t.engine == 'batch')
    varied = make_spec(data | {'distributions': data['distributions'] | VARIED_DISTRIBUTIONS})
    varied_task = next(t for t in varied.tasks() if t.engine == 'batch')
    alone = [Task('offline', (sample,), (entry,))
             for sample in batch_task.samples for entry in batch_task.controllers]
    in_task = {'batch': [], 'offline': [], 'varied_batch': []}
    for r in range(args.repeats):
        for engine, work, base in (('batch', [batch_task], spec), ('offline', alone, spec),
                                   ('varied_batch', [varied_task], varied)):
            started = time.perf_counter()
            for task in work:
                run_task(base.base_config, task)
            in_task[engine].append(sum(t.runs for t in work) / (time.perf_counter() - started))
        say(f'study task {r + 1}/{args.repeats}: {batch_task.runs} runs, batch engine '
            f'{in_task["batch"][-1]:.3g} runs/s (varied scenarios '
            f'{in_task["varied_batch"][-1]:.3g}), offline {in_task["offline"][-1]:.3g} runs/s')
    one, two = median(throughput[1]), median(throughput[2])
    results['study_runs_per_s_1_worker'] = one
    results['study_runs_per_s_2_workers'] = two
    results['study_speedup_2_workers'] = two / one
    results['study_steal_fraction_2_workers'] = median(stolen[2])
    results['study_host_capacity_2_processes'] = median(capacity)
    results['study_speedup_of_host_capacity'] = median(
        (b / a) / c for a, b, c in zip(throughput[1], throughput[2], capacity))
    results['study_batch_task_runs_per_s'] = median(in_task['batch'])
    results['study_offline_task_runs_per_s'] = median(in_task['offline'])
    results['study_varied_batch_task_runs_per_s'] = median(in_task['varied_batch'])
    results['details']['study'] = {
        'spec': data,
        'controllers': [c.label for c in spec.controllers],
        'tasks': {engine: sum(t.engine == engine for t in tasks)
                  for engine in ('batch', 'offline')},
        'runs': spec.runs,
        'batch_task_runs': batch_task.runs,
        'varied_distributions': VARIED_DISTRIBUTIONS,
    }
    samples['study_runs_per_s'] = {'1_worker': throughput[1], '2_workers': throughput[2]}
    samples['study_steal_fraction'] = {'1_worker': stolen[1], '2_workers': stolen[2]}
    samples['study_host_capacity_2_processes'] = capacity
    samples['study_task_runs_per_s'] = in_task


# ------------------------------------------------------------------------------------------------
# pingpong


def pingpong(kind: str, roundtrips: int, domain: int) -> float:
    """
    Round trips per second of a JointState between two nodes of one process on one executor.

    ``kind``: ``single_threaded`` or ``events`` (typed messages on that executor), or ``raw``
    (EventsExecutor, raw subscriptions republishing the bytes they take: the ceiling of a graph
    that never builds a message).
    """
    from cyl_msgs_util.conversions import joint_state_msg
    from cyl_msgs_util import qos
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental.events_executor import EventsExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    context = Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        ping, pong = Node('ping', context=context), Node('pong', context=context)
        to_pong = ping.create_publisher(JointState, '/bench/ping', qos.CONTROL_QOS)
        to_ping = pong.create_publisher(JointState, '/bench/pong', qos.CONTROL_QOS)
        count = [0]

        def on_pong(msg):
            count[0] += 1
            if count[0] < roundtrips:
                to_pong.publish(msg)

        raw = kind == 'raw'
        pong.create_subscription(
            JointState, '/bench/ping', to_ping.publish, qos.CONTROL_QOS, raw=raw
        )
        ping.create_subscription(JointState, '/bench/pong', on_pong, qos.CONTROL_QOS, raw=raw)
        executor = (SingleThreadedExecutor if kind == 'single_threaded' else EventsExecutor)(
            context=context
        )
        executor.add_node(ping)
        executor.add_node(pong)
        deadline = time.monotonic() + 20
        while to_pong.get_subscription_count() == 0 or to_ping.get_subscription_count() == 0:
            executor.spin_once(timeout_sec=0.01)
            if time.monotonic() > deadline:
                raise TimeoutError('ping-pong discovery')
        started = time.perf_counter()
        to_pong.publish(joint_state_msg(0, [0.1, 0.3, 0.2], [0.0, 0.0, 0.0], [1.0, 2.0, 3.0]))
        while count[0] < roundtrips:
            executor.spin_once(timeout_sec=1.0)
            if time.monotonic() > deadline + 60:
                raise TimeoutError('ping-pong stalled')
        rate = roundtrips / (time.perf_counter() - started)
        executor.shutdown()
        ping.destroy_node()
        pong.destroy_node()
        return rate
    finally:
        context.try_shutdown()


def pingpong_across_processes(kind: str, roundtrips: int, domain: int) -> float:
    """
    Round trips per second of a JointState between this process and ``bench/pong.py``.

    ``kind``: ``typed`` or ``raw`` at both ends (EventsExecutor). The first round trips, resent
    until the far end answers, warm the link up and are not timed.
    """
    from cyl_msgs_util.conversions import joint_state_msg
    from cyl_msgs_util import qos
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental.events_executor import EventsExecutor
    from rclpy.node import Node
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    log = tempfile.TemporaryFile('w+')
    pong = subprocess.Popen(
        [sys.executable, str(BENCH / 'pong.py'), str(domain), kind],
        env=env, stdout=log, stderr=subprocess.STDOUT,
    )
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        ping = Node('ping', context=context)
        to_pong = ping.create_publisher(JointState, '/bench/ping', qos.CONTROL_QOS)
        count = [0]
        message = joint_state_msg(0, [0.1, 0.3, 0.2], [0.0, 0.0, 0.0], [1.0, 2.0, 3.0])
        if kind == 'raw':
            message = serialize_message(message)

        def on_pong(echoed):
            count[0] += 1
            to_pong.publish(echoed)

        ping.create_subscription(
            JointState, '/bench/pong', on_pong, qos.CONTROL_QOS, raw=kind == 'raw'
        )
        executor = EventsExecutor(context=context)
        executor.add_node(ping)
        deadline = time.monotonic() + 60
        while count[0] < 100:  # discovery both ways, then 100 untimed round trips
            if count[0] == 0:
                to_pong.publish(message)
            executor.spin_once(timeout_sec=0.2)
            if time.monotonic() > deadline or pong.poll() is not None:
                log.seek(0)
                raise TimeoutError(f'cross-process ping-pong: no echo ({log.read()[-500:]})')
        started, first = time.perf_counter(), count[0]
        while count[0] < first + roundtrips:
            executor.spin_once(timeout_sec=1.0)
            if time.monotonic() > deadline + 60:
                raise TimeoutError('cross-process ping-pong stalled')
        rate = (count[0] - first) / (time.perf_counter() - started)
        executor.shutdown()
        ping.destroy_node()
        return rate
    finally:
        context.try_shutdown()
        pong.send_signal(signal.SIGINT)
        wait_or_kill(pong)
        log.close()


def bench_pingpong(args, results, samples, domains):
    rates = {'single_threaded': [], 'events': [], 'raw': [], 'processes_typed': [],
             'processes_raw': []}
    for r in range(args.repeats):
        for kind in ('single_threaded', 'events', 'raw'):
            rates[kind].append(pingpong(kind, args.roundtrips, domains.take()))
        for kind in ('typed', 'raw'):
            rates[f'processes_{kind}'].append(
                pingpong_across_processes(kind, args.roundtrips, domains.take())
            )
        say(
            f'pingpong {r + 1}/{args.repeats}: ' + ', '.join(
                f'{kind} {values[-1]:.0f}/s' for kind, values in rates.items()
            )
        )
    for kind, values in rates.items():
        results[f'pingpong_roundtrips_per_s_{kind}'] = median(values)
        samples[f'pingpong_roundtrips_per_s_{kind}'] = values
    results['details']['pingpong'] = {
        'roundtrips_per_run': args.roundtrips,
        'qos': 'CONTROL_QOS (reliable, keep last 100)',
        'message': 'sensor_msgs/JointState, 3 joints',
    }


# ---------------------------------------------------------------------------------------------------
# refusal of another run's messages


def refusal_rate(domain: int, messages: int, batch: int = 500) -> dict:
    """
    Return the messages of another run a composed graph refuses per second, per topic.

    A node of the graph's process publishes ``messages`` commands (then states) of another run in
    batches of ``batch`` (within the subscriptions' 1000-deep histories); only the spinning that
    takes and refuses them is timed: the plant and the collector take each command, the controller,
    the trajectory and the collector each state.
    """
    from cyl_control.graph import Graph
    from cyl_msgs_util import qos
    from cyl_msgs_util.conversions import joint_state_msg
    from sensor_msgs.msg import JointState

    rates = {}
    with Graph(paper_scenario(2.0), 'pid', domain_id=domain) as graph:
        node = graph.collector
        topics = {
            qos.JOINT_COMMANDS: (
                joint_state_msg(0, effort=[1.0, 2.0, 3.0], run_id='intruder'),
                lambda: graph.plant.stepper.gate.refused['foreign_run'],
            ),
            qos.JOINT_STATES: (
                joint_state_msg(0, [0.1, 0.3, 0.2], [0.0] * 3, run_id='intruder'),
                lambda: graph.controller.refused[qos.JOINT_STATES],
            ),
        }
        for topic, (msg, refused) in topics.items():
            publisher = node.create_publisher(JointState, topic, qos.CONTROL_QOS)
            deadline = time.monotonic() + 30
            while publisher.get_subscription_count() < 2:
                graph.executor.spin_once(timeout_sec=0.01)
                if time.monotonic() > deadline:
                    raise TimeoutError(f'refusal bench: no subscriber on {topic}')
            spun = 0.0
            for done in range(batch, messages + 1, batch):
                for _ in range(batch):
                    publisher.publish(msg)
                started = time.perf_counter()
                while refused() < done:
                    graph.executor.spin_once(timeout_sec=1.0)
                    if time.perf_counter() - started > 60:
                        raise TimeoutError(f'refusal bench: {refused()} of {done} refused')
                spun += time.perf_counter() - started
            rates[topic] = refused() / spun
    return rates


def bench_refusal(args, results, samples, domains):
    rates = {}
    for r in range(args.repeats):
        for topic, rate in refusal_rate(domains.take(), args.recorder_messages).items():
            rates.setdefault(topic, []).append(rate)
        say(f'refusal {r + 1}/{args.repeats}: ' + ', '.join(
            f'{topic} {values[-1]:.0f}/s' for topic, values in rates.items()))
    for topic, values in rates.items():
        key = f'foreign_refused_per_s_{topic.strip("/")}'
        results[key], samples[key] = median(values), values
    results['details']['refusal'] = {
        'what': 'messages of another run refused per second of executor time by a composed '
        'graph (plant, trajectory, controller, collector); publishing not timed',
    }


# ---------------------------------------------------------------------------------------------------
# graph


def graph_run(scenario, domain: int, bag: Path | None = None, compression: str = 'zstd'):
    """
    Time one composed run through ``Graph.run`` and return its wall time and record.

    Returns (wall seconds from the plant's first state to its last, the collected record or None).
    The run is composed the way the workbench runs it: with the recorder as
    ``pipeline.run_spec_recorded`` builds the graph (without the collector where ``Graph`` offers
    that), else with the collector.
    """
    import inspect

    from cyl_control.graph import Graph
    from cyl_control.pipeline import recorder_factory

    options = {}
    if bag is not None:
        options['extra_nodes'] = [recorder_factory(bag, compression)]
        if 'collect' in inspect.signature(Graph).parameters:
            options['collect'] = False
    with Graph(scenario, 'robust', {'mode': 'linear'}, domain_id=domain, **options) as graph:
        plant, marks = graph.plant, {}
        start = plant.start

        def timed_start():
            marks['start'] = time.monotonic()
            start()

        plant.start = timed_start
        record = graph.run(timeout=600)
        wall = (
            plant.stepper.last_progress - marks['start']
        )  # last_progress: when the plant published its last state
    return wall, record


def bench_graph(args, results, samples, domains):
    scenario = paper_scenario(args.duration)
    rtf = {'composed': [], 'composed_recorder': []}
    bytes_per_sim_s = {'zstd': [], 'lz4': [], 'none': []}
    rtf_by_compression = {'lz4': [], 'none': []}
    deviation = None
    with tempfile.TemporaryDirectory(prefix='cyl-bench-') as tmp:
        for r in range(args.repeats):
            wall, record = graph_run(scenario, domains.take())
            rtf['composed'].append(scenario.duration / wall)
            offline = results.get('_offline_record')
            if (
                deviation is None
                and offline is not None
                and record is not None
                and len(offline.q) == len(record.q)
            ):
                deviation = float(
                    max(
                        np.max(np.abs(record.q - offline.q)),
                        np.max(np.abs(record.tau - offline.tau)),
                    )
                )
            bag = Path(tmp) / f'zstd_{r}'
            wall, _ = graph_run(scenario, domains.take(), bag, 'zstd')
            rtf['composed_recorder'].append(scenario.duration / wall)
            bytes_per_sim_s['zstd'].append(directory_bytes(bag) / scenario.duration)
            say(
                f'graph {r + 1}/{args.repeats}: composed rtf {rtf["composed"][-1]:.2f}, with '
                f'recorder {rtf["composed_recorder"][-1]:.2f}'
            )
        for compression in ('lz4', 'none'):
            bag = Path(tmp) / compression
            wall, _ = graph_run(scenario, domains.take(), bag, compression)
            rtf_by_compression[compression].append(scenario.duration / wall)
            bytes_per_sim_s[compression].append(directory_bytes(bag) / scenario.duration)
            say(
                f'graph with recorder ({compression}): rtf {scenario.duration / wall:.2f}, '
                f'{bytes_per_sim_s[compression][-1] / 1e3:.0f} kB per simulated s'
            )
    results['graph_rtf_composed'] = median(rtf['composed'])
    results['graph_rtf_composed_recorder'] = median(rtf['composed_recorder'])
    results['_bytes_per_sim_s'] = {c: median(v) for c, v in bytes_per_sim_s.items()}
    steps = results['graph_rtf_composed'] / scenario.period
    results['details']['graph'] = {
        'scenario': f'paper, {scenario.duration:g} s, lockstep, {1 / scenario.period:g} Hz, '
                    'robust linear',
        'runner': 'cyl_control.graph.Graph.run (EventsExecutor), timed from plant.start() to the '
                  'plant publishing its last state; with the recorder built as '
                  'pipeline.run_spec_recorded builds it',
        'composed_steps_per_s': steps,
        'composed_recorder_steps_per_s': results['graph_rtf_composed_recorder'] / scenario.period,
        'recorder_rtf_lz4': median(rtf_by_compression['lz4']),
        'recorder_rtf_none': median(rtf_by_compression['none']),
        'max_deviation_from_offline_engine': deviation,
    }
    for kind, key in (('events', 'pingpong'), ('raw', 'raw_pingpong')):
        if f'pingpong_roundtrips_per_s_{kind}' in results:
            results[f'graph_steps_fraction_of_{key}'] = (
                steps / results[f'pingpong_roundtrips_per_s_{kind}']
            )
    samples['graph_rtf_composed'], samples['graph_rtf_composed_recorder'] = (
        rtf['composed'],
        rtf['composed_recorder'],
    )
    samples['bytes_per_sim_s'] = bytes_per_sim_s


# -------------------------------------------------------------------------------------------
# bridge


def bench_bridge(args, results, samples, domains):
    """
    Measure the composed graph's real-time factor beside an idle foxglove_bridge and without.

    The bridge (``cyl_control.processes.foxglove_bridge``, any free port) serves the run's domain;
    with no client it subscribes nothing, so the ratio should be 1 but for the machine's noise.
    Runs with and without alternate.
    """
    from cyl_control.processes import foxglove_bridge

    scenario = paper_scenario(args.duration)
    rtf = {'idle_bridge': [], 'alone': []}
    with tempfile.TemporaryDirectory(prefix='cyl-bench-') as tmp:
        for r in range(args.repeats):
            domain = domains.take()
            rtf['alone'].append(scenario.duration / graph_run(scenario, domain)[0])
            os.environ['ROS_DOMAIN_ID'] = str(domain)
            try:
                with foxglove_bridge(0, Path(tmp) / f'bridge_{r}.log'):
                    time.sleep(2.0)  # the bridge has discovered the domain's topics
                    rtf['idle_bridge'].append(scenario.duration / graph_run(scenario, domain)[0])
            finally:
                del os.environ['ROS_DOMAIN_ID']
            say(f'bridge {r + 1}/{args.repeats}: alone {rtf["alone"][-1]:.1f}x, idle bridge '
                f'{rtf["idle_bridge"][-1]:.1f}x')
    results['graph_rtf_idle_bridge_ratio'] = median(rtf['idle_bridge']) / median(rtf['alone'])
    samples['graph_rtf_idle_bridge'], samples['graph_rtf_alone'] = (
        rtf['idle_bridge'], rtf['alone'])


# -------------------------------------------------------------------------------------------
# multiprocess


def multiprocess_run(scenario, domain: int, tmp: Path, timeout: float = 300.0) -> dict:
    """
    Execute one lockstep run as three ``ros2 run`` processes.

    An observer here takes the receive time of each state.
    """
    from cyl_msgs_util import qos
    from cyl_msgs_util.interface import header_of
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental.events_executor import EventsExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    params = tmp / f'params_{domain}.yaml'
    params.write_text(
        f'/**:\n  ros__parameters:\n    scenario: paper\n    duration: {scenario.duration}\n'
    )
    env = os.environ | {
        'ROS_DOMAIN_ID': str(domain),
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
        'PYTHONUNBUFFERED': '1',
    }
    ros2 = str(VENV_BIN / 'ros2')
    commands = {
        'robust_controller': [
            ros2,
            'run',
            'cyl_control',
            'robust_controller',
            '--ros-args',
            '--params-file',
            str(params),
            '-p',
            'robust.mode:=linear',
        ],
        'trajectory': [
            ros2,
            'run',
            'cyl_sim',
            'trajectory',
            '--ros-args',
            '--params-file',
            str(params),
        ],
        'plant': [
            ros2,
            'run',
            'cyl_sim',
            'plant',
            '--ros-args',
            '--params-file',
            str(params),
            '-p',
            'wait_for_subscribers:=3',  # controller, trajectory, this observer: sees every state
        ],
    }
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    processes, logs = {}, {}
    received = {}  # stamp -> first receive time [perf_counter s]
    try:
        observer = Node('bench_observer', context=context)

        def on_state(serialized):
            received.setdefault(header_of(serialized)[0], time.perf_counter())

        observer.create_subscription(
            JointState, qos.JOINT_STATES, on_state, qos.CONTROL_QOS, raw=True
        )
        executor = EventsExecutor(context=context)
        executor.add_node(observer)
        for name, command in commands.items():
            logs[name] = open(tmp / f'{name}_{domain}.log', 'w+')
            processes[name] = subprocess.Popen(
                command, env=env, stdout=logs[name], stderr=subprocess.STDOUT, cwd=tmp
            )
        deadline = time.monotonic() + timeout
        last = scenario.num_ticks * scenario.period_ns
        timed_out = False
        while processes['plant'].poll() is None or last not in received:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                timed_out = True
                break
            if processes['plant'].poll() is not None and last not in received:
                for _ in range(40):
                    executor.spin_once(timeout_sec=0.05)
                break
        executor.shutdown()
        observer.destroy_node()
    finally:
        for name, process in processes.items():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in processes.values():
            wait_or_kill(process)
        context.try_shutdown()
    texts = {name: (log.seek(0), log.read())[1] for name, log in logs.items()}
    for log in logs.values():
        log.close()
    if timed_out:
        tails = ''.join(f'\n--- {name}:\n' + '\n'.join(text.splitlines()[-5:])
                        for name, text in texts.items())
        raise TimeoutError(f'multiprocess run did not finish within {timeout:g} s '
                           f'({len(received)} states observed); the last log lines:{tails}')
    plant_log = texts['plant']
    if processes['plant'].returncode != 0 or 'run complete' not in plant_log:
        raise RuntimeError(
            f'plant process failed (status {processes["plant"].returncode}):\n{plant_log[-2000:]}'
        )
    first, last_stamp = scenario.period_ns, scenario.num_ticks * scenario.period_ns
    if first not in received or last_stamp not in received:
        raise RuntimeError(
            f'observer missed the first or last state ({len(received)} states seen)'
        )
    wall = received[last_stamp] - received[first]
    return {'rtf': (last_stamp - first) / 1e9 / wall, 'states_observed': len(received)}


def bench_multiprocess(args, results, samples, domains):
    scenario = paper_scenario(args.duration)
    rtf, observed = [], []
    with tempfile.TemporaryDirectory(prefix='cyl-bench-mp-') as tmp:
        for r in range(args.repeats):
            run = multiprocess_run(scenario, domains.take(), Path(tmp))
            rtf.append(run['rtf'])
            observed.append(run['states_observed'])
            say(
                f'multiprocess {r + 1}/{args.repeats}: rtf {rtf[-1]:.2f} ({observed[-1]} states '
                'observed)'
            )
    results['graph_rtf_multiprocess'] = median(rtf)
    if 'pingpong_roundtrips_per_s_processes_raw' in results:
        results['graph_steps_fraction_of_raw_processes_pingpong'] = (
            results['graph_rtf_multiprocess'] / scenario.period
            / results['pingpong_roundtrips_per_s_processes_raw']
        )
    results['details']['multiprocess'] = {
        'processes': 'ros2 run cyl_sim plant (-p wait_for_subscribers:=3), cyl_sim trajectory, '
                     'cyl_control robust_controller (robust.mode linear); --params-file with '
                     'scenario paper and the duration',
        'timing': 'observer node in the bench process (raw subscription to /joint_states): '
                  'receive time of the state at t = 1 tick to that of the last state',
        'states_observed': observed,
    }
    samples['graph_rtf_multiprocess'] = rtf
    duration = 5.0 if args.quick else 60.0
    cli = [cli_run_rtf(duration, domains.take()) for _ in range(args.repeats)]
    say(f'cyl run --duration {duration:g}: rtf ' + ', '.join(f'{value:.2f}' for value in cli))
    results['cli_run_rtf'], samples['cli_run_rtf'] = median(cli), cli
    results['details']['cli_run'] = {
        'command': f'cyl run --controller robust --duration {duration:g} (composed graph, with '
                   'its collector and metrics)',
        'timing': 'wall time of the whole process, interpreter start-up and set-up included',
    }


def cli_run_rtf(duration: float, domain: int) -> float:
    """Return simulated s per wall s of a whole ``cyl run`` process through the graph."""
    env = os.environ | {'ROS_DOMAIN_ID': str(domain)}
    started = time.perf_counter()
    subprocess.run(
        [str(VENV_BIN / 'cyl'), 'run', '--controller', 'robust', '--duration', str(duration)],
        env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    return duration / (time.perf_counter() - started)


# ------------------------------------------------------------------------------------------------
# recorder


def recorder_throughput(
    serialized: list, compression: str, domain: int, bag: Path, burst: int = 500
) -> float:
    """
    Measure the messages per second a RecorderNode in the same process records.

    JointState messages (pre-serialised) are published in bursts of ``burst`` to the RecorderNode,
    each burst drained before the next; the bag is finalised inside the timing. Raises if a message
    was lost.
    """
    from cyl_msgs_util.bag_reader import read_bag
    from cyl_msgs_util import qos
    from cyl_msgs_util.recorder_node import RecorderNode
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental.events_executor import EventsExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    context = Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        recorder = RecorderNode(
            context=context,
            parameter_overrides=[
                Parameter('output', value=str(bag)),
                Parameter('compression', value=compression),
                Parameter('topics', value=[qos.JOINT_STATES]),
            ],
        )
        source = Node('bench_source', context=context)
        publisher = source.create_publisher(JointState, qos.JOINT_STATES, qos.CONTROL_QOS)
        executor = EventsExecutor(context=context)
        executor.add_node(recorder)
        executor.add_node(source)
        deadline = time.monotonic() + 20
        while publisher.get_subscription_count() == 0:
            executor.spin_once(timeout_sec=0.01)
            if time.monotonic() > deadline:
                raise TimeoutError('recorder discovery')
        counts = recorder.counts
        started = time.perf_counter()
        sent = 0
        while sent < len(serialized):
            for data in serialized[sent:sent + burst]:
                publisher.publish(data)
            sent = min(sent + burst, len(serialized))
            stall = time.monotonic() + 10
            while counts[qos.JOINT_STATES] < sent:
                executor.spin_once(timeout_sec=0.1)
                if time.monotonic() > stall:
                    raise RuntimeError(
                        f'recorder lost messages: {counts[qos.JOINT_STATES]} of {sent} received'
                    )
        recorder.close()
        rate = len(serialized) / (time.perf_counter() - started)
        executor.shutdown()
        source.destroy_node()
        recorder.destroy_node()
    finally:
        context.try_shutdown()
    stored = sum(1 for _ in read_bag(bag))
    if stored != len(serialized):
        raise RuntimeError(f'bag holds {stored} of {len(serialized)} messages')
    return rate


def bench_recorder(args, results, samples, domains):
    from cyl_control.controllers import make_controller
    from cyl_control.engine import run_offline
    from cyl_msgs_util.conversions import joint_state_msg
    from rclpy.serialization import serialize_message

    scenario = paper_scenario()
    record = run_offline(scenario, make_controller('robust', scenario, mode='linear'))
    # the states of a paper run, as the plant publishes them (effort = torque applied over the last
    # period)
    serialized = [
        serialize_message(
            joint_state_msg(
                k * scenario.period_ns,
                record.q[k],
                record.dq[k],
                record.tau[k - 1] if k else np.zeros(3),
            )
        )
        for k in range(min(args.recorder_messages, len(record.q)))
    ]
    rates = {c: [] for c in ('zstd', 'lz4', 'none')}
    with tempfile.TemporaryDirectory(prefix='cyl-bench-rec-') as tmp:
        for r in range(args.repeats):
            for compression in rates:
                bag = Path(tmp) / f'{compression}_{r}'
                rates[compression].append(
                    recorder_throughput(serialized, compression, domains.take(), bag)
                )
            say(
                f'recorder {r + 1}/{args.repeats}: '
                + ', '.join(f'{c} {v[-1]:.0f}/s' for c, v in rates.items())
            )
    bytes_per_sim_s = results.pop('_bytes_per_sim_s', {})
    results['recorder'] = {
        c: {'messages_per_s': median(v), 'bytes_per_sim_s': bytes_per_sim_s.get(c)}
        for c, v in rates.items()
    }
    results['details']['recorder'] = {
        'messages_per_s': f'{len(serialized)} /joint_states messages of a paper run, '
                          'pre-serialised, published in bursts of 500 to a RecorderNode in the '
                          'same process (CONTROL_QOS, reliable), each burst received before the '
                          'next; zero loss checked by the counts and the bag; timed up to the '
                          'finalised bag',
        'bytes_per_sim_s': 'bag directory size / simulated s of the composed-graph runs with the '
                           'recorder (/joint_states, /joint_commands, /desired, /clock)',
    }
    samples['recorder_messages_per_s'] = rates


# -------------------------------------------------------------------------------------------------
# reports


def flat_rows(results: dict) -> list:
    """(key, value) for every figure, nested ones as dotted keys."""
    rows = []
    order = [
        'graph_rtf_composed_recorder',
        'graph_rtf_composed',
        'graph_rtf_multiprocess',
        'cli_run_rtf',
        'graph_rtf_idle_bridge_ratio',
        'pingpong_roundtrips_per_s_single_threaded',
        'pingpong_roundtrips_per_s_events',
        'pingpong_roundtrips_per_s_raw',
        'pingpong_roundtrips_per_s_processes_typed',
        'pingpong_roundtrips_per_s_processes_raw',
        'graph_steps_fraction_of_pingpong',
        'graph_steps_fraction_of_raw_pingpong',
        'graph_steps_fraction_of_raw_processes_pingpong',
        'offline_rtf',
        'offline_vs_solve_ivp_speedup',
        'offline_max_error',
        'solve_ivp_max_error',
        'batch_plant_steps_per_s',
        'study_runs_per_s_1_worker',
        'study_runs_per_s_2_workers',
        'study_speedup_2_workers',
        'study_batch_task_runs_per_s',
        'study_offline_task_runs_per_s',
        'study_varied_batch_task_runs_per_s',
        'study_steal_fraction_2_workers',
        'study_host_capacity_2_processes',
        'study_speedup_of_host_capacity',
    ]
    for key in order:
        if key in results:
            rows.append((key, results[key]))
    for name, values in results.get('latency_us', {}).items():
        for stat, value in values.items():
            rows.append((f'latency_us.{name}.{stat}', value))
    for compression, values in results.get('recorder', {}).items():
        for stat, value in values.items():
            rows.append((f'recorder.{compression}.{stat}', value))
    return rows


def format_value(value) -> str:
    if value is None:
        return '-'
    if isinstance(value, float):
        if value != 0 and (abs(value) >= 1e5 or abs(value) < 1e-2):
            return f'{value:.3g}'
        return f'{value:.3g}' if abs(value) < 10 else f'{value:,.1f}'
    return str(value)


def target_text(key: str) -> str:
    """Return the target of ``key`` as text ('-' without one)."""
    if key not in TARGETS:
        return '-'
    comparison, target = TARGETS[key]
    return f'{comparison} {format_value(target)}'


def target_met(key: str, value) -> bool:
    """Return whether ``value`` meets the target of ``key`` (which has one)."""
    comparison, target = TARGETS[key]
    return value is not None and (value >= target if comparison == '>=' else value <= target)


def write_markdown(results: dict, path: Path) -> None:
    meta = results['meta']
    lines = [
        '# Benchmark results',
        '',
        f'Generated by `bench/run.py` on {meta["date"]} ({meta["cpu"]}, {meta["cores"]} cores, '
        f'Python {meta["python"]}, numpy {meta["numpy"]}, commit {meta["commit"]}); '
        f'{meta["repeats"]} repeats, each figure the median, every ratio from figures of this '
        f'run; total {meta["elapsed_s"]:.0f} s.',
        '',
        '| key | value | target | met |',
        '| --- | ---: | ---: | :---: |',
    ]
    rows = flat_rows(results)
    for key, value in rows:
        met = '-' if key not in TARGETS else ('met' if target_met(key, value) else 'not met')
        lines.append(f'| `{key}` | {format_value(value)} | {target_text(key)} | {met} |')
    for key in TARGETS.keys() - {key for key, value in rows if value is not None}:
        lines.append(f'| `{key}` | not measured | {target_text(key)} | not met |')
    if results.get('errors'):
        lines += ['', '## Failed sections', '']
        lines += [f'- {section}: `{error}`' for section, error in results['errors'].items()]
    lines += ['', '## What each key measures', '']
    lines += [f'- `{key}`: {text}' for key, text in DESCRIPTIONS.items() if key in results]
    lines += [
        '- `latency_us.<name>.{p50,p99}`: percentiles of one call of `compute` (or `Plant.step`) '
        'over the calls of 10 s paper runs [us]',
        '- `recorder.<compression>.messages_per_s`: JointState messages per s recorded '
        'in-process with zero loss; `bytes_per_sim_s`: bag bytes per simulated second of a paper '
        'run through the graph',
        '',
    ]
    lines += [
        '## Details',
        '',
        '```json',
        json.dumps(results.get('details', {}), indent=1),
        '```',
        '',
    ]
    notes = BENCH / 'notes.md'
    if notes.exists():
        lines += [notes.read_text().rstrip(), '']
    path.write_text('\n'.join(lines))


def git_commit() -> str:
    """Return the short commit, with ' + uncommitted changes' when tracked files differ from it."""
    try:

        def git(*command):
            return subprocess.run(
                ['git', *command], cwd=ROOT, capture_output=True, text=True, timeout=10
            ).stdout.strip()

        commit = git('rev-parse', '--short', 'HEAD') or 'unknown'
        return commit + (
            ' + uncommitted changes'
            if git('status', '--porcelain', '--untracked-files=no')
            else ''
        )
    except (OSError, subprocess.SubprocessError):
        return 'unknown'


def cpu_name() -> str:
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeats', type=int, default=3, help='runs per figure (default: 3)')
    parser.add_argument(
        '--quick', action='store_true', help='short runs, one repeat: a smoke test, not figures'
    )
    parser.add_argument('--only', nargs='+', choices=SECTIONS, help='run these sections only')
    parser.add_argument(
        '--out', type=Path, default=BENCH, help='directory of results.json and results.md'
    )
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error('--repeats must be at least 1')
    args.duration = 2.0 if args.quick else None
    args.batch_duration = 0.2 if args.quick else 1.0
    args.batch_size = 4096 if args.quick else 16384
    args.study_samples = 32 if args.quick else 128
    args.roundtrips = 1000 if args.quick else 5000
    args.recorder_messages = 2000 if args.quick else 10001
    if args.quick:
        args.repeats = 1
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    sections = args.only or SECTIONS
    domains = Domains()
    results = {'meta': {}, 'details': {}}
    samples = {}
    say(
        f'bench: sections {", ".join(sections)}; {args.repeats} repeats'
        + (' (quick)' if args.quick else '')
    )
    runners = {
        'offline': lambda: bench_offline(args, results, samples),
        'latency': lambda: bench_latency(args, results, samples),
        'batch': lambda: bench_batch(args, results, samples),
        'study': lambda: bench_study(args, results, samples),
        'pingpong': lambda: bench_pingpong(args, results, samples, domains),
        'refusal': lambda: bench_refusal(args, results, samples, domains),
        'graph': lambda: bench_graph(args, results, samples, domains),
        'bridge': lambda: bench_bridge(args, results, samples, domains),
        'multiprocess': lambda: bench_multiprocess(args, results, samples, domains),
        'recorder': lambda: bench_recorder(args, results, samples, domains),
    }
    errors = {}
    for section in SECTIONS:
        if section not in sections:
            continue
        say(f'--- {section}')
        try:
            runners[section]()
        except Exception as error:  # noqa: BLE001 - one failing section must not lose the others
            errors[section] = f'{type(error).__name__}: {error}'
            say(f'{section} FAILED: {errors[section]}\n{traceback.format_exc()}')
    if errors:
        results['errors'] = errors
    results.pop('_offline_record', None)
    results.pop('_bytes_per_sim_s', None)
    import numpy

    results['meta'] = {
        'date': time.strftime('%Y-%m-%d %H:%M:%S %Z'),
        'cpu': cpu_name(),
        'cores': os.cpu_count(),
        'python': platform.python_version(),
        'numpy': numpy.__version__,
        'commit': git_commit(),
        'repeats': args.repeats,
        'quick': args.quick,
        'sections': list(sections),
        'elapsed_s': time.monotonic() - _T0,
        'load_average': os.getloadavg(),
    }
    results['samples'] = samples
    measured = dict(flat_rows(results))
    results['targets'] = {
        key: {'target': target_text(key), 'met': target_met(key, measured[key])}
        for key in TARGETS
        if measured.get(key) is not None
    }
    args.out.mkdir(parents=True, exist_ok=True)
    ordered = (
        {'meta': results.pop('meta')}
        | {k: v for k, v in results.items() if k not in ('details', 'samples')}
        | {'details': results['details'], 'samples': results['samples']}
    )
    (args.out / 'results.json').write_text(json.dumps(ordered, indent=1) + '\n')
    write_markdown(ordered, args.out / 'results.md')
    say(f'wrote {args.out / "results.json"} and {args.out / "results.md"}')
    for key, value in flat_rows(ordered):
        print(
            f'{key:<48} {format_value(value):>12}'
            + (
                f'   target {target_text(key)}: {"met" if target_met(key, value) else "not met"}'
                if key in TARGETS
                else ''
            )
        )
    for section, error in errors.items():
        print(f'section {section} failed: {error}')
    return 1 if errors else 0


if __name__ == '__main__':
    sys.exit(main())
