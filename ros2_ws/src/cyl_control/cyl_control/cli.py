"""
``cyl``: run, compare and analyse controllers of the cylindrical manipulator.

    cyl run --controller robust --mode sign --scenario paper --out out/run   (the ROS 2 graph)
    cyl run --offline --controller pid                                       (ROS-free engine)
    cyl run --processes --controller pid     (one OS process per node, recorded, read back)
    cyl run --live --controller pid          (the graph served to Foxglove on ws://127.0.0.1:8765)
    cyl paper --out out/paper    (the paper's series, recorded: bags, figures, metrics, report)
    cyl analyze out/paper/bags/* --out out/analysis
    cyl replay out/paper/bags/robust --rate 2
    cyl reindex bags/run1        (a killed recorder's bag: MCAP summary and metadata.yaml rebuilt)
    cyl study SPEC.yaml --out out/study   (Monte Carlo robustness study on Dask)

Every subcommand has --help. Bad input (unknown controller, scenario key, parameter value) prints
one line and exits with status 2; a run that fails (the plant leaves its workspace or its state
becomes non-finite, the graph stalls) prints one line and exits with status 1.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import sys
import tempfile

from cyl_sim.safety import RunFailed
from cyl_sim.scenario import parse_setting, ScenarioError, settings_overrides

from . import budget
from .controllers import CONTROLLERS
from .controllers.robust import MODES
from .engine import torque_limit_notice
from .experiments import format_table, PAPER_SERIES, run_spec_offline, RunSpec, write_metrics


EXIT_USAGE = 2
EXIT_RUN_FAILED = 1


def _parameter(text: str):
    name, sep, value = text.partition('=')
    if not sep or not name:
        raise argparse.ArgumentTypeError(f'expected NAME=VALUE, got {text!r}')
    try:
        return name, float(value)
    except ValueError:
        return name, value


def _setting(text: str):
    try:
        return parse_setting(text)
    except ScenarioError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def _add_common(parser):
    parser.add_argument(
        '--offline',
        action='store_true',
        help='run the ROS-free engine instead of the ROS 2 node graph',
    )
    parser.add_argument(
        '--duration', type=float, metavar='S', help='override the scenario duration [s]'
    )
    parser.add_argument('--out', type=Path, metavar='DIR', help='write DIR/metrics.json')


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='cyl', description=__doc__.split('\n\n')[0])
    commands = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')

    run = commands.add_parser(
        'run',
        help='one closed-loop run; prints its metrics',
        description='Run one controller on a scenario and print (and write) its metrics.',
    )
    run.add_argument('--controller', required=True, choices=list(CONTROLLERS))
    run.add_argument(
        '--mode', choices=MODES, help='robust controller switching mode (default: linear)'
    )
    run.add_argument(
        '--scenario',
        default='paper',
        metavar='paper|nominal|FILE.yaml',
        help='scenario name or YAML file merged over paper (default: paper)',
    )
    run.add_argument(
        '--processes',
        action='store_true',
        help='run the graph as one OS process per node, with the recorder (DIR/bag, DIR/logs '
        'with --out); prints the metrics read back from the bag',
    )
    run.add_argument(
        '--live',
        nargs='?',
        type=int,
        const=8765,
        metavar='PORT',
        help='serve the (composed) run to Foxglove with foxglove_bridge on 127.0.0.1:PORT '
        '(default 8765); the run starts once a client subscribes to /joint_states',
    )
    run.add_argument(
        '--param',
        type=_parameter,
        action='append',
        default=[],
        metavar='NAME=VALUE',
        help='override a controller parameter, e.g. --param k=2 (repeatable)',
    )
    run.add_argument(
        '--set',
        type=_setting,
        action='append',
        default=[],
        metavar='KEY=VALUE',
        help='override a scenario key (dotted, as in the scenario files), e.g. --set '
             'true_mass_scale=1.5 --set disturbances.external.amplitude=[5,5,5] (repeatable)',
    )
    _add_common(run)

    paper = commands.add_parser(
        'paper',
        help="the paper's whole series of runs: bags, figures, metrics.json, report.md",
        description="Run the paper's series (Figs. 1-10) through the ROS 2 graph with the "
                    'recorder, one bag per run in DIR/bags, and write DIR/metrics.json, '
                    'DIR/fig01..fig10_*.png and DIR/report.md from the bags; --offline uses the '
                    'engine (no bags). Prints the comparison table.',
    )
    _add_common(paper)
    paper.set_defaults(out=Path('out/paper'))

    analyze = commands.add_parser(
        'analyze',
        help='metrics and plots of recorded bags (no ROS needed)',
        description='Read bags, join state, desired and command by stamp, and write '
        'DIR/metrics.json and per-bag PNG plots.',
    )
    analyze.add_argument(
        'bags', nargs='+', type=Path, metavar='BAG', help='bag directory or .mcap file'
    )
    analyze.add_argument(
        '--out',
        type=Path,
        metavar='DIR',
        default=Path('out/analysis'),
        help='output directory (default: out/analysis)',
    )

    replay = commands.add_parser(
        'replay',
        help='republish a bag with its original timing (and /clock)',
        description='Republish a recorded bag on the ROS 2 graph with its original timing; its '
        '/clock drives nodes that use simulation time.',
    )
    replay.add_argument('bag', type=Path, metavar='BAG', help='bag directory or .mcap file')
    replay.add_argument('--rate', type=float, default=1.0, help='speed factor (default: 1)')
    replay.add_argument(
        '--topics', nargs='+', metavar='TOPIC', help='topics to replay (default: all)'
    )
    reindex = commands.add_parser(
        'reindex',
        help="rebuild a killed recorder's bag: MCAP summary, indexes and metadata.yaml",
        description='Rebuild the MCAP summary, indexes and metadata.yaml of a bag whose recorder '
        'was killed (as ros2 bag reindex does), from its complete chunks, so that any rosbag2 '
        'or MCAP reader reads it.',
    )
    reindex.add_argument('bag', type=Path, metavar='BAG', help='bag directory')
    sweep = commands.add_parser(
        'sweep',
        help='many robust-controller runs integrated together (batch engine); one metrics table',
        description='Run the robust controller on every combination of mode, k, c and true mass '
                    'scale at once (cyl_control.batch: vectorised over the instances, each equal '
                    'to its offline run) and print one metrics table; --out DIR writes '
                    'DIR/sweep.json = {"scenario": ..., "rows": [{mode, k, c, mass_scale, ..., '
                    'metrics}]}. Mass scales come from --mass-scale, or --samples N random ones '
                    "uniform in --mass-range (seeded by --seed), or else the scenario's "
                    'true_mass_scale.',
    )
    sweep.add_argument(
        '--scenario',
        default='paper',
        metavar='paper|nominal|FILE.yaml',
        help='scenario name or YAML file merged over paper (default: paper)',
    )
    sweep.add_argument(
        '--mode',
        nargs='+',
        choices=MODES,
        default=['linear'],
        metavar='M',
        help=f'switching mode(s): {", ".join(MODES)} (default: linear)',
    )
    sweep.add_argument(
        '--k', nargs='+', type=float, metavar='K', help='robust gain(s) k (default: 1)'
    )
    sweep.add_argument(
        '--c', nargs='+', type=float, metavar='C', help='sliding surface slope(s) c (default: 15)'
    )
    sweep.add_argument(
        '--mass-scale',
        nargs='+',
        type=float,
        metavar='S',
        help='true mass scale(s): J13, m2, m3 = S x nominal',
    )
    sweep.add_argument(
        '--samples', type=int, metavar='N', help='N random mass scales instead of --mass-scale'
    )
    sweep.add_argument(
        '--seed', type=int, default=0, metavar='SEED', help='seed of --samples (default: 0)'
    )
    sweep.add_argument(
        '--mass-range',
        nargs=2,
        type=float,
        default=[0.8, 1.2],
        metavar=('LOW', 'HIGH'),
        help='range of the --samples mass scales (default: 0.8 1.2)',
    )
    sweep.add_argument(
        '--duration', type=float, metavar='S', help='override the scenario duration [s]'
    )
    sweep.add_argument(
        '--workers',
        type=int,
        default=1,
        metavar='N',
        help='processes integrating chunks of the batch in parallel (default: 1)',
    )
    sweep.add_argument('--out', type=Path, metavar='DIR', help='write DIR/sweep.json')
    _add_study(commands)
    return parser


def _add_study(commands) -> None:
    study = commands.add_parser(
        'study',
        help='Monte Carlo robustness study of the controllers over random scenarios, on Dask',
        description='Run every controller on random samples of the scenario (distributions over '
                    'scenario keys, cyl_control.study) on Dask: an embedded LocalCluster (one '
                    'worker process per CPU by default) or --scheduler. Writes DIR/study.parquet '
                    'and DIR/study.csv (one row per sample and controller: the sampled values, '
                    'status, every metric, the cyl run command that repeats it), figures and '
                    "DIR/study.md. The flags override the spec file's fields; without a file "
                    'the mass scale is drawn uniformly from --mass-range. Ctrl-C stops the '
                    'workers and writes the finished rows to DIR/partial.csv only.',
    )
    study.add_argument('spec', nargs='?', type=Path, metavar='SPEC.yaml',
                       help='study spec (see examples/studies/)')
    study.add_argument('--out', type=Path, default=Path('out/study'), metavar='DIR',
                       help='output directory (default: out/study)')
    study.add_argument('--samples', type=int, metavar='N', help='number of samples')
    study.add_argument('--seed', type=int, metavar='SEED', help='seed of the samples')
    study.add_argument('--controllers', nargs='+', metavar='C',
                       help='controllers: NAME or NAME:MODE, or all (default: every registered '
                            'controller, robust in every mode)')
    study.add_argument('--mass-range', nargs=2, type=float, metavar=('LOW', 'HIGH'),
                       help='true mass scale uniform in [LOW, HIGH] (without a spec: 0.6 1.8)')
    study.add_argument('--scenario', metavar='paper|nominal|FILE.yaml',
                       help='base scenario (default: paper)')
    study.add_argument('--set', type=_setting, action='append', default=[], metavar='KEY=VALUE',
                       help='fix a scenario key in every sample (repeatable)')
    study.add_argument('--duration', type=float, metavar='S', help='run length [s]')
    study.add_argument('--error-threshold', type=float, metavar='E',
                       help='rms error bound of the robustness margin (default: 0.05)')
    study.add_argument('--chunk', type=int, metavar='N', help='samples per batch-engine task')
    study.add_argument('--workers', type=int, metavar='N',
                       help='LocalCluster worker processes (default: one per CPU)')
    study.add_argument('--scheduler', metavar='tcp://HOST:PORT',
                       help='run on this Dask scheduler instead of a LocalCluster')
    study.add_argument('--time-limit', type=float, metavar='S',
                       help='refuse, before it starts, a study estimated to take longer [s]')


def _scenario_overrides(args) -> dict:
    """Return the nested scenario overrides of ``--set`` and ``--duration`` (which wins)."""
    settings = list(getattr(args, 'set', []))
    if args.duration is not None:
        settings.append(('duration', args.duration))
    return settings_overrides(settings)


def _writable_out(out: Path | None) -> None:
    """
    Create the output directory ``out`` (None: no output) and check that a file can be written.

    Called before any work starts, so that an output that cannot be written is refused at once.
    """
    if out is None:
        return
    if out.exists() and not out.is_dir():
        raise ValueError(f'--out {out} is not a directory')
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as error:
        raise ValueError(f'cannot write to --out {out}: {error.strerror or error}') from None


def _check_before_work(specs, args) -> None:
    """Check every run against the budget and the --out directory, before the first run starts."""
    for spec in specs:
        budget.check_run(spec.build(_scenario_overrides(args))[0], args.offline)
    _writable_out(args.out)


def _run_rows(specs, args) -> list:
    if getattr(args, 'processes', False):
        from .processes import run_spec_processes

        def runner(spec, overrides):
            return run_spec_processes(spec, overrides, args.out)
    elif getattr(args, 'live', None) is not None:
        from .processes import run_spec_live

        def runner(spec, overrides):
            return run_spec_live(spec, overrides, args.live)
    elif not args.offline:
        from .graph import run_spec_graph

        runner = run_spec_graph
    else:
        runner = run_spec_offline
    _check_before_work(specs, args)
    rows = []
    for index, spec in enumerate(specs, 1):
        print(f'[{index}/{len(specs)}] {spec.name}', file=sys.stderr, flush=True)
        record, row = runner(spec, _scenario_overrides(args))
        notice = torque_limit_notice(spec.name, record)
        if notice is not None:
            print(notice, file=sys.stderr)
        rows.append(row)
    return rows


def _run(args) -> int:
    overrides = dict(args.param)
    if args.mode is not None:
        if args.controller != 'robust':
            raise ValueError('--mode applies to the robust controller only')
        overrides['mode'] = args.mode
    if sum((args.processes, args.offline, args.live is not None)) > 1:
        raise ValueError('--processes, --offline and --live exclude each other')
    specs = [RunSpec(args.controller, args.controller, args.scenario, overrides)]
    scenario_config = specs[0].build(_scenario_overrides(args))[0].config
    rows = _run_rows(specs, args)
    print(format_table(rows))
    if args.out is not None:
        print(f'wrote {write_metrics(args.out, scenario_config, rows)}')
    return 0


def _paper(args) -> int:
    from .pipeline import paper

    specs = list(PAPER_SERIES)
    _check_before_work(specs, args)  # a bad --duration, the budget, --out: before any run
    rows = paper(args.out, _scenario_overrides(args), specs, offline=args.offline)
    print(format_table(rows))
    print(
        f'wrote {args.out}/metrics.json, report.md and {len(list(args.out.glob("fig*.png")))} '
        'figures'
    )
    return 0


def _analyze(args) -> int:
    from .analysis import analyze_bag
    from .report import run_figures

    missing = [str(bag) for bag in args.bags if not bag.exists()]
    if missing:
        raise ValueError(f'no bag at {", ".join(missing)}')
    _writable_out(args.out)
    rows = []
    for bag in args.bags:
        record, row = analyze_bag(bag)
        rows.append(row)
        run_figures(record, args.out, row['name'])
    print(format_table(rows))
    print(f'wrote {write_metrics(args.out, {}, rows)} and {3 * len(rows)} plots')
    return 0


def _replay(args) -> int:
    from cyl_msgs_util.player_node import replay

    if not args.rate > 0:
        raise ValueError(f'--rate must be positive, got {args.rate}')
    counts = replay(args.bag, args.rate, args.topics)
    print(
        f'replayed {sum(counts.values())} messages: '
        f'{", ".join(f"{t} {n}" for t, n in counts.items())}'
    )
    return 0


def _reindex(args) -> int:
    from cyl_msgs_util.bag_reindex import reindex

    if not args.bag.exists():
        raise ValueError(f'no bag at {args.bag}')
    try:
        count = reindex(args.bag)
    except LookupError as error:  # a message type outside the Jazzy type store
        raise ValueError(f'{args.bag}: {error}') from None
    print(f'reindexed {args.bag}: {count} messages, metadata.yaml written')
    return 0


def _sweep(args) -> int:
    import json
    import time

    from cyl_sim.scenario import load_scenario

    from .batch import format_sweep_table, grid, run_batch, sample

    scenario = load_scenario(args.scenario)
    if args.duration is not None:
        scenario = load_scenario(scenario.config | {'duration': args.duration})
    k, c, mode = args.k or [None], args.c or [None], args.mode
    budget.check_workers(args.workers)
    if args.samples is not None:
        if args.mass_scale:
            raise ValueError('--samples and --mass-scale exclude each other')
        budget.check_sweep(args.samples * len(k) * len(c) * len(mode))
        instances = sample(args.samples, args.mass_range, args.seed, k, c, mode)
    else:
        if args.mass_range != [0.8, 1.2]:
            raise ValueError('--mass-range applies to --samples only')
        instances = grid(args.mass_scale or [None], k, c, mode)
        budget.check_sweep(len(instances))
    _writable_out(args.out)
    started, reported = time.perf_counter(), [-1]

    def progress(done, total):  # first called once the instances are validated
        percent = 100 * done // total
        if reported[0] < 0 or percent >= reported[0] + 10:
            reported[0] = percent
            print(
                f'sweep: {len(instances)} instances x {scenario.num_ticks} ticks of '
                f'{scenario.name}: {percent} %',
                file=sys.stderr,
                flush=True,
            )

    result = run_batch(scenario, instances, progress=progress, workers=args.workers)
    rows = result.rows()
    print(
        f'sweep: done in {time.perf_counter() - started:.1f} s ({result.plant_steps_per_s:.3g} '
        'plant steps/s)',
        file=sys.stderr,
        flush=True,
    )
    print(format_sweep_table(rows))
    if args.out is not None:
        path = args.out / 'sweep.json'
        path.write_text(json.dumps({'scenario': scenario.config, 'rows': rows}, indent=1) + '\n')
        print(f'wrote {path}')
    return 0


def _study_data(args) -> dict:
    """Return the study spec mapping: the spec file's, the flags over it."""
    from .study import read_spec

    data = read_spec(args.spec) if args.spec is not None else {}
    for field in ('samples', 'seed', 'controllers', 'scenario', 'error_threshold', 'chunk'):
        if getattr(args, field) is not None:
            data[field] = getattr(args, field)
    if args.controllers == ['all']:
        data['controllers'] = 'all'
    settings = dict(data.get('set') or {})
    settings.update(args.set)
    if args.duration is not None:
        settings['duration'] = args.duration
    data['set'] = settings
    mass_range = args.mass_range or (None if args.spec is not None else [0.6, 1.8])
    if mass_range is not None:
        data['distributions'] = dict(data.get('distributions') or {})
        data['distributions']['true_mass_scale'] = {'uniform': list(mass_range)}
    return data


def _study(args) -> int:
    import json
    import time

    from . import study_report
    from .study_cluster import estimate, Interrupted, Progress, run_study, study_client
    from .study_cluster import worker_count
    from .study import make_spec

    spec = make_spec(_study_data(args), args.spec)
    if args.scheduler is not None and args.workers is not None:
        raise ValueError('--workers applies to the embedded LocalCluster, not to --scheduler')
    if args.workers is not None:
        if args.workers < 1:
            raise ValueError(f'--workers must be positive, got {args.workers}')
        budget.check_workers(args.workers)
    _writable_out(args.out)
    for name in (*study_report.RESULT_FILES, study_report.PARTIAL_FILE):
        (args.out / name).unlink(missing_ok=True)  # nothing of an earlier study looks like this
    tasks = spec.tasks()

    def announce(workers: int):  # before any task: the time and memory it will take
        needs = estimate(spec, tasks, workers)
        print(needs.text(spec), file=sys.stderr, flush=True)
        budget.check(needs.memory, f'study {spec.name} ({spec.runs} runs on {workers} workers)')
        if args.time_limit is not None and needs.seconds > args.time_limit:
            raise ValueError(f'study {spec.name} needs about {needs.seconds:.0f} s, above '
                             f'--time-limit {args.time_limit:g} s')
        return needs

    if args.scheduler is None:  # refused before a cluster starts
        needs = announce(args.workers or os.cpu_count() or 1)
    with study_client(args.scheduler, args.workers) as client:
        workers = worker_count(client)
        if args.scheduler is not None:
            needs = announce(workers)
        started = time.perf_counter()
        try:
            rows = run_study(spec, tasks, client, Progress(tasks, needs.task_seconds))
        except Interrupted as interrupted:
            where = 'no run had finished'
            if interrupted.rows:
                where = f'in {args.out / study_report.PARTIAL_FILE}'
                study_report.write_table(interrupted.rows, args.out / study_report.PARTIAL_FILE)
            print(f'study interrupted: {len(interrupted.rows)} of {interrupted.total} runs '
                  f'done, {where} (no study table, figures or study.md)', file=sys.stderr)
            raise
        wall = time.perf_counter() - started
    for suffix in ('parquet', 'csv'):
        study_report.write_table(rows, args.out / f'study.{suffix}')
    (args.out / 'spec.json').write_text(json.dumps(_spec_record(spec), indent=1) + '\n')
    figures = study_report.study_figures(spec, rows, args.out)
    run_text = (f'{len(rows)} runs ({spec.samples} samples x {len(spec.controllers)} '
                f'controllers) on {workers} Dask worker{"s" * (workers != 1)} in {wall:.1f} s '
                f'({len(rows) / wall:.3g} runs/s).')
    study_report.write_study_md(args.out, spec, rows, figures, run_text)
    print(run_text)
    print('\n'.join(study_report.statements(spec, study_report.summary(spec, rows), rows)))
    print(f'repeat a row: {rows[0]["command"]}')
    print(f'wrote {args.out}/study.parquet, study.csv, study.md and {len(figures)} figures')
    return 0


def _spec_record(spec) -> dict:
    """Return the resolved spec as JSON-ready data (spec.json beside the table)."""
    return {
        'name': spec.name, 'scenario': spec.scenario, 'samples': spec.samples,
        'seed': spec.seed, 'set': dict(spec.fixed), 'chunk': spec.chunk,
        'error_threshold': spec.error_threshold,
        'distributions': {d.column: {d.kind: list(d.arguments)} for d in spec.distributions},
        'controllers': [{'label': c.label, 'controller': c.name, **c.params}
                        for c in spec.controllers],
    }


COMMANDS = {
    'run': _run,
    'paper': _paper,
    'analyze': _analyze,
    'replay': _replay,
    'reindex': _reindex,
    'sweep': _sweep,
    'study': _study,
}


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except RunFailed as error:
        print(f'cyl: run failed: {error}', file=sys.stderr)
        return EXIT_RUN_FAILED
    except (ScenarioError, ValueError, OSError) as error:
        print(f'cyl: error: {error}', file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print('cyl: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
