"""
Minimal ``ros2`` command line for environments without a ROS 2 install.

Installed as ``<prefix>/bin/ros2`` by :mod:`cyl_venv.ament_shim` when no
real ``ros2`` is on ``PATH``.  It provides only ``ros2 run`` and ``ros2 pkg
{executables,prefix,list}``, resolving executables exactly like ros2run:
``get_package_prefix(pkg)/lib/<pkg>/**/<exe>`` (executable files, dot
directories skipped) via ament_index_python, with the same error messages.
``ros2 run`` replaces itself with the executable (``exec``), so signals and the
exit status are the executable's own.  Stdlib + ament_index_python only.
"""

import argparse
import os
import shlex
import sys

from ament_index_python import get_package_prefix, get_packages_with_prefixes, PackageNotFoundError


VERBS = ('run', 'pkg')


class PackageNotFound(Exception):
    """The package is not in the ament index."""


class MultipleExecutables(Exception):
    """Several executables in a package share the requested name."""

    def __init__(self, paths):
        super().__init__(paths)
        self.paths = paths


def get_prefix_path(package_name):
    """Return the install prefix of ``package_name``, or None if it is not indexed."""
    try:
        return get_package_prefix(package_name)
    except PackageNotFoundError:
        return None


def get_executable_paths(package_name):
    """Return the executable files below ``<prefix>/lib/<package_name>`` (ros2pkg order)."""
    prefix_path = get_prefix_path(package_name)
    if prefix_path is None:
        raise PackageNotFound(package_name)
    paths = []
    for dirpath, dirnames, filenames in os.walk(os.path.join(prefix_path, 'lib', package_name)):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith('.'))
        for filename in sorted(filenames):
            path = os.path.join(dirpath, filename)
            if os.access(path, os.X_OK):
                paths.append(path)
    return paths


def get_executable_path(package_name, executable_name):
    """Return the single executable called ``executable_name`` in the package, or None."""
    matches = [
        p for p in get_executable_paths(package_name) if os.path.basename(p) == executable_name
    ]
    if len(matches) > 1:
        raise MultipleExecutables(matches)
    return matches[0] if matches else None


def run(args):
    """``ros2 run``: exec the package's executable with the remaining arguments."""
    try:
        path = get_executable_path(args.package_name, args.executable_name)
    except PackageNotFound:
        raise RuntimeError(f"Package '{args.package_name}' not found")
    except MultipleExecutables as e:
        raise RuntimeError('Multiple executables found:' + ''.join(f'\n- {p}' for p in e.paths))
    if path is None:
        return 'No executable found'
    cmd = (shlex.split(args.prefix) if args.prefix is not None else []) + [path] + args.argv
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        os.execvp(cmd[0], cmd)
    except OSError as e:
        return f'Failed to execute {cmd[0]}: {e}'


def pkg_executables(args):
    """``ros2 pkg executables``: print ``<pkg> <exe>`` (or full paths) per executable."""
    names = [args.package_name] if args.package_name else get_packages_with_prefixes()
    for package_name in sorted(names):
        try:
            paths = get_executable_paths(package_name)
        except PackageNotFound:
            raise RuntimeError(f"Package '{package_name}' not found")
        for path in sorted(paths):
            print(path if args.full_path else f'{package_name} {os.path.basename(path)}')


def pkg_prefix(args):
    """``ros2 pkg prefix``: print the package's install prefix."""
    prefix_path = get_prefix_path(args.package_name)
    if prefix_path is None:
        return 'Package not found'
    print(prefix_path)


def pkg_list(args):
    """``ros2 pkg list``: print all indexed package names."""
    for name in sorted(get_packages_with_prefixes()):
        print(name)


def build_parser():
    """Return the argument parser for the supported commands."""
    parser = argparse.ArgumentParser(
        prog='ros2',
        description='ros2 fallback of the cyl workbench (no ROS 2 install found).',
        epilog="Only 'run' and 'pkg' are provided by this fallback; a real ROS 2 install "
        'provides the other commands.',
    )
    commands = parser.add_subparsers(
        title='Commands', metavar='Call `ros2 <command> -h` for more detailed usage.'
    )

    p = commands.add_parser(
        'run',
        help='Run a package specific executable',
        description='Run a package specific executable.',
    )
    p.add_argument(
        '--prefix',
        help='Prefix command, which should go before the executable. Command must be wrapped in '
        "quotes if it contains spaces (e.g. --prefix 'gdb -ex run --args').",
    )
    p.add_argument('package_name', help='Name of the ROS package')
    p.add_argument('executable_name', help='Name of the executable')
    p.add_argument(
        'argv',
        nargs=argparse.REMAINDER,
        help="Pass arbitrary arguments to the executable (incl. '--ros-args ...')",
    )
    p.set_defaults(func=run)

    pkg = commands.add_parser(
        'pkg',
        help='Various package related sub-commands',
        description='Various package related sub-commands.',
    )
    pkg.set_defaults(func=lambda args: pkg.print_help())
    verbs = pkg.add_subparsers(
        title='Commands', metavar='Call `ros2 pkg <command> -h` for more detailed usage.'
    )
    p = verbs.add_parser('executables', help='Output a list of package specific executables')
    p.add_argument('package_name', nargs='?', help='The package name')
    p.add_argument('--full-path', action='store_true', help='Show full path of each executable')
    p.set_defaults(func=pkg_executables)
    p = verbs.add_parser('prefix', help='Output the prefix path of a package')
    p.add_argument('package_name', help='The package name')
    p.set_defaults(func=pkg_prefix)
    p = verbs.add_parser('list', help='Output a list of available packages')
    p.set_defaults(func=pkg_list)

    parser.set_defaults(func=lambda args: parser.print_help())
    return parser


def main(argv=None):
    """Run the command; return an exit code or an error message (for ``sys.exit``)."""
    argv = sys.argv[1:] if argv is None else argv
    if argv and not argv[0].startswith('-') and argv[0] not in VERBS:
        return (
            f"ros2 {argv[0]}: not available. This is the cyl workbench's ros2 fallback, which "
            "provides only 'ros2 run' and 'ros2 pkg'; install ROS 2 (e.g. Jazzy) and source its "
            'setup script for the other commands.'
        )
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (RuntimeError, ValueError, OSError) as e:
        return str(e)


if __name__ == '__main__':
    sys.exit(main())
