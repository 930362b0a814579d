"""
What every node shell shares: declared parameters with descriptors, diagnostics, and ``main``.

A node's constants are ROS parameters declared from its parameter schema
(``cyl_msgs_util.parameters``): with a description, read_only where they are, a range where one
exists, and the schema's checks on every value, at start and when set at run time.
"""

from __future__ import annotations

import array
import contextlib
import functools
import math
import os
import re
import sys
import tempfile
import time

from cyl_msgs_util import qos
from cyl_msgs_util.parameters import (
    package_schema,
    ParameterError,
    ParameterSchema,
    ParameterSpec,
)
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
import rclpy
from rclpy.clock import Clock, ClockType
import rclpy.context
from rclpy.executors import ExternalShutdownException
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.parameter import Parameter as RosParameter
from rclpy.task import Future


EXIT_CONFIG_ERROR = 2
MAX_DOMAIN_ID = 232  #: the largest ROS domain with Fast DDS ports (its process exits above)
ROS_TYPES = {
    kind: getattr(RosParameter.Type, kind.upper().replace('INT', 'INTEGER'))
    for kind in (
        'bool',
        'int',
        'double',
        'string',
        'bool_array',
        'int_array',
        'double_array',
        'string_array',
    )
}


RUN_PARAMETERS = package_schema('cyl_msgs_util', 'run')


class ConfigurationError(ParameterError):
    """A node's parameters do not make a valid configuration; the message names the parameter."""


def _rcl_reason(error) -> str:
    """Return an RCLError's message without the source locations rcl appends to it."""
    return re.sub(r', at \S+:\d+', '', str(error))


def init(args, **options) -> None:
    """
    ``rclpy.init`` with the command line ``args``.

    ConfigurationError when rcl refuses them (a --params-file that is missing or not valid YAML,
    a malformed -p or -r rule) or the environment (ROS_DOMAIN_ID not a number, or above
    ``MAX_DOMAIN_ID``).
    """
    try:
        rclpy.init(args=args, **options)
    except _rclpy.RCLError as error:
        raise ConfigurationError(_rcl_reason(error)) from None
    context = options.get('context') or rclpy.get_default_context()
    domain_id = context.get_domain_id()
    if domain_id > MAX_DOMAIN_ID:
        context.try_shutdown()
        raise ConfigurationError(
            f'ROS domain {domain_id} is above {MAX_DOMAIN_ID}, where Fast DDS has no ports'
        )


def resolved_topics(node, names, parameter: str = 'topics') -> list:
    """
    Return the topic ``names`` resolved for ``node``, each once; empty names are dropped.

    ConfigurationError naming ``parameter`` for a name that is not a valid topic name.
    """
    topics = []
    for name in filter(None, names):
        try:
            topics.append(node.resolve_topic_name(name))
        except _rclpy.RCLError as error:
            raise ConfigurationError(
                f'parameter {parameter}: {name!r} is not a valid topic name: {_rcl_reason(error)}'
            ) from None
    return list(dict.fromkeys(topics))


def descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """
    Return the ParameterDescriptor of ``spec``.

    It holds the description (with the choices), read_only and, for a number with bounds, its range
    (rclpy then refuses values outside it).
    """
    text = spec.description + (f' (one of: {", ".join(spec.choices)})' if spec.choices else '')
    result = ParameterDescriptor(description=text, read_only=spec.read_only)
    low, high = spec.bounds
    if low is None and high is None:
        return result
    if spec.type == 'int':
        result.integer_range = [
            IntegerRange(
                from_value=int(-(2**63) if low is None else low),
                to_value=int(2**63 - 1 if high is None else high),
            )
        ]
    elif spec.type == 'double':
        result.floating_point_range = [
            FloatingPointRange(
                from_value=float(-math.inf if low is None else low),
                to_value=float(math.inf if high is None else high),
            )
        ]
    return result


def declare_parameters(node, schema: ParameterSchema, prefix: str = '', defaults=None) -> dict:
    """
    Declare every parameter of ``schema`` on ``node``; return the checked values by schema name.

    Each is declared (as ``<prefix>.<name>`` with a prefix) with its descriptor and default
    (``defaults``, by schema name, supply or replace some); the returned values are None where
    unset. A refused value is a ConfigurationError naming the parameter; a value set later
    (``ros2 param set``) that the schema refuses is refused with that message as the reason.
    """
    values, specs = {}, {}
    for spec in schema:
        name = f'{prefix}.{spec.name}' if prefix else spec.name
        default = (defaults or {}).get(spec.name, spec.default)
        initial = (
            ROS_TYPES[spec.type] if default is None else _ros_value(_checked(spec, name, default))
        )
        try:
            value = node.declare_parameter(name, initial, descriptor(spec)).value
        except (
            rclpy.exceptions.InvalidParameterTypeException,
            rclpy.exceptions.InvalidParameterValueException,
            TypeError,
        ) as error:
            raise ConfigurationError(f'parameter {name}: {error}') from None
        values[spec.name] = _checked(spec, name, value)
        specs[name] = spec
    node.add_on_set_parameters_callback(functools.partial(_refuse_invalid, specs))
    return values


def declare_settings(node, schema: ParameterSchema, prefix: str = '', **defaults):
    """``declare_parameters`` (``defaults`` by keyword); the schema's frozen value object."""
    return schema.frozen(declare_parameters(node, schema, prefix, defaults))


def declare_run_id(node) -> str:
    """Declare ``run_id`` (``parameters/run.yaml``) on ``node``; return its value."""
    return declare_settings(node, RUN_PARAMETERS).run_id


def publishers_of(node, topic: str) -> str:
    """
    Name the nodes publishing on ``topic``, as the graph shows them now.

    For messages that tell a run's failure or refusals: ``/pid_controller, /spoofer (2)``.
    """
    counts = {}
    for info in node.get_publishers_info_by_topic(topic):
        name = f'{info.node_namespace.rstrip("/")}/{info.node_name}'
        counts[name] = counts.get(name, 0) + 1
    named = [name if count == 1 else f'{name} ({count})' for name, count in sorted(counts.items())]
    return ', '.join(named) or 'none'


def _ros_value(value):
    """Return a checked value as rclpy takes it: arrays as lists."""
    return list(value) if isinstance(value, tuple) else value


def _checked(spec: ParameterSpec, name: str, value):
    if value is None:
        return None
    if isinstance(value, array.array):  # rclpy gives DOUBLE_ARRAY, INTEGER_ARRAY that way
        value = value.tolist()
    try:
        return spec.check(value, f'parameter {name}')
    except ParameterError as error:
        raise ConfigurationError(str(error)) from None


def _refuse_invalid(specs: dict, parameters) -> SetParametersResult:
    """on-set-parameters callback: refuse the first value the schema refuses, with its message."""
    for parameter in parameters:
        if parameter.name in specs:
            try:
                _checked(specs[parameter.name], parameter.name, parameter.value)
            except ConfigurationError as error:
                return SetParametersResult(successful=False, reason=str(error))
    return SetParametersResult(successful=True)


def print_help(node_class, args) -> None:
    """
    Print the ``--help`` of a node executable.

    The help is its module's description and every declared parameter with its description and
    value (the node is built, with the given --ros-args, in a private context and a temporary
    working directory, so that nothing it creates by default, such as a recorder's bag, is left
    behind).
    """
    module = sys.modules.get(node_class.__module__)
    print((getattr(module, '__doc__', None) or node_class.__doc__ or '').strip() + '\n')
    context = rclpy.context.Context()
    init([a for a in args if a not in ('-h', '--help')], context=context, domain_id=0)
    with tempfile.TemporaryDirectory() as scratch, contextlib.chdir(scratch):
        _print_parameters(node_class, context)


def _print_parameters(node_class, context) -> None:
    """
    Print every parameter the node declares.

    A node (class) that refuses the given or default values still lists what it declared before
    refusing, and the refusal follows the list.
    """
    refusal = None
    try:
        if isinstance(node_class, type):
            node = node_class.__new__(
                node_class
            )  # kept even when __init__ raises part way through
            try:
                node.__init__(context=context)
            except ConfigurationError as error:
                if getattr(node, 'handle', None) is None:  # refused before the node existed
                    raise
                refusal = error
        else:  # a factory
            node = node_class(context=context)
        print('parameters (set with --ros-args -p NAME:=VALUE or --params-file FILE):')
        for name, parameter in sorted(node.get_parameters_by_prefix('').items()):
            description = node.describe_parameter(name).description
            print(f'  {name} = {parameter.value!r}\n      {description}')
        if refusal is not None:
            print(f'\nwith these values the node does not start: {refusal}')
        node.destroy_node()
    finally:
        context.try_shutdown()


def spin_until(
    executor, finished, timeout: float | None = None, every=None, period: float = 0.05
) -> bool:
    """
    Spin ``executor`` until ``finished`` or until the executor's context shuts down.

    ``finished`` is a Future (spun in C++ until it completes) or a callable that returns True;
    ``every()`` is called about every ``period`` s.

    The one spin loop of the workbench's nodes and runners. True once finished; False when
    ``timeout`` s (wall time) passed or the context shut down first.
    """
    deadline = None if timeout is None else time.monotonic() + timeout
    future = finished if isinstance(finished, Future) else None
    done = future.done if future is not None else finished
    while not done():
        if not executor.context.ok() or (deadline is not None and time.monotonic() > deadline):
            return False
        if future is not None:
            _spin_for(executor, future, period)
        else:
            executor.spin_once(timeout_sec=period)
        if every is not None:
            every()
    return True


def _spin_for(executor, future: Future, period: float) -> None:
    """
    Spin ``executor`` in C++ until ``future`` completes or ``period`` s of wall time pass.

    The EventsExecutor checks its own timeout only when no event is pending, which a lockstep run
    never lets happen; a wall timer's callback wakes it instead.
    """
    wake = Future()

    def set_wake(*_):
        if not wake.done():
            wake.set_result(None)

    nodes = executor.get_nodes()
    if not nodes:  # nothing to spin, nothing to wake it
        executor.spin_until_future_complete(future, timeout_sec=period)
        return
    node = nodes[0]
    timer = node.create_timer(period, set_wake, clock=Clock(clock_type=ClockType.STEADY_TIME))
    future.add_done_callback(set_wake)
    try:
        executor.spin_until_future_complete(wake, timeout_sec=period)
    finally:
        node.destroy_timer(timer)


def end(finished: Future, status: int = 0) -> None:
    """Complete a node's ``finished`` future with the exit ``status``, unless it already ended."""
    if not finished.done():
        finished.set_result(status)


def keep_discovery_on_this_host() -> None:
    """
    Set ``ROS_AUTOMATIC_DISCOVERY_RANGE`` to ``LOCALHOST`` unless it is set already.

    Every entry point (node executables, the graph runner, replay) calls it before initialising
    rclpy, so a run never talks to another machine's graph unless asked to.
    """
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def run_node(node_class, args=None) -> int:
    """
    Run a node executable (its ``main``): init, build, spin on an EventsExecutor.

    The node spins until its ``finished`` future completes (its result is the exit status) or
    Ctrl-C; a node without one spins until shut down.

    ``-h`` / ``--help`` (before ``--ros-args``) prints the node's description and parameters
    instead.
    """
    keep_discovery_on_this_host()
    argv = sys.argv[1:] if args is None else list(args)
    if {'-h', '--help'} & set(argv[: argv.index('--ros-args')] if '--ros-args' in argv else argv):
        try:
            print_help(node_class, argv)
        except ConfigurationError as error:
            print(f'{node_class.__name__}: error: {error}', file=sys.stderr)
            return EXIT_CONFIG_ERROR
        return 0
    node = executor = None
    try:
        init(args)
        node = node_class()
        executor = EventsExecutor()
        executor.add_node(node)
        finished = getattr(node, 'finished', None) or Future()
        return finished.result() if spin_until(executor, finished, period=0.1) else 0
    except ConfigurationError as error:
        print(f'{node_class.__name__}: error: {error}', file=sys.stderr)
        return EXIT_CONFIG_ERROR
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


class Diagnostics:
    """
    Publisher of one DiagnosticStatus named after the node on /diagnostics.

    The status goes out as a diagnostic_msgs/DiagnosticArray whose header.frame_id is the run's id.
    """

    OK, WARN, ERROR, STALE = (bytes([level]) for level in range(4))

    def __init__(self, node, run_id: str = ''):
        from diagnostic_msgs.msg import DiagnosticArray

        self._node = node
        self.run_id = run_id  #: the header.frame_id of every report
        self._array_type = DiagnosticArray
        self.publisher = node.create_publisher(DiagnosticArray, qos.DIAGNOSTICS, 10)

    def report(self, level: bytes, message: str, **values) -> None:
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

        status = DiagnosticStatus(
            level=level,
            name=self._node.get_fully_qualified_name(),
            message=message,
            hardware_id='cyl_manipulator',
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()],
        )
        array = self._array_type(status=[status])
        array.header.stamp = self._node.get_clock().now().to_msg()
        array.header.frame_id = self.run_id
        self.publisher.publish(array)


def subscribe_serialized(node, msg_type, topic: str, callback) -> None:
    """
    Subscribe ``callback`` (``guarded``) to the serialized ``msg_type`` messages of ``topic``.

    A raw subscription with the workbench topic's QoS (``qos``): the callback gets CDR bytes.
    """
    profile = qos.DESIRED_QOS if topic == qos.DESIRED else qos.CONTROL_QOS
    node.create_subscription(msg_type, topic, guarded(node, callback), profile, raw=True)


def guarded(node, callback):
    """
    Return ``callback`` wrapped so that no exception escapes into the executor.

    An exception is logged (throttled) instead.
    """

    def wrapper(*args):
        try:
            return callback(*args)
        except Exception as error:  # noqa: BLE001 - a callback must never take the node down
            node.get_logger().error(
                f'{callback.__name__} failed: {type(error).__name__}: {error}',
                throttle_duration_sec=1.0,
            )

    wrapper.__name__ = callback.__name__
    return wrapper
