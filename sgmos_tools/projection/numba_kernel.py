"""The numba backend of the spherical projection: per scan, on the CPU, cached between runs.

Per point, spherical.py's formula runs with branch-free atan2/asin (numba_fast.py), so LLVM vectorises the loop;
a point whose (v, u) lies within GUARD pixels of a pixel edge is recomputed with libm's atan2/asin, so every
row/col equals the reference's floor. A serial pass then picks each pixel's winner (the closest point; ties go
to the later point), so the result never depends on threads.
"""

from __future__ import annotations

import numpy as np

from ..native.jit import numba
from .numba_fast import fast_uv, floor_uv
from .numba_fast import pixel_libm as _pixel

# OpenMP first: an old TBB found beside numba is otherwise tried first, and warns, on every process start.
# (numba.core.config sets its options through globals() at import, so its stubs do not know them)
if numba.config.THREADING_LAYER == "default":  # type: ignore[attr-defined]
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]  # type: ignore[attr-defined]


_NEAR_EDGE = -2  # row marker of a point the fast pass leaves to libm


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _pixels_fast(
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
) -> int:  # pragma: no cover - compiled
    """Vectorised pass: rng, row, col of every point; returns how many points it marked near an edge."""
    near_edges = 0
    flat = points.reshape(-1)  # a constant stride of 4 lets LLVM vectorise; points[i, k] has a runtime stride
    for i in range(points.shape[0]):
        r, v, u, valid = fast_uv(
            np.float64(flat[4 * i]),
            np.float64(flat[4 * i + 1]),
            np.float64(flat[4 * i + 2]),
            fov_up,
            fov_down,
            H,
            W,
            min_range,
            max_range,
        )
        rr, cc, near = floor_uv(v, u, H, W)  # the formula's clip(floor(.)); tests hold it equal to libm's
        rng[i] = r
        row[i] = (np.int32(_NEAR_EDGE) if near else rr) if valid else np.int32(-1)
        col[i] = cc if valid else np.int32(-1)
        near_edges += np.int32(valid & near)  # type: ignore[assignment]  # numba: an int64 sum of int32 steps
    return near_edges


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _pixels_libm(
    points: np.ndarray,
    fov_up: float,
    fov_down: float,
    H: int,
    W: int,
    min_range: float,
    max_range: float,
    rows_to_redo: int,
    rng: np.ndarray,
    row: np.ndarray,
    col: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """Recompute the points marked near an edge (or all, with rows_to_redo < 0) with libm's atan2/asin."""
    for i in range(points.shape[0]):
        if rows_to_redo >= 0 and row[i] != _NEAR_EDGE:
            continue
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
        row[i] = int(v) if valid else -1
        col[i] = int(u) if valid else -1


@numba.njit(cache=True, nogil=True)
def _winners(
    points: np.ndarray, rng: np.ndarray, row: np.ndarray, col: np.ndarray, image: np.ndarray, index: np.ndarray
) -> None:  # pragma: no cover - compiled
    """Serial: a point takes its pixel (index and all 5 channels) when it is at least as close as the holder."""
    H, W = index.shape
    HW = H * W
    idx = index.reshape(-1)
    img = image.reshape(-1)
    flat = points.reshape(-1)
    for i in range(points.shape[0]):
        rr = row[i]
        if rr < 0:
            continue
        p = rr * W + col[i]
        j = idx[p]
        if j < 0 or rng[i] <= rng[j]:  # ties: the later point wins, as in a stable descending-range assignment
            idx[p] = i
            img[p] = np.float32(rng[i])
            img[HW + p] = flat[4 * i]
            img[2 * HW + p] = flat[4 * i + 1]
            img[3 * HW + p] = flat[4 * i + 2]
            img[4 * HW + p] = flat[4 * i + 3]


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
    fast: bool = True,
) -> None:
    """Fill image (5,H,W), index (H,W), row (N,), col (N,) in place; the closest point wins a pixel.

    ``fast=False`` computes every point with libm (the slow path, kept for tests and benchmarks).
    """
    rng = np.empty(points.shape[0], dtype=np.float64)
    args = (points, fov_up, fov_down, H, W, min_range, max_range)
    near_edges = _pixels_fast(*args, rng, row, col) if fast else -1
    if near_edges != 0:
        _pixels_libm(*args, near_edges, rng, row, col)
    _winners(points, rng, row, col, image, index)
