"""The numba backend of the beam-aware projection: beams.py's formula per point, then numba_kernel's winners."""

from __future__ import annotations

import math

import numpy as np

from ..native.jit import numba
from .beams import make_beam_pixel
from .numba_kernel import _winners


@numba.njit(cache=True)
def _searchsorted(a: np.ndarray, v: float) -> float:  # pragma: no cover - compiled
    return float(np.searchsorted(a, v))


@numba.njit(cache=True)
def _take(a: np.ndarray, i: float) -> float:  # pragma: no cover - compiled
    return a[int(i)]


@numba.njit(cache=True)
def _clip(x: float, lo: float, hi: float) -> float:  # pragma: no cover - compiled
    return min(max(x, lo), hi)


@numba.njit(cache=True)
def _where(cond: bool, a: float, b: float) -> float:  # pragma: no cover - compiled
    return a if cond else b


@numba.njit(cache=True)
def _floor(x: float) -> float:  # pragma: no cover - compiled
    return float(math.floor(x))


_pixel = numba.njit(cache=True)(
    make_beam_pixel(
        math.atan2, math.sqrt, math.cos, math.sin, _floor, _clip, math.isfinite, _where, _searchsorted, _take
    )
)


@numba.njit(cache=True, nogil=True)
def _pixels(
    points: np.ndarray,
    ring: np.ndarray,
    boundaries: np.ndarray,
    azimuth: np.ndarray,
    shift: np.ndarray,
    ring_to_row: np.ndarray,
    beam_origin: float,
    lidar_z: float,
    H: int,
    W: int,
    min_range: float,
    max_range: float,
    rng: np.ndarray,
    row: np.ndarray,
    col: np.ndarray,
) -> None:  # pragma: no cover - compiled
    for i in range(points.shape[0]):
        r, v, u, valid = _pixel(
            np.float64(points[i, 0]),
            np.float64(points[i, 1]),
            np.float64(points[i, 2]),
            np.float64(ring[i]),
            boundaries,
            azimuth,
            shift,
            ring_to_row,
            beam_origin,
            lidar_z,
            H,
            W,
            min_range,
            max_range,
        )
        rng[i] = r
        row[i] = np.int32(v) if valid else np.int32(-1)
        col[i] = np.int32(u) if valid else np.int32(-1)


def project_beams_kernel(
    points: np.ndarray,
    ring: np.ndarray,
    tables: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, float],
    H: int,
    W: int,
    min_range: float,
    max_range: float,
    image: np.ndarray,
    index: np.ndarray,
    row: np.ndarray,
    col: np.ndarray,
) -> None:
    """Fill image (5,H,W), index (H,W), row (N,), col (N,) in place; the closest point wins a pixel."""
    rng = np.empty(points.shape[0], dtype=np.float64)
    _pixels(points, ring, *tables, H, W, min_range, max_range, rng, row, col)
    _winners(points, rng, row, col, image, index)
