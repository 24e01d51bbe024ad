"""Point-cloud messages: ROS PointCloud2 (pointcloud2) with the point layouts of each driver (point_layouts),
Foxglove PointCloud (foxglove_cloud), and the ROS message types read and written (messages)."""
