"""Per-pair pose refinement: projective point-to-plane ICP of one scan against another's range image (numpy).

The visibility test trusts the relative pose of every pair to about a pixel; odometry's first scans and its drift
can be off by decimetres, which turns static surfaces into "seen through". A few Gauss-Newton steps on the static
majority (robust weights, a shrinking inlier band) fix that before the test runs.
"""

from __future__ import annotations

import numpy as np

from ..geometry.compiled import apply_rigid, rigid_rows
from ..native.jit import numba
from ..projection.numba_fast import fast_uv, floor_uv
from ..projection.numba_fast import pixel_libm as _pixel
from ..projection.spherical import numpy_pixel
from ..sensors.model import Sensor

_PIXEL = numpy_pixel()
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


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _normal_equations(
    xyz: np.ndarray,
    Tc: np.ndarray,
    qimage: np.ndarray,
    qnormals: np.ndarray,
    fov_up: float,
    fov_down: float,
    max_range: float,
    band: float,
) -> tuple[np.ndarray, np.ndarray, int]:  # pragma: no cover - compiled
    """One Gauss-Newton step's weighted point-to-plane normal equations (A^T W A, A^T W d) and inlier count:
    the loop form of `refine_pose_numpy`'s step, summed in point order."""
    H, W = qimage.shape[1], qimage.shape[2]
    AtA = np.zeros((6, 6))
    Atd = np.zeros(6)
    s2 = (band / 3.0) ** 2
    inliers = 0
    npts = xyz.shape[0]
    t = rigid_rows(Tc)
    flat = xyz.reshape(-1)
    rows = np.empty(npts, dtype=np.int32)
    cols = np.empty(npts, dtype=np.int32)
    for i in range(npts):  # vectorised: the pixels with the branch-free angles; near a pixel edge: libm below
        qx, qy, qz = apply_rigid(flat[3 * i], flat[3 * i + 1], flat[3 * i + 2], t)
        _, v, u, valid = fast_uv(qx, qy, qz, fov_up, fov_down, H, W, 0.0, max_range)
        rr, cc, near = floor_uv(v, u, H, W)
        rows[i] = (np.int32(-2) if near else rr) if valid else np.int32(-1)
        cols[i] = cc
    for i in range(npts):  # in point order, as the numpy steps sum
        if rows[i] == -1:
            continue
        qx, qy, qz = apply_rigid(xyz[i, 0], xyz[i, 1], xyz[i, 2], t)
        r, c = rows[i], cols[i]
        if r == -2:
            _, v, u, valid = _pixel(qx, qy, qz, fov_up, fov_down, H, W, 0.0, max_range)
            if not valid:
                continue
            r, c = int(v), int(u)
        if not qimage[0, r, c] > 0:
            continue
        nx, ny, nz = float(qnormals[r, c, 0]), float(qnormals[r, c, 1]), float(qnormals[r, c, 2])
        if np.isnan(nx):
            continue
        dx = qx - float(qimage[1, r, c])
        dy = qy - float(qimage[2, r, c])
        dz = qz - float(qimage[3, r, c])
        d = nx * dx + ny * dy + nz * dz
        if not (abs(d) < band and np.sqrt(dx * dx + dy * dy + dz * dz) < 2.0 * band):
            continue
        inliers += 1
        # a tuple (registers) rather than an array (memory): the same products, a quarter faster
        a = (qy * nz - qz * ny, qz * nx - qx * nz, qx * ny - qy * nx, np.float64(nx), np.float64(ny), np.float64(nz))
        w = s2 / (s2 + d * d) ** 2 * s2  # Geman-McClure weight
        for m in range(6):
            wa = w * a[m]
            Atd[m] += wa * d
            for n in range(6):
                AtA[m, n] += wa * a[n]
    return AtA, Atd, inliers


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
    """`refine_pose_numpy` with each step's normal equations summed by a compiled loop (several times faster)."""
    T0 = np.asarray(T, dtype=np.float64)
    Tc = T0.copy()
    inliers = 0
    pts = np.ascontiguousarray(xyz, dtype=np.float64)
    img = np.ascontiguousarray(query_image, dtype=np.float32)
    nrm = np.ascontiguousarray(query_normals, dtype=np.float32)
    for band in bands:
        AtA, Atd, inliers = _normal_equations(pts, Tc, img, nrm, sensor.fov_up_rad, sensor.fov_down_rad,
                                              float(sensor.max_range), float(band))  # fmt: skip
        if inliers < min_inliers:
            return T0, inliers
        try:
            x = np.linalg.solve(AtA + 1e-6 * np.eye(6), -Atd)
        except np.linalg.LinAlgError:
            return T0, inliers
        Tc = _exp(x[:3], x[3:]) @ Tc
        if np.linalg.norm(Tc[:3, 3] - T0[:3, 3]) > max_step:
            return T0, 0
    return Tc, inliers


def refine_pose_numpy(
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
    for band in bands:
        q = xyz @ Tc[:3, :3].T + Tc[:3, 3]
        _, v, u, valid = _PIXEL(q[:, 0], q[:, 1], q[:, 2], sensor.fov_up_rad, sensor.fov_down_rad, H, W, 0.0,
                                sensor.max_range)  # fmt: skip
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
