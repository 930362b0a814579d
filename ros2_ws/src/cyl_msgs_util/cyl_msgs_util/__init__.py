"""
Message conversions, ROS parameter helpers and rosbag2 bags.

The bags are rosbag2-compatible MCAP: recording, reading and replay.
"""
