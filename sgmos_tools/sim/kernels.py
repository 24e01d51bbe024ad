"""Per-ray loops of the simulated LiDAR, compiled with numba (single-threaded, so results never depend on the
number of cores): ray construction and the sensor model applied to the hits."""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def make_rays(local: np.ndarray, R: np.ndarray, origin: np.ndarray, out: np.ndarray) -> None:
    """out[k] = (origin, R @ local[k]) as float32 rays for Open3D."""
    for k in range(local.shape[0]):
        x, y, z = local[k, 0], local[k, 1], local[k, 2]
        out[k, 0] = origin[0]
        out[k, 1] = origin[1]
        out[k, 2] = origin[2]
        out[k, 3] = R[0, 0] * x + R[0, 1] * y + R[0, 2] * z
        out[k, 4] = R[1, 0] * x + R[1, 1] * y + R[1, 2] * z
        out[k, 5] = R[2, 0] * x + R[2, 1] * y + R[2, 2] * z


@numba.njit(cache=True)
def make_rays_sweep(local: np.ndarray, Rs: np.ndarray, origins: np.ndarray, H: int, out: np.ndarray) -> None:
    """Like :func:`make_rays` with one pose per column (rays in column-major order, H per column)."""
    for k in range(local.shape[0]):
        c = k // H
        x, y, z = local[k, 0], local[k, 1], local[k, 2]
        out[k, 0] = origins[c, 0]
        out[k, 1] = origins[c, 1]
        out[k, 2] = origins[c, 2]
        out[k, 3] = Rs[c, 0, 0] * x + Rs[c, 0, 1] * y + Rs[c, 0, 2] * z
        out[k, 4] = Rs[c, 1, 0] * x + Rs[c, 1, 1] * y + Rs[c, 1, 2] * z
        out[k, 5] = Rs[c, 2, 0] * x + Rs[c, 2, 1] * y + Rs[c, 2, 2] * z


@numba.njit(cache=True)
def sensor_model(
    t_hit: np.ndarray,
    normal: np.ndarray,
    rays: np.ndarray,
    albedo: np.ndarray,
    g_range: np.ndarray,
    g_int: np.ndarray,
    u_drop: np.ndarray,
    local: np.ndarray,
    params: np.ndarray,
    points: np.ndarray,
    ray_out: np.ndarray,
) -> int:
    """Hits -> points: range noise, intensity from albedo and incidence, dropouts, range limits.

    params: range_std, dropout, dark_dropout, dark, far_dropout, intensity_std, max_range, min_range.
    Writes kept points (sensor frame) and their ray indices; returns how many were kept.
    """
    range_std, dropout, dark_dropout, dark = params[0], params[1], params[2], params[3]
    far_dropout, intensity_std, max_range, min_range = params[4], params[5], params[6], params[7]
    n = 0
    for k in range(t_hit.shape[0]):
        th = t_hit[k]
        if not (th <= max_range):  # also drops misses (inf) and NaN
            continue
        cos = abs(normal[k, 0] * rays[k, 3] + normal[k, 1] * rays[k, 4] + normal[k, 2] * rays[k, 5])
        inten = albedo[k] * cos + intensity_std * g_int[k]
        inten = min(max(inten, 0.0), 1.0)
        g = min(max(g_range[k], -3.0), 3.0)
        r = np.float64(th) + np.float64(g) * range_std
        frac = th / max_range
        p = dropout + far_dropout * frac * frac
        if inten < dark:
            p += dark_dropout
        if r <= min_range or u_drop[k] < p:
            continue
        points[n, 0] = local[k, 0] * r
        points[n, 1] = local[k, 1] * r
        points[n, 2] = local[k, 2] * r
        points[n, 3] = inten
        ray_out[n] = k
        n += 1
    return n


def warm_up() -> None:
    """Compile (or load from cache) the kernels on tiny inputs."""
    local = np.zeros((1, 3))
    rays = np.zeros((1, 6), dtype=np.float32)
    make_rays(local, np.eye(3), np.zeros(3), rays)
    make_rays_sweep(local, np.eye(3)[None], np.zeros((1, 3)), 1, rays)
    f = np.zeros(1, dtype=np.float32)
    sensor_model(
        np.full(1, math.inf, dtype=np.float32), np.zeros((1, 3), dtype=np.float32), rays, f, f, f, f, local,
        np.zeros(8), np.zeros((1, 4), dtype=np.float32), np.zeros(1, dtype=np.int64),
    )  # fmt: skip
