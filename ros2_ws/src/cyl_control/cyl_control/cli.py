"""``cyl``: run, compare and analyse controllers of the cylindrical manipulator.

    cyl run --offline --controller robust --mode sign --scenario paper --out out/run
    cyl paper --offline --out out/paper

Every subcommand has --help. Bad input (unknown controller, scenario key, parameter value) prints one line and
exits with status 2.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cyl_sim.scenario import ScenarioError

from .controllers import CONTROLLERS
from .controllers.robust import MODES
from .experiments import PAPER_SERIES, RunSpec, format_table, run_spec_offline, write_metrics

EXIT_USAGE = 2


def _parameter(text: str):
    name, sep, value = text.partition('=')
    if not sep or not name:
        raise argparse.ArgumentTypeError(f'expected NAME=VALUE, got {text!r}')
    try:
        return name, float(value)
    except ValueError:
        return name, value


def _add_common(parser):
    parser.add_argument('--offline', action='store_true',
                        help='run the ROS-free engine instead of the ROS 2 node graph')
    parser.add_argument('--duration', type=float, metavar='S', help='override the scenario duration [s]')
    parser.add_argument('--out', type=Path, metavar='DIR', help='write DIR/metrics.json')


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='cyl', description=__doc__.split('\n\n')[0])
    commands = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')

    run = commands.add_parser('run', help='one closed-loop run; prints its metrics',
                              description='Run one controller on a scenario and print (and write) its metrics.')
    run.add_argument('--controller', required=True, choices=list(CONTROLLERS))
    run.add_argument('--mode', choices=MODES, help='robust controller switching mode (default: linear)')
    run.add_argument('--scenario', default='paper', metavar='paper|nominal|FILE.yaml',
                     help='scenario name or YAML file merged over paper (default: paper)')
    run.add_argument('--param', type=_parameter, action='append', default=[], metavar='NAME=VALUE',
                     help='override a controller parameter, e.g. --param k=2 (repeatable)')
    _add_common(run)

    paper = commands.add_parser('paper', help="the paper's whole series of runs and its comparison table",
                                description="Run the paper's series (Figs. 1-10) and print the comparison table.")
    _add_common(paper)
    return parser


def _scenario_overrides(args) -> dict:
    return {} if args.duration is None else {'duration': args.duration}


def _run_rows(specs, args) -> list:
    if not args.offline:
        from .graph import run_spec_graph
        runner = run_spec_graph
    else:
        runner = run_spec_offline
    rows = []
    for index, spec in enumerate(specs, 1):
        print(f'[{index}/{len(specs)}] {spec.name}', file=sys.stderr, flush=True)
        rows.append(runner(spec, _scenario_overrides(args))[1])
    return rows


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == 'run':
            overrides = dict(args.param)
            if args.mode is not None:
                if args.controller != 'robust':
                    raise ValueError('--mode applies to the robust controller only')
                overrides['mode'] = args.mode
            specs = [RunSpec(args.controller, args.controller, args.scenario, overrides)]
        else:
            specs = list(PAPER_SERIES)
        scenario_config = specs[0].build(_scenario_overrides(args))[0].config
        rows = _run_rows(specs, args)
    except (ScenarioError, ValueError) as error:
        print(f'cyl: error: {error}', file=sys.stderr)
        return EXIT_USAGE
    print(format_table(rows))
    if args.out is not None:
        print(f'wrote {write_metrics(args.out, scenario_config, rows)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
