"""Trajectories in the TUM RGB-D format (``timestamp tx ty tz qx qy qz qw`` per line), which evo reads directly.

Timestamps are the scan times in seconds; the pose is the LiDAR pose (world <- sensor) the store holds, so
``evo_traj tum STORE/poses.tum`` and ``evo_ape tum ref.tum STORE/poses.tum`` work on any store.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .atomic import atomic_write_text
from .ros.messages import matrix_to_quaternion


def format_tum(times: np.ndarray, poses: np.ndarray) -> str:
    """TUM lines of ``poses`` (N, 4, 4) at ``times`` (N,): quaternion with w >= 0, 17 significant digits."""
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    poses = np.asarray(poses, dtype=np.float64)
    if poses.shape != (times.shape[0], 4, 4):
        raise ValueError(f"{times.shape[0]} times but poses of shape {poses.shape}")
    lines = []
    for t, P in zip(times, poses, strict=True):
        q = matrix_to_quaternion(P[:3, :3])
        q = -q if q[3] < 0 else q  # q and -q are the same rotation; one sign makes files comparable
        values = [t, *P[:3, 3], *q]
        lines.append(" ".join(f"{v:.17g}" for v in values))
    return "\n".join(lines) + ("\n" if lines else "")


def write_tum(path: str | Path, times: np.ndarray, poses: np.ndarray) -> None:
    """Write a TUM trajectory atomically."""
    atomic_write_text(path, format_tum(times, poses))
