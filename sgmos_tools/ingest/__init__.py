"""From raw scans to a store's inputs: the checks every scan passes (scan_checks), per-point times (point_times),
one scan's deskew, projection and files (scan), the deskew twists of a sequence (deskew_plan) and KISS-ICP
odometry with KITTI's correction and drift reports (odometry)."""
