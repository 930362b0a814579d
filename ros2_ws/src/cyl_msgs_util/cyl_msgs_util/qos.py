"""QoS profiles of the workbench graph (topic names, from ``interface``, are re-exported here)."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .interface import CLOCK, DESIRED, DIAGNOSTICS, JOINT_COMMANDS, JOINT_STATES  # noqa: F401


#: state and command: every message matters (lockstep waits for each, the recorder keeps each), so
#: reliable with a history deep enough for one second at 1 kHz of a lagging reader before anything
#: could be overwritten
CONTROL_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
#: desired windows: late joiners get the recent windows
DESIRED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=4,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: /clock: reliable publisher, compatible with rclpy's best-effort time source subscription
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
