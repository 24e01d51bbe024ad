"""The numba backend of the spherical projection: per scan, on the CPU, cached between runs.

The per-point maths (the expensive part: sqrt, atan2, asin) runs in parallel over points; choosing each pixel's
winner is a cheap serial pass, so the result does not depend on thread scheduling.
"""

from __future__ import annotations

import types

import numba
import numpy as np

from .spherical import make_spherical_pixel, scalar_ops

# OpenMP first: an old TBB found beside numba is otherwise tried first, and warns, on every process start.
if numba.config.THREADING_LAYER == "default":
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]

# Builtin math functions numba knows; the small Python helpers are jitted here.
_ops = tuple(numba.njit(cache=True)(f) if isinstance(f, types.FunctionType) else f for f in scalar_ops())
_pixel = numba.njit(cache=True)(make_spherical_pixel(*_ops))


@numba.njit(cache=True, parallel=True, error_model="numpy")
def _pixels(
    points: np.ndarray,
    fov_up: float,
    fov_down: float,
    H: int,
    W: int,
    min_range: float,
    max_range: float,
    rng: np.ndarray,
    row: np.ndarray,
    col: np.ndarray,
) -> None:  # pragma: no cover
    for i in numba.prange(points.shape[0]):
        r, v, u, valid = _pixel(
            np.float64(points[i, 0]),
            np.float64(points[i, 1]),
            np.float64(points[i, 2]),
            fov_up,
            fov_down,
            H,
            W,
            min_range,
            max_range,
        )
        rng[i] = r
        if valid:
            row[i] = int(v)
            col[i] = int(u)
        else:
            row[i] = -1
            col[i] = -1


@numba.njit(cache=True, nogil=True)
def _winners(
    points: np.ndarray, rng: np.ndarray, row: np.ndarray, col: np.ndarray, image: np.ndarray, index: np.ndarray
) -> None:  # pragma: no cover - compiled
    H, W = index.shape
    best = np.full((H, W), np.inf)
    for i in range(points.shape[0]):
        rr = row[i]
        if rr < 0:
            continue
        cc = col[i]
        if rng[i] <= best[rr, cc]:  # ties: the later point wins, as in a stable descending-range assignment
            best[rr, cc] = rng[i]
            index[rr, cc] = i
    for rr in range(H):
        for cc in range(W):
            i = index[rr, cc]
            if i >= 0:
                image[0, rr, cc] = np.float32(best[rr, cc])
                image[1, rr, cc] = points[i, 0]
                image[2, rr, cc] = points[i, 1]
                image[3, rr, cc] = points[i, 2]
                image[4, rr, cc] = points[i, 3]


def project_kernel(
    points: np.ndarray,
    fov_up: float,
    fov_down: float,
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
    _pixels(points, fov_up, fov_down, H, W, min_range, max_range, rng, row, col)
    _winners(points, rng, row, col, image, index)
