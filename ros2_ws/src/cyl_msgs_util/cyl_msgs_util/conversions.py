"""
Conversions between the workbench's messages and numpy arrays; stamps as integer nanoseconds.

/joint_states and /joint_commands are sensor_msgs/JointState (q1 rad, q2 and q3 m; effort N m or
N); /desired is trajectory_msgs/JointTrajectory whose points carry q_d, dq_d, ddq_d at header.stamp
+ time_from_start.
"""

from __future__ import annotations

from builtin_interfaces.msg import Duration, Time
import numpy as np
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from .interface import (  # noqa: F401 (JOINT_NAMES, joint_order, stamp_to_ns re-exported)
    header_of,
    JOINT_NAMES,
    joint_order,
    NS_PER_S,
    stamp_to_ns,
)


def ns_to_time(ns: int) -> Time:
    return Time(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def ns_to_duration(ns: int) -> Duration:
    return Duration(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def clock_msg(ns: int) -> Clock:
    return Clock(clock=ns_to_time(ns))


def joint_state_msg(
    ns: int, position=(), velocity=(), effort=(), run_id: str = ''
) -> JointState:
    """
    Return a JointState for joint1..3 stamped ``ns``, of run ``run_id`` (its header.frame_id).

    Empty fields stay empty (a command carries effort only).
    """
    msg = JointState()
    msg.header.stamp = ns_to_time(ns)
    msg.header.frame_id = run_id
    msg.name = list(JOINT_NAMES)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


def joint_state_arrays(msg: JointState):
    """
    Return (stamp_ns, q, dq, effort) of a state in joint1..3 order.

    Raises ValueError if its joint names are not ours.
    """
    order = joint_order(msg.name)
    if order is None:
        raise ValueError(
            f'joint names must be a permutation of {list(JOINT_NAMES)}, got {list(msg.name)}'
        )

    def field(values):
        return (
            np.asarray(values, dtype=float)[order]
            if len(values) == len(order)
            else np.asarray(values, float)
        )

    return (
        stamp_to_ns(msg.header.stamp),
        field(msg.position),
        field(msg.velocity),
        field(msg.effort),
    )


def desired_window_msg(
    start_ns: int, period_ns: int, samples, run_id: str = ''
) -> JointTrajectory:
    """
    Return a JointTrajectory stamped ``start_ns`` with one point per control tick.

    The points come from ``samples`` [(q_d, dq_d, ddq_d)]; header.frame_id is ``run_id``.
    """
    msg = JointTrajectory()
    msg.header.stamp = ns_to_time(start_ns)
    msg.header.frame_id = run_id
    msg.joint_names = list(JOINT_NAMES)
    points = []
    for i, (q_d, dq_d, ddq_d) in enumerate(samples):
        point = JointTrajectoryPoint()
        point.positions, point.velocities, point.accelerations = (
            q_d.tolist(),
            dq_d.tolist(),
            ddq_d.tolist(),
        )
        point.time_from_start = ns_to_duration(i * period_ns)
        points.append(point)
    msg.points = points
    return msg


def desired_points(msg: JointTrajectory):
    """
    Yield (stamp_ns, q_d, dq_d, ddq_d) for every point of a /desired message.

    The values are in joint1..3 order.
    """
    order = joint_order(msg.joint_names)
    if order is None:
        raise ValueError(
            f'joint names must be a permutation of {list(JOINT_NAMES)}, got '
            f'{list(msg.joint_names)}'
        )
    start = stamp_to_ns(msg.header.stamp)
    for point in msg.points:
        yield (
            start + stamp_to_ns(point.time_from_start),
            np.asarray(point.positions)[order],
            np.asarray(point.velocities)[order],
            np.asarray(point.accelerations)[order],
        )


def message_of_run(data: bytes, msg_type, run_id: str):
    """
    Return serialized ``data`` deserialised as ``msg_type`` if its header names run ``run_id``.

    None for a message of another run (not deserialised) and for bytes that are no ``msg_type``
    with a header: the node shells' fallback for bytes their ``wire`` codec does not read.
    """
    try:
        return deserialize_message(data, msg_type) if header_of(data)[1] == run_id else None
    except (ValueError, RuntimeError):  # not CDR with a header, or not of msg_type
        return None
