"""Rigid-transform helpers shared by odometry, ASA, the detector and map building."""

from __future__ import annotations

import numpy as np


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid 4x4 transform(s), exact for rotations: [R^T, -R^T t]."""
    T = np.asarray(T, dtype=np.float64)
    out = np.zeros_like(T)
    R = T[..., :3, :3]
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -(Rt @ T[..., :3, 3, None])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def relative_pose(T_w_0: np.ndarray, T_w_1: np.ndarray) -> np.ndarray:
    """T_1^0 = inv(T_w_0) @ T_w_1: takes points from the frame of scan 1 into the frame of scan 0."""
    return invert(T_w_0) @ np.asarray(T_w_1, dtype=np.float64)


def transform_points(T: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to (N, 3) points (computed in float64, returned in the input's float dtype)."""
    pts = np.asarray(xyz)
    out = pts[:, :3].astype(np.float64) @ T[:3, :3].T + T[:3, 3]
    return out.astype(pts.dtype if np.issubdtype(pts.dtype, np.floating) else np.float64, copy=False)
