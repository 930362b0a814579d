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

Every subcommand has --help. Bad input (unknown controller, scenario key, parameter value) prints
one line and exits with status 2; a run that fails (the plant leaves its workspace or its state
becomes non-finite, the graph stalls) prints one line and exits with status 1.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import tempfile

from cyl_sim.safety import RunFailed
from cyl_sim.scenario import ScenarioError

from . import budget
from .controllers import CONTROLLERS
from .controllers.robust import MODES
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
    return parser


def _scenario_overrides(args) -> dict:
    return {} if args.duration is None else {'duration': args.duration}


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
        rows.append(runner(spec, _scenario_overrides(args))[1])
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


COMMANDS = {
    'run': _run,
    'paper': _paper,
    'analyze': _analyze,
    'replay': _replay,
    'reindex': _reindex,
    'sweep': _sweep,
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
