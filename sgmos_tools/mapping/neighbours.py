"""Fixed-radius neighbour tests: a sorted grid of radius-sized cells searched by a parallel numba kernel, float64.

Every reference point goes into the cell ``floor((p - origin) / radius)``; a query has a neighbour within the radius
only in its own cell or one of the 26 around it, and its own cell is looked at first (in a raw map a ground-truth
point's own copy lies there), so most queries stop after one cell. Open3D's hybrid search, which this replaced,
took 70 % of evaluate-map (see benchmarks/bench_map.py --eval-speed).
"""

from __future__ import annotations

import numba
import numpy as np

from ..errors import InputError
from ..native_guards import native_array, positive

_BITS = 21  # cell index bits per axis: 2 million cells of `radius` (100 km at 5 cm)
_LIMIT = 1 << _BITS


@numba.njit(cache=True, nogil=True)
def _key(ix: np.int64, iy: np.int64, iz: np.int64) -> np.int64:  # pragma: no cover - compiled
    return (ix << (2 * _BITS)) | (iy << _BITS) | iz


@numba.njit(cache=True, nogil=True, parallel=True)
def _within_kernel(
    q: np.ndarray,
    ref: np.ndarray,
    ukeys: np.ndarray,
    starts: np.ndarray,
    origin: np.ndarray,
    radius: float,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r2 = radius * radius
    n_cells = ukeys.shape[0]
    for i in numba.prange(q.shape[0]):
        x, y, z = q[i, 0], q[i, 1], q[i, 2]
        cx = np.int64(np.floor((x - origin[0]) / radius))
        cy = np.int64(np.floor((y - origin[1]) / radius))
        cz = np.int64(np.floor((z - origin[2]) / radius))
        found = False
        for k in range(27):
            # k = 0 is the own cell; then the 26 around it
            j = (k + 13) % 27
            ix, iy, iz = cx + j // 9 - 1, cy + (j // 3) % 3 - 1, cz + j % 3 - 1
            if ix < 0 or iy < 0 or iz < 0 or ix >= _LIMIT or iy >= _LIMIT or iz >= _LIMIT:
                continue
            key = _key(ix, iy, iz)
            c = np.searchsorted(ukeys, key)
            if c >= n_cells or ukeys[c] != key:
                continue
            for p in range(starts[c], starts[c + 1]):
                dx, dy, dz = ref[p, 0] - x, ref[p, 1] - y, ref[p, 2] - z
                if dx * dx + dy * dy + dz * dz <= r2:
                    found = True
                    break
            if found:
                break
        out[i] = found


class RadiusIndex:
    """Answers 'has this query point a reference point within ``radius``?' for many queries at once."""

    def __init__(self, points: np.ndarray, radius: float) -> None:
        self.radius = positive(radius, "search radius")
        # the kernel indexes cells computed from the points: finite (N, 3) float64 only
        pts = native_array(np.reshape(points, (-1, 3)), "search points", dtype=np.float64, shape=(None, 3), finite=True)
        self.size = int(pts.shape[0])
        if self.size == 0:
            return
        self._origin = pts.min(axis=0) - 2.0 * self.radius  # every reference cell index >= 1
        cells = np.floor((pts - self._origin) / self.radius).astype(np.int64)
        if cells.max() >= _LIMIT - 1:
            raise InputError(None, f"points span more than {(_LIMIT - 2) * self.radius:.0f} m for radius {self.radius}")
        keys = (cells[:, 0] << (2 * _BITS)) | (cells[:, 1] << _BITS) | cells[:, 2]
        order = np.argsort(keys, kind="stable")
        keys = keys[order]
        self._ref = np.ascontiguousarray(pts[order])
        self._ukeys, first = np.unique(keys, return_index=True)
        self._starts = np.append(first, keys.size).astype(np.int64)

    def within(self, queries: np.ndarray) -> np.ndarray:
        """(M,) bool: query points with at least one reference point at distance <= radius."""
        q = native_array(np.reshape(queries, (-1, 3)), "query points", dtype=np.float64, shape=(None, 3))
        out = np.zeros(q.shape[0], dtype=bool)
        if self.size == 0 or q.shape[0] == 0:
            return out
        finite = np.isfinite(q).all(axis=1)
        qf = q if finite.all() else np.ascontiguousarray(q[finite])
        res = np.zeros(qf.shape[0], dtype=bool)
        # a query far outside the grid cannot have a neighbour; clip keeps its cell index in range (no overflow)
        span = self._origin + (_LIMIT - 1) * self.radius
        qc = np.clip(qf, self._origin - self.radius, span)
        _within_kernel(qc, self._ref, self._ukeys, self._starts, self._origin, self.radius, res)
        res &= (qc == qf).all(axis=1)
        out[finite] = res
        return out


def within_radius(reference: np.ndarray, queries: np.ndarray, radius: float) -> np.ndarray:
    """(M,) bool: which ``queries`` have a ``reference`` point within ``radius`` (one-shot convenience)."""
    return RadiusIndex(reference, radius).within(queries)
