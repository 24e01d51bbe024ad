"""An independent reference of the range-image projection, written from method.md section 2 alone.

Nothing here comes from ``sgmos_tools.projection``: the row/column formula is spelled out again with numpy
(``reference_pixels``) and once more per point with plain ``math`` (``reference_pixel_math``, which checks the numpy
version), so an error in the shared formula shows as a difference instead of being copied into the expectation.
The closest point wins its pixel; exact range ties go to the later point (the kernel's documented tie rule).
"""

from __future__ import annotations

import math

import numpy as np

from sgmos_tools.sensors import Sensor


def _angles(sensor: Sensor) -> tuple[float, float]:
    """fov_up, fov_down in radians, from the sensor's degrees."""
    deg = math.pi / 180.0
    return sensor.fov_up * deg, sensor.fov_down * deg


def reference_uv(
    x: np.ndarray, y: np.ndarray, z: np.ndarray, sensor: Sensor
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(r, v, u) of method.md before floor and clamp: v = (1 - (pitch - fov_down) / fov) H, u = (1 - yaw / pi) W / 2."""
    x, y, z = (np.asarray(a, dtype=np.float64) for a in (x, y, z))
    fov_up, fov_down = _angles(sensor)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        r = np.sqrt(x * x + y * y + z * z)
        yaw = np.arctan2(y, x)
        pitch = np.arcsin(np.clip(z / r, -1.0, 1.0))
        u = 0.5 * (1.0 - yaw / np.pi) * sensor.W
        v = (1.0 - (pitch - fov_down) / (fov_up - fov_down)) * sensor.H
    return r, v, u


def reference_valid(r: np.ndarray, sensor: Sensor) -> np.ndarray:
    """A point counts when its range is finite, non-zero and within [min_range, max_range]."""
    with np.errstate(invalid="ignore"):
        return np.isfinite(r) & (r > 0) & (r > sensor.min_range) & (r <= sensor.max_range)


def reference_rows_cols(
    x: np.ndarray, y: np.ndarray, z: np.ndarray, sensor: Sensor
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(r, row, col, valid) per point: floor, clamp to the image; row/col -1 for points that do not count."""
    r, v, u = reference_uv(x, y, z, sensor)
    valid = reference_valid(r, sensor)
    row = np.full(r.shape, -1, dtype=np.int32)
    col = np.full(r.shape, -1, dtype=np.int32)
    row[valid] = np.clip(np.floor(v[valid]), 0, sensor.H - 1).astype(np.int32)
    col[valid] = np.clip(np.floor(u[valid]), 0, sensor.W - 1).astype(np.int32)
    return r, row, col, valid


def reference_pixels(points: np.ndarray, sensor: Sensor) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """reference_rows_cols of an (N, >=3) float32 scan."""
    pts = np.asarray(points, dtype=np.float32)
    return reference_rows_cols(pts[:, 0], pts[:, 1], pts[:, 2], sensor)


def reference_pixel_math(x: float, y: float, z: float, sensor: Sensor) -> tuple[int, int]:
    """One point's (row, col) with plain ``math``, or (-1, -1) when it does not count."""
    r = math.sqrt(x * x + y * y + z * z)
    if not (math.isfinite(r) and r > 0 and r > sensor.min_range and r <= sensor.max_range):
        return -1, -1
    fov_up, fov_down = _angles(sensor)
    yaw = math.atan2(y, x)
    pitch = math.asin(min(1.0, max(-1.0, z / r)))
    u = 0.5 * (1.0 - yaw / math.pi) * sensor.W
    v = (1.0 - (pitch - fov_down) / (fov_up - fov_down)) * sensor.H
    row = min(sensor.H - 1, max(0, math.floor(v)))
    col = min(sensor.W - 1, max(0, math.floor(u)))
    return int(row), int(col)


def reference_project(points: np.ndarray, sensor: Sensor) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(image, index, row, col) computed the slow, obvious way: farthest first, so the closest point is written last."""
    pts = np.asarray(points, dtype=np.float32)
    r, row, col, valid = reference_pixels(pts, sensor)
    idx = np.nonzero(valid)[0]
    # farthest first, so the closest point is assigned last and wins; stable keeps ties in point order (later wins)
    order = idx[np.argsort(-r[idx], kind="stable")]
    index = np.full((sensor.H, sensor.W), -1, dtype=np.int32)
    index[row[order], col[order]] = order
    image = np.zeros((5, sensor.H, sensor.W), dtype=np.float32)
    image[0] = -1.0
    hit = index >= 0
    winners = index[hit]
    image[0][hit] = r[winners].astype(np.float32)
    for c in range(4):
        image[1 + c][hit] = pts[winners, c]
    return image, index, row, col
