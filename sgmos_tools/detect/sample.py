"""The order of a scan's points by pixel, then range (numba): the refinement sample is taken from it.

A counting sort over the pixels and an insertion sort within each (a pixel holds a few points), both stable: the
order `np.lexsort((r, col, row))` gives, ties included, at a tenth of its cost on a 64 x 2048 scan.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..native.guards import native_array
from ..native.jit import numba


@numba.njit(cache=True, nogil=True)
def _pixel_order_kernel(row: np.ndarray, col: np.ndarray, r: np.ndarray, W: int, n_pixels: int) -> np.ndarray:
    """Positions 0..n-1 ordered by (row, col), then r, then position; row and col index an image of n_pixels."""
    n = row.shape[0]
    start = np.zeros(n_pixels + 1, dtype=np.int64)
    for i in range(n):
        start[row[i] * W + col[i] + 1] += 1
    for p in range(n_pixels):
        start[p + 1] += start[p]
    fill = start[:-1].copy()
    out = np.empty(n, dtype=np.int64)
    for i in range(n):  # stable: positions enter their pixel in order
        p = row[i] * W + col[i]
        out[fill[p]] = i
        fill[p] += 1
    for p in range(n_pixels):  # stable insertion sort by range within the pixel (strictly nearer moves first)
        for a in range(start[p] + 1, start[p + 1]):
            cur = out[a]
            b = a - 1
            while b >= start[p] and r[out[b]] > r[cur]:
                out[b + 1] = out[b]
                b -= 1
            out[b + 1] = cur
    return out


def pixel_order(row: np.ndarray, col: np.ndarray, r: np.ndarray, H: int, W: int) -> np.ndarray:
    """(n,) int64 positions sorting the points by pixel (row-major), then range, then position.

    row, col: each point's pixel, inside an (H, W) image; r finite (both checked: the kernel indexes by them).
    """
    row = np.asarray(row, dtype=np.int64)
    col = np.asarray(col, dtype=np.int64)
    if row.size and (row.min() < 0 or row.max() >= H or col.min() < 0 or col.max() >= W):
        raise InputError(None, f"pixel order: pixels outside the {H} x {W} image")
    r = native_array(r, "ranges", dtype=np.float64, shape=(row.shape[0],), finite=True)
    return _pixel_order_kernel(row, col, r, int(W), int(H) * int(W))
