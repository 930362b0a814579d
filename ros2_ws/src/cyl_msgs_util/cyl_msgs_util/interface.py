"""
The graph's interface without ROS: topic names, their message types, joint order and stamps.

Importable where rclpy is not (offline analysis); ``qos`` and ``conversions`` build on it.
"""

from __future__ import annotations

import struct


#: The joints, in the order of every per-joint array of the workbench: q1 base rotation [rad], q2
#: radial extension [m], q3 vertical stroke [m].
JOINT_NAMES = ('joint1', 'joint2', 'joint3')

JOINT_STATES = '/joint_states'
JOINT_COMMANDS = '/joint_commands'
DESIRED = '/desired'
CLOCK = '/clock'
DIAGNOSTICS = '/diagnostics'

TOPIC_TYPES = {
    JOINT_STATES: 'sensor_msgs/msg/JointState',
    JOINT_COMMANDS: 'sensor_msgs/msg/JointState',
    DESIRED: 'trajectory_msgs/msg/JointTrajectory',
    CLOCK: 'rosgraph_msgs/msg/Clock',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
}

NS_PER_S = 1_000_000_000


def joint_order(names) -> list | None:
    """
    Return the indices that put per-joint values named ``names`` in joint1..3 order.

    None unless ``names`` is a permutation of the joint names.
    """
    names = list(names)
    if names == list(JOINT_NAMES):
        return [0, 1, 2]
    if sorted(names) != sorted(JOINT_NAMES):
        return None
    return [names.index(name) for name in JOINT_NAMES]


def stamp_to_ns(stamp) -> int:
    """
    Convert a builtin_interfaces Time or Duration to integer nanoseconds.

    Anything with sec and nanosec converts.
    """
    return stamp.sec * NS_PER_S + stamp.nanosec


def header_of(cdr: bytes) -> tuple[int, str]:
    """
    Return (stamp [ns], frame_id) of a serialized message that begins with a std_msgs/Header.

    ``cdr`` is the CDR payload as a raw subscription receives it (a 4-byte encapsulation header,
    then the message). Raises ValueError for bytes too short or not CDR. The workbench's states,
    commands and desired carry the run's ``run_id`` as frame_id, so a run's messages are told from
    another's without deserialising.
    """
    if len(cdr) < 16 or cdr[0] != 0 or cdr[1] not in (0, 1):
        raise ValueError('not a CDR message with a header')
    order = '<' if cdr[1] == 1 else '>'
    sec, nanosec, length = struct.unpack_from(order + 'iII', cdr, 4)
    if length == 0 or 16 + length > len(cdr):
        raise ValueError('header.frame_id runs past the message')
    frame_id = cdr[16:15 + length].decode('utf-8', errors='replace')
    return sec * NS_PER_S + nanosec, frame_id
