"""Results where users look: a Foxglove layout for exported logs, and labelled point clouds (PLY / PCD) of scans."""
