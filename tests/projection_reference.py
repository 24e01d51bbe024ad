"""A plain numpy reference of the range-image projection: argsort by descending range, then assign."""

from __future__ import annotations

import numpy as np

from sgmos_tools.projection.spherical import numpy_pixel
from sgmos_tools.sensors import Sensor


def reference_project(points: np.ndarray, sensor: Sensor) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(image, index, row, col) computed the slow, obvious way."""
    pts = np.asarray(points, dtype=np.float32)
    x, y, z = (pts[:, i].astype(np.float64) for i in range(3))
    with np.errstate(invalid="ignore", over="ignore"):
        r, row, col, valid = numpy_pixel()(
            x, y, z, sensor.fov_up_rad, sensor.fov_down_rad, sensor.H, sensor.W, sensor.min_range, sensor.max_range
        )
    row = np.where(valid, row, -1).astype(np.int32)
    col = np.where(valid, col, -1).astype(np.int32)
    idx = np.nonzero(valid)[0]
    # farthest first, so the closest point is assigned last and wins; stable keeps ties in point order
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
