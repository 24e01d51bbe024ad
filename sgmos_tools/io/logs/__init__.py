"""Robot logs as scan sources: the log source (source), its topics and poses (topics, poses), and one reader per
container (mcap, rosbag for ROS 2 .db3 and ROS 1 .bag, ros1_linear)."""
