"""The ROS 2 bridge: tbsnav as a ROS 2 node (odometry, scans and commands in; replies, goals, paths out)."""
