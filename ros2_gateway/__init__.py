"""hcnav to ROS 2: an optional fourth host publishing hcnav's topics as ROS 2 messages on rmw_zenoh
keys, goals back; and the mapping and CDR that ``hcnav export-ros2`` uses for recordings.

Imports ``messages`` and ``runtime`` only. ``msgdefs`` (ROS 2 types, hashes, schemas), ``cdr``,
``mapping`` (the table and the conversions) and ``rmw_zenoh`` (keys, tokens, attachment) are pure;
``node`` and ``daemon`` are the shell; ``bag`` writes rosbag2 MCAP. See docs/ros2.md.
"""
