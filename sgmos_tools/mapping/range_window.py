"""Which scan points count for map scoring: finite, with a range inside the build's window (one compiled pass)."""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..native.guards import native_array
from ..native.jit import numba


@numba.njit(cache=True, nogil=True)
def _range_window_kernel(pts: np.ndarray, lo: float, hi: float, out: np.ndarray) -> None:  # pragma: no cover
    for i in range(pts.shape[0]):
        finite = True
        for c in range(pts.shape[1]):
            finite &= np.isfinite(pts[i, c])
        x, y, z = np.float64(pts[i, 0]), np.float64(pts[i, 1]), np.float64(pts[i, 2])
        r = np.sqrt(x * x + y * y + z * z)  # in numpy's order: the norm of evaluate-map's former numpy form
        out[i] = finite and r > lo and r <= hi and r > 0


def range_window_mask(points: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """(N,) bool: rows of (N, C >= 3) float ``points`` whose values are all finite and whose range (float64) lies
    in (lo, hi] and is > 0; one compiled pass instead of numpy's row reductions."""
    dtype = np.float64 if points.dtype == np.float64 else np.float32
    pts = native_array(points, "scan points", dtype=dtype, shape=(None, None))
    if pts.shape[1] < 3:
        raise InputError(None, f"scan points need 3 or more columns, got {pts.shape[1]}")
    out = np.empty(pts.shape[0], dtype=bool)
    _range_window_kernel(pts, float(lo), float(hi), out)
    return out
