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
    """Apply a 4x4 transform to (N, 3) points (computed in float64, returned in the input's float dtype).

    Compiled, on one thread: numpy's ``@`` hands an (N, 3) x (3, 3) product to multithreaded BLAS, whose spinning
    threads then compete with the numba kernels that follow (evaluate-map's radius search ran at half speed), and
    whose result depends on the CPU's BLAS kernel (FMA or not). Here R p + t is summed left to right, as in every
    compiled kernel that moves points (`geometry.compiled.apply_rigid`), on every machine.
    """
    from .compiled import transform_rows  # numba stays a lazy import of the package

    pts = np.asarray(xyz)
    dtype = pts.dtype if np.issubdtype(pts.dtype, np.floating) else np.float64
    pose = np.ascontiguousarray(T, dtype=np.float64)
    if pose.shape != (4, 4) or pts.ndim != 2 or pts.shape[1] < 3:
        raise ValueError(f"transform_points needs a 4x4 pose and (N, >=3) points, got {pose.shape} and {pts.shape}")
    out = transform_rows(pose, np.ascontiguousarray(pts[:, :3], dtype=np.float64))
    return out.astype(dtype, copy=False)
