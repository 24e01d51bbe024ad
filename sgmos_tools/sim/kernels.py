"""Per-ray loops of the simulated LiDAR, compiled with numba (single-threaded, so results never depend on the
number of cores): ray construction and the sensor model applied to the hits."""

from __future__ import annotations

import numpy as np

from ..native.jit import numba


@numba.njit(cache=True)
def make_rays(
    local: np.ndarray, R: np.ndarray, origin: np.ndarray, out: np.ndarray, local_origin: np.ndarray | None = None
) -> None:
    """out[k] = (origin + R @ local_origin[k], R @ local[k]) as float32 rays for Open3D (beam origins optional)."""
    for k in range(local.shape[0]):
        x, y, z = local[k, 0], local[k, 1], local[k, 2]
        ox, oy, oz = origin[0], origin[1], origin[2]
        if local_origin is not None:
            a, b, c = local_origin[k, 0], local_origin[k, 1], local_origin[k, 2]
            ox += R[0, 0] * a + R[0, 1] * b + R[0, 2] * c
            oy += R[1, 0] * a + R[1, 1] * b + R[1, 2] * c
            oz += R[2, 0] * a + R[2, 1] * b + R[2, 2] * c
        out[k, 0] = ox
        out[k, 1] = oy
        out[k, 2] = oz
        out[k, 3] = R[0, 0] * x + R[0, 1] * y + R[0, 2] * z
        out[k, 4] = R[1, 0] * x + R[1, 1] * y + R[1, 2] * z
        out[k, 5] = R[2, 0] * x + R[2, 1] * y + R[2, 2] * z


@numba.njit(cache=True)
def make_rays_sweep(
    local: np.ndarray,
    Rs: np.ndarray,
    origins: np.ndarray,
    H: int,
    out: np.ndarray,
    local_origin: np.ndarray | None = None,
) -> None:
    """Like :func:`make_rays` with one pose per column (rays in column-major order, H per column)."""
    for k in range(local.shape[0]):
        c = k // H
        x, y, z = local[k, 0], local[k, 1], local[k, 2]
        ox, oy, oz = origins[c, 0], origins[c, 1], origins[c, 2]
        if local_origin is not None:
            a, b, d = local_origin[k, 0], local_origin[k, 1], local_origin[k, 2]
            ox += Rs[c, 0, 0] * a + Rs[c, 0, 1] * b + Rs[c, 0, 2] * d
            oy += Rs[c, 1, 0] * a + Rs[c, 1, 1] * b + Rs[c, 1, 2] * d
            oz += Rs[c, 2, 0] * a + Rs[c, 2, 1] * b + Rs[c, 2, 2] * d
        out[k, 0] = ox
        out[k, 1] = oy
        out[k, 2] = oz
        out[k, 3] = Rs[c, 0, 0] * x + Rs[c, 0, 1] * y + Rs[c, 0, 2] * z
        out[k, 4] = Rs[c, 1, 0] * x + Rs[c, 1, 1] * y + Rs[c, 1, 2] * z
        out[k, 5] = Rs[c, 2, 0] * x + Rs[c, 2, 1] * y + Rs[c, 2, 2] * z


@numba.njit(cache=True, inline="always")
def _mix(x: np.uint64) -> np.uint64:
    """splitmix64: a counter-based generator, so ray k's random numbers depend only on (scan key, k)."""
    z = x + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@numba.njit(cache=True, inline="always")
def _uniform(key: np.uint64, counter: np.uint64) -> float:
    """A float in (0, 1]."""
    return (np.float64(_mix(key + counter) >> np.uint64(11)) + 1.0) * (1.0 / 9007199254740992.0)


@numba.njit(cache=True, inline="always")
def _normal(key: np.uint64, counter: np.uint64) -> float:
    """Unit-variance noise from one hash: the sum of its four 16-bit quarters as uniforms (Irwin-Hall, nearly
    Gaussian within +-3.46 sigma; a fraction of the cost of Box-Muller's log and cosine)."""
    h = _mix(key + counter)
    m = np.uint64(0xFFFF)
    total = np.float64(h & m) + np.float64((h >> np.uint64(16)) & m)
    total += np.float64((h >> np.uint64(32)) & m) + np.float64(h >> np.uint64(48))
    return (total / 65535.0 - 2.0) * 1.7320508075688772


@numba.njit(cache=True)
def sensor_model(
    t_hit: np.ndarray,
    normal: np.ndarray,
    rays: np.ndarray,
    albedo: np.ndarray,
    key: np.uint64,
    local: np.ndarray,
    params: np.ndarray,
    points: np.ndarray,
    ray_out: np.ndarray,
    local_origin: np.ndarray | None = None,
) -> int:
    """Hits -> points: range noise, intensity from albedo and incidence, dropouts, range limits.

    params: range_std, dropout, dark_dropout, dark, far_dropout, intensity_std, max_range, min_range. Random
    numbers come from ``key`` (one per scan) and the ray index, so they do not depend on which rays hit.
    Writes kept points (sensor frame; ``local_origin[k] + r * local[k]``) and their ray indices; returns how many
    were kept.
    """
    range_std, dropout, dark_dropout, dark = params[0], params[1], params[2], params[3]
    far_dropout, intensity_std, max_range, min_range = params[4], params[5], params[6], params[7]
    n = 0
    for k in range(t_hit.shape[0]):
        th = t_hit[k]
        if not (th <= max_range):  # also drops misses (inf) and NaN
            continue
        c = np.uint64(k) * np.uint64(3)
        g_range = _normal(key, c)
        g_int = _normal(key, c + np.uint64(1))
        u_drop = _uniform(key, c + np.uint64(2))
        cos = abs(normal[k, 0] * rays[k, 3] + normal[k, 1] * rays[k, 4] + normal[k, 2] * rays[k, 5])
        inten = min(max(albedo[k] * cos + intensity_std * g_int, 0.0), 1.0)
        r = np.float64(th) + min(max(g_range, -3.0), 3.0) * range_std
        frac = th / max_range
        p = dropout + far_dropout * frac * frac
        if inten < dark:
            p += dark_dropout
        if r <= min_range or r > max_range or u_drop < p:
            continue
        points[n, 0] = local[k, 0] * r
        points[n, 1] = local[k, 1] * r
        points[n, 2] = local[k, 2] * r
        if local_origin is not None:  # a beam origin off the sensor origin (Ouster): range counts from it
            points[n, 0] += local_origin[k, 0]
            points[n, 1] += local_origin[k, 1]
            points[n, 2] += local_origin[k, 2]
        points[n, 3] = inten
        ray_out[n] = k
        n += 1
    return n
