"""Shared by the network tests: run torch on one thread; a real KITTI scan with two earlier ones and their poses.

These tests use tiny tensors; on the shared 2-core runners torch's worker threads only wait for each other
(a width-4 forward pass took 3 s on 2 busy threads and 0.04 s on one).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch

from sgmos_tools.sensors import Sensor


@pytest.fixture(autouse=True)
def one_torch_thread() -> Iterator[None]:
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def kitti_scan_pair(kitti_seq: Path, sensor: Sensor) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Real KITTI scan 5 with the 1st and 3rd scans before it: (points, (3, 5, H, W) range images in ``sensor``,
    (2, 4, 4) relative poses T_k^0 from KITTI's poses), for the tests of the inputs that compare scans."""
    from sgmos_tools import project
    from sgmos_tools.geometry import relative_pose
    from sgmos_tools.io.kitti import calib_tr, camera_to_lidar, read_bin, read_calib, read_poses

    tr = calib_tr(read_calib(kitti_seq / "calib.txt"))
    poses = camera_to_lidar(read_poses(kitti_seq / "poses.txt"), tr)
    points = [read_bin(kitti_seq / "velodyne" / f"{i:06d}.bin") for i in (5, 4, 2)]  # current, 1st and 3rd before
    ranges = np.stack([project(p, sensor).image for p in points])
    rel = np.stack([relative_pose(poses[5], poses[i]) for i in (4, 2)])
    return points, ranges, rel
