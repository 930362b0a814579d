"""
Recorded runs back to RunRecords and metrics, without ROS: reads the recorder's MCAP bags.

A bag holds /joint_states (sensor_msgs/JointState: header.stamp = t_k, position q, velocity dq,
effort = the torque applied over the period that ended at t_k), /joint_commands (JointState:
header.stamp = the stamp of the state it answers, effort = tau_k) and /desired
(trajectory_msgs/JointTrajectory windows: each point at header.stamp + time_from_start carries q_d,
dq_d, ddq_d). The messages are joined by stamp in integer nanoseconds: a tick is a state stamp that
has both a command and a desired.

A recording that misses part of its run says so: ``read_record`` warns (IncompleteRecordingWarning)
and returns what the bag lacks when it is truncated (its recorder was killed), starts after the
run's first tick (t = 0), skips ticks, or ends before the run's last tick (the last /desired point:
the trajectory node publishes the run's points ahead, up to its end); ``analyze_bag`` puts it in
the metrics row as ``incomplete``.

Messages are deserialised as ``bag_reader.read_messages`` does, by rosbags'
``Typestore.deserialize_cdr`` with its built-in Jazzy type store, so neither rclpy nor the ROS
message packages are needed. It was the fastest of the three on a 10 s, 1 kHz bag (10k states,
10k commands, 51 windows of 200 points): rosbags 0.28 s, rclpy.serialization 0.35 s, mcap_ros2
0.38 s. It takes CDR payloads as they travel, which the recorder stores;
``rclpy.serialization.serialize_message`` output carries trailing padding that it refuses
(``SerdeError``).
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
import warnings

from cyl_msgs_util import interface
from cyl_msgs_util.bag_reader import bag_info, bag_metadata, decode, read_bag
from cyl_sim.integrator import seconds
import numpy as np

from .engine import RunRecord


TOPIC_TYPES = {
    topic: interface.TOPIC_TYPES[topic]
    for topic in (interface.JOINT_STATES, interface.JOINT_COMMANDS, interface.DESIRED)
}


@functools.lru_cache(maxsize=None)
def _joint_order(names: tuple) -> list:
    """
    Return ``interface.joint_order``, cached per name tuple.

    ValueError unless ``names`` is a permutation of joint1..3.
    """
    order = interface.joint_order(names)
    if order is None:
        raise ValueError(
            f'joint names must be a permutation of {list(interface.JOINT_NAMES)}, got '
            f'{list(names)}'
        )
    return order


def _ordered(values: np.ndarray, order: list | None) -> np.ndarray:
    """
    Return a per-joint field in joint1..3 order.

    An empty field (a command's position, say) stays empty; ValueError for another length.
    """
    if len(values) not in (0, len(order)):
        raise ValueError(f'a per-joint field has {len(values)} entries, not {len(order)}')
    return values if len(values) == 0 else values[order]


def _check_types(message, path) -> None:
    expected = TOPIC_TYPES[message.topic]
    if message.type_name != expected:
        raise ValueError(f'{path}: {message.topic} must be {expected}, got {message.type_name!r}')


def _read_topics(path) -> dict:
    """
    Return {topic: [deserialised messages]} of the bag's three topics.

    Each topic's messages are in the order they were recorded (a repeated stamp's last one is
    the last received); a TruncatedBagWarning passes through.
    """
    messages = {topic: [] for topic in TOPIC_TYPES}
    for message in read_bag(path, topics=TOPIC_TYPES, ordered=False):
        _check_types(message, path)
        messages[message.topic].append(decode(message, path))
    return messages


def _joint_states(messages) -> dict:
    """
    Return {stamp [ns]: (position, velocity, effort)} in joint1..3 order.

    A repeated stamp keeps its last message.
    """
    by_stamp = {}
    for msg in messages:
        order = _joint_order(tuple(msg.name))
        by_stamp[interface.stamp_to_ns(msg.header.stamp)] = (
            _ordered(msg.position, order),
            _ordered(msg.velocity, order),
            _ordered(msg.effort, order),
        )
    return by_stamp


def _desired(messages) -> dict:
    """{stamp [ns]: (q_d, dq_d, ddq_d)} of every point of every /desired window."""
    by_stamp = {}
    for msg in messages:
        order = _joint_order(tuple(msg.joint_names))
        start = interface.stamp_to_ns(msg.header.stamp)
        for point in msg.points:
            by_stamp[start + interface.stamp_to_ns(point.time_from_start)] = (
                _ordered(point.positions, order),
                _ordered(point.velocities, order),
                _ordered(point.accelerations, order),
            )
    return by_stamp


def _regular_steps(ticks: np.ndarray) -> np.ndarray:
    """
    Return, for each pair of consecutive ticks [ns], whether they are one control period apart.

    The control period is the smallest spacing.
    """
    steps = np.diff(ticks)
    return steps == steps.min() if steps.size else np.zeros(0, dtype=bool)


class IncompleteRecordingWarning(UserWarning):
    """A bag does not hold its whole run: its metrics are those of the part recorded."""


def _missing(span_ns: int, ticks: np.ndarray) -> str:
    """Return how many ticks of the smallest spacing fit in ``span_ns``, as words."""
    steps = np.diff(ticks)
    return f'{span_ns // int(steps.min())} ticks missing' if steps.size else 'ticks missing'


def recording_problems(path, ticks: np.ndarray, regular: np.ndarray, run_end_ns: int) -> list:
    """
    Return what the recording of the joined ticks [ns] lacks, one sentence each.

    ``run_end_ns`` is the last desired point: the run's last tick, or later when the run was cut
    short.
    """
    problems = []
    if bag_info(path)['truncated']:
        problems.append('the bag is truncated (was its recorder killed?): complete chunks only')
    if ticks[0] > 0:
        problems.append(
            f"starts at t = {seconds(int(ticks[0])):g} s, after the run's first tick (t = 0): "
            + _missing(int(ticks[0]), ticks)
        )
    if not regular.all():
        steps = np.diff(ticks)
        missing = int(np.sum(steps[~regular] // steps.min() - 1))
        first_gap = int(ticks[np.flatnonzero(~regular)[0]])
        problems.append(
            f'{missing} ticks missing between t = {seconds(int(ticks[0])):g} s and '
            f'{seconds(int(ticks[-1])):g} s (first gap after t = {seconds(first_gap):g} s); '
            f'analysing the {ticks.size} complete ticks'
        )
    if ticks[-1] < run_end_ns:
        problems.append(
            f"ends at t = {seconds(int(ticks[-1])):g} s, before the run's end (its desired points "
            f'reach t = {seconds(run_end_ns):g} s): at least '
            + _missing(run_end_ns - int(ticks[-1]), ticks)
        )
    return problems


def _warn_unapplied(
    path, ticks: np.ndarray, regular: np.ndarray, commanded: np.ndarray, applied: np.ndarray
) -> None:
    """
    Warn when a state's effort differs from the previous tick's command.

    The effort is the torque applied over the period before the state; the two differ, for
    example, when a free-running plant held a late command.
    """
    if applied.shape != commanded.shape:
        return  # states without effort: nothing to compare
    differs = regular & np.any(commanded[:-1] != applied[1:], axis=1)
    if differs.any():
        first = int(ticks[1:][differs][0])
        warnings.warn(
            f'{path}: in {int(differs.sum())} of {int(regular.sum())} periods the plant applied '
            f'a torque other than the command (first at t = {seconds(first):g} s; '
            "the plant's torque limit, a free-running plant's held command, or the scenario's "
            'actuator delay or saturation); the record holds both (tau, tau_applied)'
        )


def record_from_bag(path) -> RunRecord:
    """Return the RunRecord of ``read_record``."""
    return read_record(path)[0]


def read_record(path) -> tuple[RunRecord, list]:
    """
    Return the RunRecord of a recorded run and what its recording lacks (``recording_problems``).

    ``path`` is a bag directory or ``.mcap`` file of our recorder. Times are the tick stamps in
    s; q [rad, m, m], torques [N m, N, N]. Each problem is warned (IncompleteRecordingWarning); a
    truncated bag (TruncatedBagWarning too) is analysed up to its last complete chunk. ValueError
    naming the bag when no tick has a state, a command and a desired or a message's joints do not
    read; a corrupt bag is a BagError.
    """
    messages = _read_topics(path)
    try:
        states = _joint_states(messages[interface.JOINT_STATES])
        commands = _joint_states(messages[interface.JOINT_COMMANDS])
        desired = _desired(messages[interface.DESIRED])
    except ValueError as error:  # a message whose joints do not read
        raise ValueError(f'{path}: {error}') from None
    tick_stamps = sorted(states.keys() & commands.keys() & desired.keys())
    if not tick_stamps:
        raise ValueError(
            f'{path}: no tick has a state, a command and a desired ({len(states)} states, '
            f'{len(commands)} commands, {len(desired)} desired points)'
        )
    ticks = np.array(tick_stamps, dtype=np.int64)
    regular = _regular_steps(ticks)
    problems = recording_problems(path, ticks, regular, max(desired))
    for problem in problems:
        warnings.warn(f'{path}: {problem}', IncompleteRecordingWarning)
    q, dq, applied = (np.array(field) for field in zip(*(states[tick] for tick in tick_stamps)))
    q_d, dq_d, ddq_d = (np.array(field) for field in zip(*(desired[tick] for tick in tick_stamps)))
    tau = np.array([commands[tick][2] for tick in tick_stamps])
    _warn_unapplied(path, ticks, regular, tau, applied)
    time = np.array([seconds(tick) for tick in tick_stamps])
    record = RunRecord(
        time=time,
        q=q,
        dq=dq,
        q_d=q_d,
        dq_d=dq_d,
        ddq_d=ddq_d,
        tau=tau,
        tau_applied=applied if applied.shape == tau.shape else None,
    )
    return record, problems


def run_name(path) -> str:
    """Return a bag's run name: its directory's name, or a lone ``.mcap`` file's stem."""
    path = Path(path)
    return path.name if path.is_dir() else path.stem


#: The run-describing fields of a metrics row (experiments.RunSpec.describe), None when a bag does
#: not say.
DESCRIPTION_KEYS = ('controller', 'mode', 'k', 'c', 'scenario', 'uncertain', 'torque_limit')


def run_description(path) -> dict:
    """
    Return what the run was, from a bag directory's ``metadata.yaml`` custom_data.

    Its values are JSON values, as ``pipeline.run_spec_recorded`` writes them; {} for a lone
    ``.mcap`` or a bag without it.
    """
    custom = (bag_metadata(path) or {}).get('custom_data') or {}
    try:
        return {key: json.loads(value) for key, value in custom.items()}
    except (AttributeError, TypeError, ValueError):
        return {}


def analyze_bag(path):
    """
    Return (record, metrics row) of one bag.

    The row has DESCRIPTION_KEYS (from the bag, else None), name, bag, the metrics and
    ``incomplete`` (``metrics_of_recording``).
    """
    record, problems = read_record(path)
    row = (
        dict.fromkeys(DESCRIPTION_KEYS)
        | run_description(path)
        | {'name': run_name(path), 'bag': str(path)}
    )
    if row['torque_limit'] is not None:
        record.torque_limit = tuple(row['torque_limit'])
    return record, row | metrics_of_recording(record, problems)


def metrics_of_recording(record: RunRecord, problems: list) -> dict:
    """Return the record's metrics and ``incomplete``: None, or what the recording lacks."""
    return record.metrics() | {'incomplete': '; '.join(problems) or None}


def analyze_bags(paths) -> list[dict]:
    """One metrics row per bag (``analyze_bag``)."""
    return [analyze_bag(path)[1] for path in paths]
