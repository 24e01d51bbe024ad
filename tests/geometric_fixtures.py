"""Small simulated SemanticKITTI sequences for the geometric-detector and run tests (SIM helper's Python API)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sgmos_tools.io.kitti import write_bin, write_calib, write_label, write_poses, write_times


def sim_kitti_sequence(out: Path, *, seed: int, frames: int, sensor: str = "hdl64-512") -> Path:
    """Render ``frames`` scans of the seed's scene into ``out`` (velodyne/, labels/, poses.txt, calib.txt)."""
    from sgmos_tools.sim import Simulator, build_scene

    sim = Simulator(build_scene(seed=seed), sensor)
    poses = []
    for i in range(frames):
        points, labels, pose = sim.render(i)
        write_bin(out / "velodyne" / f"{i:06d}.bin", points)
        write_label(out / "labels" / f"{i:06d}.label", labels)
        poses.append(pose)
    write_poses(out / "poses.txt", np.asarray(poses))  # identity Tr: camera frame = LiDAR frame
    write_calib(out / "calib.txt", {"Tr": np.eye(4)})
    write_times(out / "times.txt", np.arange(frames) / sim.rate)
    return out
