"""
Minimal ``ros2`` command line for environments without a ROS 2 install.

Installed as ``<prefix>/bin/ros2`` by :mod:`cyl_venv.ament_shim` when no
real ``ros2`` is on ``PATH``.  ``ros2 run`` and ``ros2 pkg
{executables,prefix,list}`` resolve executables exactly like ros2run:
``get_package_prefix(pkg)/lib/<pkg>/**/<exe>`` (executable files, dot
directories skipped) via ament_index_python, with the same error messages;
``ros2 run`` replaces itself with the executable (``exec``), so signals and the
exit status are the executable's own.  Those two verbs are stdlib +
ament_index_python only.

``ros2 node list``, ``ros2 topic list/info/echo/hz``, ``ros2 param
list/get/set/describe/dump`` and ``ros2 bag info/play/record/reindex`` take
ros2cli's syntax and print its output shape.  They import rclpy when called and
work without a daemon, as ros2cli's ``--no-daemon``: a hidden node spins
``--spin-time`` s to discover the graph (domain ``ROS_DOMAIN_ID``, discovery on
this host unless ``ROS_AUTOMATIC_DISCOVERY_RANGE`` says otherwise).  Parameters
go through the standard parameter services every rclpy node serves.  ``bag
play`` and ``bag record`` exec the ``cyl_msgs_util`` player and recorder, ``bag
reindex`` and ``bag info`` use its bag reindexer and reader.
"""

import argparse
import contextlib
import json
import math
import os
import re
import shlex
import statistics
import sys
import time

from ament_index_python import get_package_prefix, get_packages_with_prefixes, PackageNotFoundError


VERBS = ('run', 'pkg', 'node', 'topic', 'param', 'bag')
#: discovery time [s]: ros2cli's 0.5 relies on its daemon; Fast DDS here takes 0.6-0.8 s to
#: report other processes' nodes and topics, more under load
DEFAULT_SPIN_TIME = 2.0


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


def execute(package_name, executable_name, argv):
    """Exec ``package_name``'s executable with ``argv`` (as ``ros2 run`` does)."""
    return run(argparse.Namespace(
        package_name=package_name, executable_name=executable_name, argv=argv, prefix=None))


def is_hidden(name):
    """Return whether a node or topic name has a part starting with '_' (ros2cli's rule)."""
    return any(part.startswith('_') for part in name.split('/'))


@contextlib.contextmanager
def graph_node(args, spin=True):
    """
    Yield (node, executor): a hidden node on ROS_DOMAIN_ID.

    With ``spin``, it has spun ``args.spin_time`` s to discover the graph first.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = rclpy.create_node(
        f'_ros2cli_{os.getpid()}', context=context, start_parameter_services=False
    )
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        spin_for(executor, args.spin_time if spin else 0)
        yield node, executor
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()


def spin_for(executor, seconds, done=lambda: False):
    """Spin ``executor`` for ``seconds`` (forever for None) or until ``done()``; return done()."""
    deadline = None if seconds is None else time.monotonic() + seconds
    while not done() and (deadline is None or time.monotonic() < deadline):
        executor.spin_once(timeout_sec=0.05)
    return done()


def node_names(node, include_hidden=False):
    """Return the sorted full names of the nodes in the graph."""
    names = [
        f'{space.rstrip("/")}/{name}' for name, space in node.get_node_names_and_namespaces()
    ]
    return sorted(n for n in names if include_hidden or not is_hidden(n))


def node_list(args):
    """``ros2 node list``."""
    with graph_node(args) as (node, _):
        names = node_names(node, args.all)
    if args.count_nodes:
        print(len(names))
    elif names:
        print(*names, sep='\n')


def topic_types(node, include_hidden=True):
    """Return the graph's sorted (topic, [types])."""
    return sorted(
        (name, types) for name, types in node.get_topic_names_and_types()
        if include_hidden or not is_hidden(name)
    )


def topic_list(args):
    """``ros2 topic list``."""
    with graph_node(args) as (node, _):
        topics = topic_types(node, args.include_hidden_topics)
        counts = {t: (node.count_publishers(t), node.count_subscribers(t)) for t, _ in topics}
    if args.count_topics:
        print(len(topics))
    elif args.verbose:
        for index, kind in enumerate(('publisher', 'subscriber')):
            print(('Published' if index == 0 else 'Subscribed') + ' topics:')
            for topic, types in topics:
                count = counts[topic][index]
                if count:
                    print(f' * {topic} [{", ".join(types)}] {count} {kind}{"s" * (count > 1)}')
            print('\n')
    else:
        for topic, types in topics:
            print(f'{topic} [{", ".join(types)}]' if args.show_types else topic)


def topic_info(args):
    """``ros2 topic info``."""
    with graph_node(args) as (node, executor):
        # a topic not seen yet gets another --spin-time (a loaded machine discovers slowly)
        spin_for(executor, args.spin_time, lambda: args.topic_name in dict(topic_types(node)))
        types = dict(topic_types(node)).get(args.topic_name)
        if types is None:
            return f"Unknown topic '{args.topic_name}'"
        end = '\n\n' if args.verbose else '\n'
        print(f'Type: {types[0] if len(types) == 1 else types}', end=end)
        for kind, count, infos in (
            ('Publisher', node.count_publishers, node.get_publishers_info_by_topic),
            ('Subscription', node.count_subscribers, node.get_subscriptions_info_by_topic),
        ):
            print(f'{kind} count: {count(args.topic_name)}', end=end)
            for info in infos(args.topic_name) if args.verbose else ():
                print(info, end=end)


def message_class(type_name):
    """Return the rclpy message class of ``pkg/msg/Type``."""
    import importlib

    package, _, name = type_name.partition('/msg/')
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError):
        raise RuntimeError('The passed message type is invalid') from None


def subscribe(node, executor, args, callback, raw=False):
    """
    Subscribe ``callback`` to ``args.topic_name`` once it has a publisher.

    The type is ``args.message_type`` or the advertised one; the QoS is adapted to the publishers
    (rosbag2's and ros2cli's rule).
    """
    from cyl_msgs_util.recorder_node import adapted_qos

    topic = args.topic_name
    spin_for(executor, None, lambda: node.get_publishers_info_by_topic(topic))
    type_name = getattr(args, 'message_type', None) or dict(topic_types(node))[topic][0]
    node.create_subscription(
        message_class(type_name),
        topic,
        callback,
        adapted_qos(node.get_publishers_info_by_topic(topic)),
        raw=raw,
    )


def as_plain(value, truncate_length):
    """Return a message (or field) as dicts, lists and scalars, long ones cut as ros2cli does."""
    if hasattr(value, 'get_fields_and_field_types'):
        return {
            field: as_plain(getattr(value, field), truncate_length)
            for field in value.get_fields_and_field_types()
        }
    if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
        if isinstance(value, str) and truncate_length and len(value) > truncate_length:
            return value[:truncate_length] + '...'
        return value.item() if hasattr(value, 'item') else value
    items = [as_plain(item, truncate_length) for item in value]
    if truncate_length and len(items) > truncate_length:
        return items[:truncate_length] + ['...']
    return items


def topic_echo(args):
    """``ros2 topic echo``: print each message as YAML followed by ``---``."""
    import yaml

    length = None if args.full_length else args.truncate_length
    received = []

    def show(message):
        if not (args.once and received):
            received.append(True)
            dump = yaml.safe_dump(
                as_plain(message, length), sort_keys=False, width=math.inf, allow_unicode=True
            )
            print(dump, end='---\n', flush=True)

    with graph_node(args) as (node, executor):
        subscribe(node, executor, args, show)
        spin_for(executor, args.timeout, lambda: args.once and received)


def topic_hz(args):
    """``ros2 topic hz``: each second, the receive rate over the last ``--window`` messages."""
    import collections

    arrivals = collections.deque(maxlen=args.window_size + 1)
    with graph_node(args) as (node, executor):
        subscribe(node, executor, args, lambda _: arrivals.append(time.monotonic()), raw=True)
        printed = None
        while True:
            spin_for(executor, 1.0)
            if len(arrivals) < 2 or arrivals[-1] == printed:
                continue
            printed = arrivals[-1]
            deltas = [b - a for a, b in zip(arrivals, list(arrivals)[1:])]
            mean = statistics.fmean(deltas)
            print(
                f'average rate: {1 / mean:.3f}\n\tmin: {min(deltas):.3f}s max: '
                f'{max(deltas):.3f}s std dev: {statistics.pstdev(deltas):.5f}s window: '
                f'{len(deltas)}',
                flush=True,
            )


PARAMETER_TYPES = (
    # (ParameterType value, describe's name, get's label)
    (0, 'not set', 'Parameter not set.'),
    (1, 'boolean', 'Boolean value is:'),
    (2, 'integer', 'Integer value is:'),
    (3, 'double', 'Double value is:'),
    (4, 'string', 'String value is:'),
    (5, 'byte array', 'Byte values are:'),
    (6, 'boolean array', 'Boolean values are:'),
    (7, 'integer array', 'Integer values are:'),
    (8, 'double array', 'Double values are:'),
    (9, 'string array', 'String values are:'),
)


def absolute(name):
    """Return a node name with its leading '/'."""
    return name if name.startswith('/') else '/' + name


def parameter_client(node, executor, name, timeout):
    """
    Return ``call(method, *arguments)``: node ``name``'s parameter services, called from ``node``.

    ``method`` is one of rclpy's AsyncParameterClient; ``call`` returns its response.
    """
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(node, name)
    if not client.wait_for_services(timeout_sec=timeout):
        raise RuntimeError(
            f'Wait for service timed out waiting for parameter services for node {name}'
        )

    def call(method, *arguments):
        future = getattr(client, method)(*arguments)
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        if future.result() is None:
            raise RuntimeError(
                f"Exception while calling service of node '{name}': {future.exception()}"
            )
        return future.result()

    return call


@contextlib.contextmanager
def parameter_call(args):
    """
    Yield the parameter services of node ``args.node_name`` once it is discovered.

    The node is waited for up to ``args.spin_time`` + ``args.timeout`` s.
    """
    name = absolute(args.node_name)
    with graph_node(args, spin=False) as (node, executor):
        if not spin_for(
            executor,
            args.spin_time + args.timeout,
            lambda: name in node_names(node, args.include_hidden_nodes),
        ):
            raise RuntimeError('Node not found')
        yield parameter_client(node, executor, name, max(args.timeout, 1))


def param_list(args):
    """``ros2 param list``: every node's parameters, or one node's."""
    pattern = re.compile(args.filter) if args.filter else None
    with graph_node(args) as (node, executor):
        nodes = node_names(node, args.include_hidden_nodes)
        if args.node_name:
            if absolute(args.node_name) not in nodes:
                return 'Node not found'
            nodes = [absolute(args.node_name)]
        for name in nodes:
            call = parameter_client(node, executor, name, 5.0)
            names = [
                n for n in sorted(call('list_parameters', args.param_prefixes).result.names)
                if not pattern or pattern.match(n)
            ]
            types = {}
            if args.param_type and names:
                types = {
                    d.name: PARAMETER_TYPES[d.type][1]
                    for d in call('describe_parameters', names).descriptors
                }
            if not args.node_name and names:
                print(f'{name}:')
            for parameter in names:
                print(f'  {parameter} (type: {types[parameter]})' if types else f'  {parameter}')


def param_get(args):
    """``ros2 param get``: print the value with its type's label."""
    from rclpy.parameter import parameter_value_to_python

    with parameter_call(args) as call:
        values = call('get_parameters', [args.parameter_name]).values
    if not values:
        return 'Parameter not set'
    value = parameter_value_to_python(values[0])
    label = PARAMETER_TYPES[values[0].type][2]
    if args.hide_type:
        print(value)
    else:
        print(label) if value is None else print(label, value)


def param_set(args):
    """``ros2 param set``: the value is read as YAML (``2`` an integer, ``2.0`` a double)."""
    from rcl_interfaces.msg import Parameter
    from rclpy.parameter import get_parameter_value

    parameter = Parameter(name=args.parameter_name, value=get_parameter_value(args.value))
    with parameter_call(args) as call:
        (result,) = call('set_parameters', [parameter]).results
    if result.successful:
        print('Set parameter successful' + (f': {result.reason}' if result.reason else ''))
    else:
        print('Setting parameter failed' + (f': {result.reason}' if result.reason else ''),
              file=sys.stderr)


def param_describe(args):
    """``ros2 param describe``: type, description and constraints of each parameter."""
    with parameter_call(args) as call:
        descriptors = call('describe_parameters', args.parameter_names).descriptors
    for descriptor in descriptors:
        print('Parameter name:', descriptor.name)
        print('  Type:', PARAMETER_TYPES[descriptor.type][1])
        if descriptor.description:
            print('  Description:', descriptor.description)
        print('  Constraints:')
        if descriptor.read_only:
            print('    Read only: true')
        ranges = list(descriptor.floating_point_range) + list(descriptor.integer_range)
        if ranges:
            print('    Min value:', ranges[0].from_value)
            print('    Max value:', ranges[0].to_value)
            if ranges[0].step:
                print('    Step:', ranges[0].step)
        if descriptor.additional_constraints:
            print('    Additional constraints:', descriptor.additional_constraints)


def param_dump(args):
    """
    ``ros2 param dump``: the node's parameters as a params file (YAML), dotted names nested.

    Each value is asked for on its own: rclpy answers a request naming one unset parameter
    (declared without a value) with no values at all. Unset ones are left out.
    """
    from rclpy.parameter import parameter_value_to_python
    import yaml

    with parameter_call(args) as call:
        values = {
            name: call('get_parameters', [name]).values
            for name in sorted(call('list_parameters').result.names)
        }
    tree = {}
    for name, (value,) in ((n, v) for n, v in values.items() if v):
        *groups, leaf = name.split('.')
        branch = tree
        for group in groups:
            branch = branch.setdefault(group, {})
        branch[leaf] = parameter_value_to_python(value)
    print(yaml.safe_dump({absolute(args.node_name): {'ros__parameters': tree}}))


def file_size(size):
    """Return a byte count as rosbag2 prints it (``16.9 KiB``)."""
    units = ('B', 'KiB', 'MiB', 'GiB', 'TiB')
    index = 0
    while size >= 1024 and index < len(units) - 1:
        size, index = size / 1024, index + 1
    return f'{size:.{0 if index == 0 else 1}f} {units[index]}'


def time_point(ns):
    """Return a time in ns as rosbag2 prints it: local date and time, then seconds."""
    seconds, fraction = divmod(ns, 10**9)
    local = time.localtime(seconds)
    return (
        f'{time.strftime("%b", local)} {local.tm_mday:2d} {local.tm_year} '
        f'{time.strftime("%H:%M:%S", local)}.{fraction:09d} ({seconds}.{fraction:09d})'
    )


def bag_info(args):
    """``ros2 bag info``: files, size, duration, start, end and per-topic counts of a bag."""
    from cyl_msgs_util.bag_reader import bag_info as summarise, bag_metadata

    summary = summarise(args.bag_path)
    metadata = bag_metadata(args.bag_path) or {}
    files = [os.path.basename(f) for f in summary['files']]
    indent = '\n' + ' ' * 19
    topics = [
        f'Topic: {name} | Type: {topic["type"]} | Count: {topic["message_count"]} | '
        'Serialization Format: cdr'
        for name, topic in sorted(summary['topics'].items())
    ]
    seconds, fraction = divmod(summary['duration_ns'], 10**9)
    print(
        f'\nFiles:             {indent.join(files)}\n'
        f'Bag size:          {file_size(sum(os.path.getsize(f) for f in summary["files"]))}\n'
        'Storage id:        mcap\n'
        f'ROS Distro:        {metadata.get("ros_distro") or "unknown"}\n'
        f'Duration:          {seconds}.{fraction:09d}s\n'
        f'Start:             {time_point(summary["start_ns"])}\n'
        f'End:               {time_point(summary["end_ns"])}\n'
        f'Messages:          {summary["message_count"]}\n'
        f'Topic information: {indent.join(topics)}\n'
        'Service:           0\n'
        'Service information: '
    )


def ros_arguments(**values):
    """Return ``--ros-args -p name:=value`` for each value given (not None), JSON being YAML."""
    pairs = [(name, value) for name, value in values.items() if value is not None]
    return ['--ros-args'] + [a for n, v in pairs for a in ('-p', f'{n}:={json.dumps(v)}')]


def bag_play(args):
    """``ros2 bag play``: the ``cyl_msgs_util`` player."""
    return execute('cyl_msgs_util', 'player', ros_arguments(
        bag=args.bag_path,
        rate=args.rate,
        topics=args.topics,
        loop=args.loop or None,
        start_delay=args.delay,
    ))


def bag_record(args):
    """``ros2 bag record``: the ``cyl_msgs_util`` recorder (Ctrl-C finalises the bag)."""
    topics = list(args.topics_positional) + list(args.topics or [])
    if args.all:
        from cyl_msgs_util.recorder_node import DEFAULT_TOPICS

        with graph_node(args) as (node, _):
            topics += [t for t, _ in topic_types(node, False)] + DEFAULT_TOPICS
    if not topics:
        return 'Need to specify one of --all, --topics or topic names'
    return execute('cyl_msgs_util', 'recorder', ros_arguments(
        output=args.output or time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S'),
        topics=sorted(set(topics)),
        compression=args.compression_format or ('zstd' if args.compression_mode else 'none'),
    ))


def bag_reindex(args):
    """``ros2 bag reindex``: rebuild a bag's MCAP summary, indexes and metadata.yaml."""
    from cyl_msgs_util.bag_reindex import reindex

    if not os.path.isdir(args.bag_directory):
        return f'{args.bag_directory} is not a bag directory'
    count = reindex(args.bag_directory)
    print(f'Reindexed {args.bag_directory}: {count} messages, metadata.yaml written')


def build_parser():
    """Return the argument parser for the supported commands."""
    parser = argparse.ArgumentParser(
        prog='ros2',
        description='ros2 fallback of the cyl workbench (no ROS 2 install found).',
        epilog=f"Only {', '.join(VERBS)} are provided by this fallback; a real ROS 2 install "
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

    add_graph_verbs(commands)
    parser.set_defaults(func=lambda args: parser.print_help())
    return parser


def add_command(commands, name, description):
    """Add command ``name`` with its own sub-verbs; return the verbs' subparsers."""
    command = commands.add_parser(name, help=description, description=description + '.')
    command.set_defaults(func=lambda args: command.print_help())
    return command.add_subparsers(
        title='Commands', metavar=f'Call `ros2 {name} <command> -h` for more detailed usage.'
    )


def add_verb(verbs, name, func, description, discovery=True):
    """Add verb ``name`` calling ``func``; with ``discovery``, ros2cli's --spin-time option."""
    verb = verbs.add_parser(name, help=description, description=description + '.')
    verb.set_defaults(func=func)
    if discovery:
        verb.add_argument(
            '--spin-time',
            type=float,
            default=DEFAULT_SPIN_TIME,
            help='Spin time in seconds to wait for discovery (default: %(default)s)',
        )
    return verb


def add_parameter_verb(verbs, name, func, description):
    """Add a ``ros2 param`` verb on one node (node_name, --include-hidden-nodes, --timeout)."""
    verb = add_verb(verbs, name, func, description)
    verb.add_argument('node_name', help='Name of the ROS node')
    verb.add_argument(
        '--include-hidden-nodes', action='store_true', help='Consider hidden nodes as well'
    )
    verb.add_argument(
        '--timeout', metavar='N', type=int, default=1,
        help='Wait for N seconds until node becomes available (default %(default)s sec)',
    )
    return verb


def add_graph_verbs(commands):
    """Add ``node``, ``topic``, ``param`` and ``bag`` with ros2cli's verbs and options."""
    verbs = add_command(commands, 'node', 'Various node related sub-commands')
    p = add_verb(verbs, 'list', node_list, 'Output a list of available nodes')
    p.add_argument('-a', '--all', action='store_true', help='Display all nodes even hidden ones')
    p.add_argument('-c', '--count-nodes', action='store_true',
                   help='Only display the number of nodes discovered')

    verbs = add_command(commands, 'topic', 'Various topic related sub-commands')
    p = add_verb(verbs, 'list', topic_list, 'Output a list of available topics')
    p.add_argument('-t', '--show-types', action='store_true',
                   help='Additionally show the topic type')
    p.add_argument('-c', '--count-topics', action='store_true',
                   help='Only display the number of topics discovered')
    p.add_argument('--include-hidden-topics', action='store_true',
                   help='Consider hidden topics as well')
    p.add_argument('-v', '--verbose', action='store_true',
                   help='List full details about each topic')
    p = add_verb(verbs, 'info', topic_info, 'Print information about a topic')
    p.add_argument('topic_name', help="Name of the ROS topic to get info (e.g. '/chatter')")
    p.add_argument('-v', '--verbose', action='store_true',
                   help='Prints detailed information like the node name, node namespace, topic '
                   'type, topic type hash, GUID, and QoS Profile of the publishers and '
                   'subscribers to this topic')
    p = add_verb(verbs, 'echo', topic_echo, 'Output messages from a topic')
    p.add_argument('topic_name', help="Name of the ROS topic to listen to (e.g. '/chatter')")
    p.add_argument('message_type', nargs='?',
                   help="Type of the ROS message (e.g. 'std_msgs/msg/String')")
    p.add_argument('--once', action='store_true', help='Print the first message received and '
                   'then exit')
    p.add_argument('--timeout', metavar='N', type=float,
                   help='Set a timeout in seconds for waiting')
    p.add_argument('--full-length', '-f', action='store_true',
                   help='Output all elements for arrays, bytes, and string with a length > '
                   "'--truncate-length', by default they are truncated after "
                   "'--truncate-length' elements with '...''")
    p.add_argument('--truncate-length', '-l', type=int, default=128,
                   help='The length to truncate arrays, bytes, and string to (default: '
                   '%(default)s)')
    p = add_verb(verbs, 'hz', topic_hz, 'Print the average publishing rate to screen')
    p.add_argument('topic_name', help="Name of the ROS topic to listen to (e.g. '/chatter')")
    p.add_argument('--window', '-w', dest='window_size', type=int, default=10000,
                   metavar='WINDOW', help='window size, in # of messages, for calculating rate '
                   '(default: %(default)s)')

    verbs = add_command(commands, 'param', 'Various param related sub-commands')
    p = add_verb(verbs, 'list', param_list, 'Output a list of available parameters')
    p.add_argument('node_name', nargs='?', help='Name of the ROS node')
    p.add_argument('--filter', help='Only parameters matching the regex expression will be '
                   'showed. Supports `re` regex syntax.')
    p.add_argument('--include-hidden-nodes', action='store_true',
                   help='Consider hidden nodes as well')
    p.add_argument('--param-prefixes', nargs='+', default=[],
                   help='Only list parameters with the provided prefixes')
    p.add_argument('--param-type', action='store_true',
                   help='Print parameter types with parameter names')
    p = add_parameter_verb(verbs, 'get', param_get, 'Get parameter')
    p.add_argument('parameter_name', help='Name of the parameter')
    p.add_argument('--hide-type', action='store_true', help='Hide the type information')
    p = add_parameter_verb(verbs, 'set', param_set, 'Set parameter')
    p.add_argument('parameter_name', help='Name of the parameter')
    p.add_argument('value', help='Value of the parameter')
    p = add_parameter_verb(
        verbs, 'describe', param_describe, 'Show descriptive information about declared '
        'parameters'
    )
    p.add_argument('parameter_names', nargs='+', help='Names of the parameters')
    add_parameter_verb(
        verbs, 'dump', param_dump, 'Show all of the parameters of a node in a YAML file format'
    )

    verbs = add_command(commands, 'bag', 'Various rosbag related sub-commands')
    p = add_verb(verbs, 'info', bag_info, 'Print information about a bag to the screen',
                 discovery=False)
    p.add_argument('bag_path', help='Bag to open')
    p = add_verb(verbs, 'play', bag_play, 'Play back ROS data from a bag', discovery=False)
    p.add_argument('bag_path', help='Bag to open')
    p.add_argument('-r', '--rate', type=float, help='rate at which to play back messages. '
                   'Valid range > 0.0.')
    p.add_argument('--topics', nargs='+', help='topics to replay, separated by space. If none '
                   'specified, all topics will be replayed.')
    p.add_argument('-l', '--loop', action='store_true', help='enables loop playback when playing '
                   'a bagfile: it starts back at the beginning on reaching the end and plays '
                   'indefinitely.')
    p.add_argument('-d', '--delay', type=float, help='Sleep duration before play, in seconds')
    p = add_verb(verbs, 'record', bag_record, 'Record ROS data to a bag')
    p.add_argument('topics_positional', nargs='*', metavar='topics',
                   help='List of topics to record.')
    p.add_argument('--topics', nargs='+', help='List of topics to record.')
    p.add_argument('-a', '--all', action='store_true', help='Record all topics (those '
                   'discovered at start and the workbench topics).')
    p.add_argument('-o', '--output', help='Destination of the bagfile to create, defaults to a '
                   'timestamped folder in the current directory.')
    p.add_argument('--compression-mode', choices=('file', 'message'), help='Compress the bag '
                   '(as MCAP chunk compression: both modes give the same file)')
    p.add_argument('--compression-format', choices=('zstd', 'lz4'),
                   help='Compression format (default with --compression-mode: zstd)')
    p = add_verb(verbs, 'reindex', bag_reindex, 'Reconstruct metadata file for a bag',
                 discovery=False)
    p.add_argument('bag_directory', help='Bag to reindex')


def main(argv=None):
    """Run the command; return an exit code or an error message (for ``sys.exit``)."""
    argv = sys.argv[1:] if argv is None else argv
    if argv and not argv[0].startswith('-') and argv[0] not in VERBS:
        return (
            f"ros2 {argv[0]}: not available. This is the cyl workbench's ros2 fallback, which "
            f"provides only {', '.join(f'ros2 {v}' for v in VERBS)}; install ROS 2 (e.g. "
            'Jazzy) and source its setup script for the other commands.'
        )
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        return 0
    except (RuntimeError, ValueError, OSError) as e:
        return str(e)


if __name__ == '__main__':
    sys.exit(main())
