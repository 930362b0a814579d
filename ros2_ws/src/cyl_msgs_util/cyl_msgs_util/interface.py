"""
The graph's interface without ROS: topic names, their message types, joint order and stamps.

Importable where rclpy is not (offline analysis); ``qos`` and ``conversions`` build on it.
"""

from __future__ import annotations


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
