"""The numba backend of the spherical projection: per scan, on the CPU, cached between runs."""

from __future__ import annotations

import types

import numba
import numpy as np

from .spherical import make_spherical_pixel, scalar_ops

# Builtin math functions numba knows; the small Python helpers are jitted here.
_ops = tuple(numba.njit(cache=True)(f) if isinstance(f, types.FunctionType) else f for f in scalar_ops())
_pixel = numba.njit(cache=True)(make_spherical_pixel(*_ops))


@numba.njit(cache=True, nogil=True)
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
) -> None:  # pragma: no cover - compiled
    """Fill image (5,H,W), index (H,W), row (N,), col (N,) in place; the closest point wins a pixel."""
    n = points.shape[0]
    best = np.full((H, W), np.inf)
    for i in range(n):
        x = np.float64(points[i, 0])
        y = np.float64(points[i, 1])
        z = np.float64(points[i, 2])
        r, v, u, valid = _pixel(x, y, z, fov_up, fov_down, H, W, min_range, max_range)
        if not valid:
            row[i] = -1
            col[i] = -1
            continue
        rr = int(v)
        cc = int(u)
        row[i] = rr
        col[i] = cc
        if r <= best[rr, cc]:  # ties: the later point wins, as in a stable descending-range assignment
            best[rr, cc] = r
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
