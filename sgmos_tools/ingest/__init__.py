"""From raw scans to a store's inputs: the checks every scan passes (scan_checks), per-point times (point_times)
and KISS-ICP odometry with KITTI's correction and drift reports (odometry)."""
