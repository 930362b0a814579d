"""The graph's interface without ROS: topic names, their message types, joint order and stamps.

Importable where rclpy is not (offline analysis); ``qos`` and ``conversions`` build on it.
"""
from __future__ import annotations

from cyl_sim.model import joint_order  # noqa: F401  (re-exported: part of the interface)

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


def stamp_to_ns(stamp) -> int:
    """builtin_interfaces Time or Duration (anything with sec and nanosec) to integer nanoseconds."""
    return stamp.sec * NS_PER_S + stamp.nanosec
