"""Spherical range-image projection (method.md section 2): one formula, numba and torch backends."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..native.guards import native_array
from ..sensors.model import Sensor


@dataclass(frozen=True)
class Projection:
    """A scan as a range image.

    image: (5, H, W) float32 range, x, y, z, intensity; empty pixels have range -1 and zeros elsewhere.
    index: (H, W) int32 index of the point that won each pixel, -1 when empty.
    row, col: (N,) int32 pixel of every point (winner or not), -1 for invalid points (NaN, Inf, zero range).
    """

    image: np.ndarray
    index: np.ndarray
    row: np.ndarray
    col: np.ndarray

    @property
    def valid_mask(self) -> np.ndarray:
        """(H, W) bool: pixels some point hit."""
        return self.index >= 0


def project(points: np.ndarray, sensor: Sensor, *, ring: np.ndarray | None = None) -> Projection:
    """Project an (N, 4) float32 scan (x, y, z, intensity) into the sensor's range image (numba, CPU).

    The sensor's ``projection`` picks the layout: 'uniform' (spherical.py) or 'beams' (beams.py, which takes
    each point's row from ``ring`` when given, else from the nearest beam of the table).
    """
    pts = np.asarray(points)
    if pts.ndim != 2 or pts.shape[1] < 4:
        raise InputError(None, f"points must have shape (N, 4), got {pts.shape}")
    # the numba kernels have no bounds checks: (N, 4) float32 C-contiguous in, outputs allocated here to fit
    pts = native_array(pts[:, :4], "projection points", dtype=np.float32, shape=(None, 4))
    H, W = sensor.H, sensor.W
    image = np.zeros((5, H, W), dtype=np.float32)
    image[0] = -1.0
    index = np.full((H, W), -1, dtype=np.int32)
    n = pts.shape[0]
    row = np.empty(n, dtype=np.int32)
    col = np.empty(n, dtype=np.int32)
    if sensor.projection == "beams":
        from .beams import table_args
        from .numba_beams import project_beams_kernel

        rings = np.full(n, -1.0) if ring is None else np.asarray(ring, dtype=np.float64).reshape(-1)
        if rings.shape[0] != n:
            raise InputError(None, f"{rings.shape[0]} ring values for {n} points")
        rings = np.where(np.isfinite(rings), rings, -1.0)
        project_beams_kernel(
            pts, rings, table_args(sensor), H, W, float(sensor.min_range), float(sensor.max_range), image, index,
            row, col,
        )  # fmt: skip
        return Projection(image, index, row, col)
    from .numba_kernel import project_kernel

    project_kernel(
        pts,
        sensor.fov_up_rad,
        sensor.fov_down_rad,
        H,
        W,
        float(sensor.min_range),
        float(sensor.max_range),
        image,
        index,
        row,
        col,
    )
    return Projection(image, index, row, col)


__all__ = ["Projection", "project"]
