"""
Message conversions, ROS parameter helpers,
rosbag2-compatible MCAP recording, reading and replay.
"""
