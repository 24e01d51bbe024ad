"""Per-pair pose refinement: projective point-to-plane ICP of one scan against another's range image (numpy).

The visibility test trusts the relative pose of every pair to about a pixel; odometry's first scans and its drift
can be off by decimetres, which turns static surfaces into "seen through". A few Gauss-Newton steps on the static
majority (robust weights, a shrinking inlier band) fix that before the test runs.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..projection.modes import pixel_function
from ..sensors import Sensor

REFINE_BANDS = (2.0, 1.0, 1.0, 1.0, 0.5, 0.25)  # inlier band of each Gauss-Newton step, metres


def _exp(omega: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """4x4 rigid transform of a rotation vector and a translation (Rodrigues)."""
    theta = float(np.linalg.norm(omega))
    K = np.array([[0.0, -omega[2], omega[1]], [omega[2], 0.0, -omega[0]], [-omega[1], omega[0], 0.0]])
    if theta < 1e-12:
        R = np.eye(3) + K
    else:
        R = np.eye(3) + np.sin(theta) / theta * K + (1 - np.cos(theta)) / theta**2 * (K @ K)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, tau
    return T


def refine_pose(
    xyz: np.ndarray,
    T: np.ndarray,
    query_image: np.ndarray,
    query_normals: np.ndarray,
    sensor: Sensor,
    *,
    bands: tuple[float, ...] = REFINE_BANDS,
    min_inliers: int = 200,
    max_step: float = 1.0,
) -> tuple[np.ndarray, int]:
    """(refined T (query <- target), inliers of the last step) for target points ``xyz`` (N, 3).

    Each step projects the points into the query image, pairs each with the query point of its pixel, and solves
    the point-to-plane least squares for a small motion, keeping pairs within the step's band (metres) and
    down-weighting large residuals (Geman-McClure). Falls back to the given pose when too few pairs agree or a
    step would move it by more than ``max_step`` metres.
    """
    H, W = query_image.shape[1:]
    qxyz = np.moveaxis(query_image[1:4], 0, -1)
    qrng = query_image[0]
    T0 = np.asarray(T, dtype=np.float64)
    Tc = T0.copy()
    inliers = 0
    sized = sensor if (H, W) == (sensor.H, sensor.W) else sensor.with_resolution(H, W)
    pixel = pixel_function(replace(sized, min_range=0.0))
    for band in bands:
        q = xyz @ Tc[:3, :3].T + Tc[:3, 3]
        _, v, u, valid = pixel(q[:, 0], q[:, 1], q[:, 2])
        v, u = v.astype(np.int64), u.astype(np.int64)
        ok = valid & (qrng[v, u] > 0)
        n = query_normals[v, u]
        ok &= ~np.isnan(n[:, 0])
        c = qxyz[v, u]
        diff = q - c
        d = np.einsum("ij,ij->i", n, diff)
        ok &= (np.abs(d) < band) & (np.linalg.norm(diff, axis=1) < 2.0 * band)
        inliers = int(ok.sum())
        if inliers < min_inliers:
            return T0, inliers
        qo, no, do = q[ok], n[ok].astype(np.float64), d[ok]
        A = np.concatenate([np.cross(qo, no), no], axis=1)  # d(d)/d(omega, tau)
        s2 = (band / 3.0) ** 2
        w = s2 / (s2 + do**2) ** 2 * s2  # Geman-McClure weights
        Aw = A * w[:, None]
        try:
            x = np.linalg.solve(Aw.T @ A + 1e-6 * np.eye(6), -(Aw.T @ do))
        except np.linalg.LinAlgError:
            return T0, inliers
        Tc = _exp(x[:3], x[3:]) @ Tc
        if np.linalg.norm(Tc[:3, 3] - T0[:3, 3]) > max_step:
            return T0, 0
    return Tc, inliers


def coarse_image(image: np.ndarray, sensor: Sensor, max_cols: int = 512) -> tuple[np.ndarray, Sensor]:
    """The range image at no more than ``max_cols`` columns (nearest valid return of each group of columns), and
    the matching sensor: refinement needs no more detail, and keeping ~100 of them in memory stays cheap."""
    k = max(1, sensor.W // max_cols)
    if k == 1 or sensor.W % k or (sensor.W // k) % 16:
        return np.asarray(image, dtype=np.float32), sensor
    C, H, W = image.shape
    groups = np.asarray(image, dtype=np.float32).reshape(C, H, W // k, k)
    rng = np.where(groups[0] > 0, groups[0], np.inf)
    pick = np.argmin(rng, axis=-1)[None, ..., None]
    out = np.take_along_axis(groups, np.broadcast_to(pick, (C, H, W // k, 1)), axis=-1)[..., 0]
    return np.ascontiguousarray(out), sensor.with_resolution(W=W // k)
