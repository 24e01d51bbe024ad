"""Fixed-radius neighbour tests: a hashed grid of radius-sized cells searched by parallel numba kernels, float64.

Every reference point goes into the cell ``floor((p - origin) / radius)``; a query has a neighbour within the radius
only in its own cell or one of the 26 around it, and its own cell is looked at first (in a raw map a ground-truth
point's own copy lies there), so most queries stop after one cell. Cells are found through an open-addressing hash
table (one or two probes, where the sorted grid this replaced took ~23 binary-search steps in a 10 M-cell map) and
the points are grouped by cell with a counting sort (no argsort). The table keeps space's locality: the 64 cells of
a 4 x 4 x 4 block share one run of 64 slots (the block is hashed, the cell's place in it is not), so a query's 27
cells and the next query's (a scan's points come in sweep order) mostly read cache lines already loaded; and it is
sized by the cells found, not the points (a raw map has ~6 points a cell), growing as they come. Open3D's hybrid
search, which the grid replaced, took 70 % of evaluate-map (see benchmarks/bench_map.py --eval-speed).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..native.guards import native_array, positive
from ..native.jit import numba

_BITS = 21  # cell index bits per axis: 2 million cells of `radius` (100 km at 5 cm)
_LIMIT = 1 << _BITS
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)  # Fibonacci hashing: the top bits of key * 2^64 / phi


@numba.njit(cache=True, nogil=True, inline="always")
def _key(ix: np.int64, iy: np.int64, iz: np.int64) -> np.int64:  # pragma: no cover - compiled
    return (ix << (2 * _BITS)) | (iy << _BITS) | iz


_BLOCK_LOW = (3 << (2 * _BITS)) | (3 << _BITS) | 3  # a key's two low bits per axis: its cell within the block


@numba.njit(cache=True, nogil=True, inline="always")
def _slot(key: np.int64, shift: np.uint64) -> np.int64:  # pragma: no cover - compiled
    """First slot to probe: the block's Fibonacci hash (top bits), its low six bits replaced by the cell's place
    in the block (x, y, z: two bits each). Needs a table of at least 64 slots."""
    local = (((key >> (2 * _BITS)) & 3) << 4) | (((key >> _BITS) & 3) << 2) | (key & 3)
    block = np.int64((np.uint64(key & ~np.int64(_BLOCK_LOW)) * _GOLDEN) >> shift)
    return (block & ~np.int64(63)) | local


@numba.njit(cache=True, nogil=True, inline="always")
def _probe(key: np.int64, s: np.int64, table: np.ndarray, keys: np.ndarray) -> np.int64:  # pragma: no cover
    """Linear probing from slot ``s`` for ``key`` (slot value 0 is empty, else id + 1): its id, or -1."""
    mask = table.shape[0] - 1
    while True:
        c = table[s]
        if c == 0:
            return -1  # type: ignore[return-value]  # numba kernel: the literal compiles to the declared int64
        if keys[c - 1] == key:
            return c - 1
        s = (s + 1) & mask


@numba.njit(cache=True, nogil=True, inline="always")
def _find(key: np.int64, table: np.ndarray, cell_keys: np.ndarray, shift: np.uint64) -> np.int64:  # pragma: no cover
    """The cell id of ``key`` in a table of cells, or -1."""
    return _probe(key, _slot(key, shift), table, cell_keys)


@numba.njit(cache=True, nogil=True, inline="always")
def _block_of(key: np.int64) -> np.int64:  # pragma: no cover - compiled
    """The key of the 4 x 4 x 4 block holding cell ``key`` (its two low bits per axis cleared)."""
    return key & ~np.int64(_BLOCK_LOW)


@numba.njit(cache=True, nogil=True, inline="always")
def _block_slot(block: np.int64, shift: np.uint64) -> np.int64:  # pragma: no cover - compiled
    """First slot to probe in a table of blocks: a plain Fibonacci hash (block keys' low bits are zero)."""
    return np.int64((np.uint64(block) * _GOLDEN) >> shift)


@numba.njit(cache=True, nogil=True)
def _insert(keys: np.ndarray, n: int, table: np.ndarray, shift: np.uint64, blocks: bool) -> None:  # pragma: no cover
    """Hash the first ``n`` keys into an empty table in place (slot value: index + 1): block keys with
    `_block_slot`, cell keys with `_slot`; linear probing, as `_probe` reads it."""
    mask = table.shape[0] - 1
    for c in range(n):
        s = _block_slot(keys[c], shift) if blocks else _slot(keys[c], shift)
        while table[s] != 0:
            s = (s + 1) & mask
        table[s] = c + 1


@numba.njit(cache=True, nogil=True, inline="always")
def _find_block(block: np.int64, table: np.ndarray, keys: np.ndarray, shift: np.uint64) -> np.int64:  # pragma: no cover
    """The id of ``block`` in a table of blocks, or -1."""
    return _probe(block, _block_slot(block, shift), table, keys)


@numba.njit(cache=True, nogil=True, inline="always")
def _cell(x: float, y: float, z: float, origin: np.ndarray, radius: float) -> tuple:  # pragma: no cover - compiled
    """(ok, ix, iy, iz): the query's cell, ok False for a non-finite query or one outside the grid's index range
    (it cannot have a neighbour; tested in floating point, so no integer overflow)."""
    fx = np.floor((x - origin[0]) / radius)
    fy = np.floor((y - origin[1]) / radius)
    fz = np.floor((z - origin[2]) / radius)
    ok = fx >= 0 and fy >= 0 and fz >= 0 and fx < _LIMIT and fy < _LIMIT and fz < _LIMIT  # NaN compares False
    if not ok:
        return False, np.int64(0), np.int64(0), np.int64(0)
    return True, np.int64(fx), np.int64(fy), np.int64(fz)


@numba.njit(cache=True, nogil=True, inline="always")
def _around(
    cx: np.int64, cy: np.int64, cz: np.int64, j: int, table: np.ndarray, cell_keys: np.ndarray, shift: np.uint64
) -> np.int64:  # pragma: no cover - compiled
    """Index of the j-th of the 27 cells around cell (cx, cy, cz) (j = 13: the cell itself); -1 when that cell
    holds no point or lies off the grid. The one neighbourhood walk of the search kernels below."""
    ix, iy, iz = cx + j // 9 - 1, cy + (j // 3) % 3 - 1, cz + j % 3 - 1
    if ix < 0 or iy < 0 or iz < 0 or ix >= _LIMIT or iy >= _LIMIT or iz >= _LIMIT:
        return -1  # type: ignore[return-value]  # numba kernel: the literal compiles to the declared int64
    return _find(_key(ix, iy, iz), table, cell_keys, shift)


@numba.njit(cache=True, nogil=True)
def _bounds_kernel(pts: np.ndarray) -> tuple:  # pragma: no cover - compiled
    lo = pts[0].copy()
    hi = pts[0].copy()
    for i in range(1, pts.shape[0]):
        for d in range(pts.shape[1]):
            v = pts[i, d]
            if v < lo[d]:
                lo[d] = v
            elif v > hi[d]:
                hi[d] = v
    return lo, hi


def point_bounds(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(min, max) per column of finite (N, D) points, N >= 1, in their dtype: the same values as
    ``points.min(axis=0)`` / ``points.max(axis=0)`` in one pass (numpy's axis-0 reduction of a 10 M x 3 map
    took about a quarter of a second each, a fifth of evaluate-map)."""
    pts = np.ascontiguousarray(points)
    if pts.ndim != 2 or pts.shape[0] == 0:
        raise ValueError(f"point_bounds needs (N >= 1, D) points, got {pts.shape}")
    return _bounds_kernel(pts)


@numba.njit(cache=True, nogil=True, parallel=True)
def _cell_keys(pts: np.ndarray, origin: np.ndarray, radius: float) -> np.ndarray:  # pragma: no cover - compiled
    """Every point's packed cell key (points inside the grid: the index checked its extent)."""
    keys = np.empty(pts.shape[0], dtype=np.int64)
    for i in numba.prange(pts.shape[0]):
        ix = np.int64(np.floor((pts[i, 0] - origin[0]) / radius))
        iy = np.int64(np.floor((pts[i, 1] - origin[1]) / radius))
        iz = np.int64(np.floor((pts[i, 2] - origin[2]) / radius))
        keys[i] = _key(ix, iy, iz)
    return keys


@numba.njit(cache=True, nogil=True)
def _rehash(cell_keys: np.ndarray, n_cells: int, table: np.ndarray, bits: int) -> np.ndarray:  # pragma: no cover
    """A table of 2^bits slots (the dtype of ``table``) holding the first ``n_cells`` cells."""
    out = np.zeros(1 << bits, dtype=table.dtype)
    _insert(cell_keys, n_cells, out, np.uint64(64 - bits), False)
    return out


@numba.njit(cache=True, nogil=True)
def _group(keys: np.ndarray, table: np.ndarray, bits: int) -> tuple:  # pragma: no cover - compiled
    """Cells of the keys, numbered in order of first appearance, and the points ordered by cell (a counting sort):
    (cell keys, cell starts, input index of each grouped point, table, its bits). The table doubles whenever it
    is half full."""
    n = keys.shape[0]
    mask = table.shape[0] - 1
    shift = np.uint64(64 - bits)
    cell_keys = np.empty(n, dtype=np.int64)
    cell_of = np.empty(n, dtype=table.dtype)
    starts = np.zeros(n + 1, dtype=np.int64)
    n_cells = 0
    for i in range(n):
        key = keys[i]
        s = _slot(key, shift)
        while True:
            c = table[s]
            if c == 0:
                cell_keys[n_cells] = key
                n_cells += 1
                table[s] = n_cells
                c = n_cells
                if 2 * n_cells > table.shape[0]:
                    bits += 1
                    table = _rehash(cell_keys, n_cells, table, bits)
                    mask = table.shape[0] - 1
                    shift = np.uint64(64 - bits)
                break
            if cell_keys[c - 1] == key:
                break
            s = (s + 1) & mask
        cell_of[i] = c - 1
        starts[c] += 1
    for c in range(n_cells):
        starts[c + 1] += starts[c]
    fill = starts[:n_cells].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = cell_of[i]
        order[fill[c]] = i
        fill[c] += 1
    return cell_keys[:n_cells].copy(), starts[: n_cells + 1].copy(), order, table, bits


@numba.njit(cache=True, nogil=True, parallel=True)
def _gather(pts: np.ndarray, order: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """The points in grouped order, in their dtype (the random reads on both cores)."""
    ref = np.empty((order.shape[0], 3), dtype=pts.dtype)
    for p in numba.prange(order.shape[0]):
        i = order[p]
        ref[p, 0], ref[p, 1], ref[p, 2] = pts[i, 0], pts[i, 1], pts[i, 2]
    return ref


@numba.njit(cache=True, nogil=True, parallel=True)
def _within_kernel(
    q: np.ndarray,
    ref: np.ndarray,
    table: np.ndarray,
    cell_keys: np.ndarray,
    starts: np.ndarray,
    shift: np.uint64,
    dilated: np.ndarray,
    dilated_keys: np.ndarray,
    dshift: np.uint64,
    origin: np.ndarray,
    radius: float,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r2 = radius * radius
    for i in numba.prange(q.shape[0]):
        x, y, z = q[i, 0], q[i, 1], q[i, 2]
        ok, cx, cy, cz = _cell(x, y, z, origin, radius)
        found = False
        if not ok or (
            dilated.shape[0] > 0 and _find_block(_block_of(_key(cx, cy, cz)), dilated, dilated_keys, dshift) < 0
        ):
            out[i] = False
            continue
        for k in range(27):
            # k = 0 is the own cell; then the 26 around it
            c = _around(cx, cy, cz, (k + 13) % 27, table, cell_keys, shift)
            if c < 0:
                continue
            for p in range(starts[c], starts[c + 1]):
                dx, dy, dz = ref[p, 0] - x, ref[p, 1] - y, ref[p, 2] - z
                if dx * dx + dy * dy + dz * dz <= r2:
                    found = True
                    break
            if found:
                break
        out[i] = found


@numba.njit(cache=True, nogil=True)
def _nearest_query_kernel(
    q: np.ndarray,
    ref: np.ndarray,
    order: np.ndarray,
    table: np.ndarray,
    cell_keys: np.ndarray,
    starts: np.ndarray,
    shift: np.uint64,
    origin: np.ndarray,
    radius: float,
    best: np.ndarray,
    best_i: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r2 = radius * radius
    for i in range(q.shape[0]):  # in query order with a strict "<": equal distances keep the lower query index
        x, y, z = q[i, 0], q[i, 1], q[i, 2]
        ok, cx, cy, cz = _cell(x, y, z, origin, radius)
        if not ok:
            continue
        for j in range(27):
            c = _around(cx, cy, cz, j, table, cell_keys, shift)
            if c < 0:
                continue
            for p in range(starts[c], starts[c + 1]):
                dx, dy, dz = ref[p, 0] - x, ref[p, 1] - y, ref[p, 2] - z
                d2 = dx * dx + dy * dy + dz * dz
                r = order[p]
                if d2 <= r2 and d2 < best[r]:
                    best[r], best_i[r] = d2, i


@numba.njit(cache=True, nogil=True)
def _min_d2_kernel(
    q: np.ndarray,
    hits: np.ndarray,
    ref: np.ndarray,
    order: np.ndarray,
    table: np.ndarray,
    cell_keys: np.ndarray,
    starts: np.ndarray,
    shift: np.uint64,
    origin: np.ndarray,
    radius: float,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    r2 = radius * radius
    for h in range(hits.shape[0]):
        i = hits[h]
        x, y, z = q[i, 0], q[i, 1], q[i, 2]
        ok, cx, cy, cz = _cell(x, y, z, origin, radius)
        if not ok:
            continue
        for j in range(27):
            c = _around(cx, cy, cz, j, table, cell_keys, shift)
            if c < 0:
                continue
            for p in range(starts[c], starts[c + 1]):
                dx, dy, dz = ref[p, 0] - x, ref[p, 1] - y, ref[p, 2] - z
                d2 = dx * dx + dy * dy + dz * dz
                if d2 <= r2 and d2 < out[order[p]]:
                    out[order[p]] = d2


class RadiusIndex:
    """Answers 'has this query point a reference point within ``radius``?' (and which is nearest) for many queries.

    ``dilated``: also hash every 4 x 4 x 4 block of cells that holds a cell next to a reference cell (a small
    table, in cache), so that a query far from all reference points is turned away with one probe instead of 27
    (for a small reference set searched by many queries).
    """

    def __init__(self, points: np.ndarray, radius: float, *, dilated: bool = False) -> None:
        self.radius = positive(radius, "search radius")
        # the kernel indexes cells computed from the points: finite (N, 3) float64 only
        # float32 points (a PCD/PLY map) stay float32: half the memory and traffic, and the kernels widen every
        # value exactly, so each distance is the float64 one
        dtype = np.float32 if np.asarray(points).dtype == np.float32 else np.float64
        pts = native_array(np.reshape(points, (-1, 3)), "search points", dtype=dtype, shape=(None, 3), finite=True)
        self.size = int(pts.shape[0])
        self._dilated, self._dilated_keys, self._dshift = np.zeros(0, np.int32), np.zeros(0, np.int64), np.uint64(0)
        if self.size == 0:
            return
        lo, hi = point_bounds(pts)
        self._origin = lo.astype(np.float64) - 2.0 * self.radius  # every reference cell index >= 1
        if float(((hi - self._origin) / self.radius).max()) >= _LIMIT - 1:
            raise InputError(None, f"points span more than {(_LIMIT - 2) * self.radius:.0f} m for radius {self.radius}")
        pts = np.ascontiguousarray(pts)
        table, _ = _empty_table(max(1, self.size // 4), ids=self.size)  # grows in _group: sized by cells
        keys = _cell_keys(pts, self._origin, self.radius)
        self._keys, self._starts, self._order, self._table, bits = _group(keys, table, table.shape[0].bit_length() - 1)
        self._shift = np.uint64(64 - bits)
        self._ref = _gather(pts, self._order)
        if dilated:
            self._dilated_keys = np.unique(_neighbour_blocks(self._keys))
            self._dilated, self._dshift = _empty_table(self._dilated_keys.size)
            _insert(self._dilated_keys, self._dilated_keys.size, self._dilated, self._dshift, True)

    def within(self, queries: np.ndarray) -> np.ndarray:
        """(M,) bool: query points with at least one reference point at distance <= radius (non-finite: False)."""
        q = native_array(np.reshape(queries, (-1, 3)), "query points", dtype=np.float64, shape=(None, 3))
        out = np.zeros(q.shape[0], dtype=bool)
        if self.size == 0 or q.shape[0] == 0:
            return out
        _within_kernel(q, self._ref, self._table, self._keys, self._starts, self._shift, self._dilated,
                       self._dilated_keys, self._dshift, self._origin, self.radius, out)  # fmt: skip
        return out

    def nearest_query(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per reference point: (squared distance, index) of its nearest query point within the radius (inf, -1
        without one; equal distances go to the lower query index). Serial: for few queries against many points."""
        d2 = np.full(self.size, np.inf)
        idx = np.full(self.size, -1, dtype=np.int64)
        q = native_array(np.reshape(queries, (-1, 3)), "query points", dtype=np.float64, shape=(None, 3))
        if self.size and q.shape[0]:
            _nearest_query_kernel(q, self._ref, self._order, self._table, self._keys, self._starts, self._shift,
                                  self._origin, self.radius, d2, idx)  # fmt: skip
        return d2, idx

    def min_squared_distance(self, queries: np.ndarray, out: np.ndarray) -> None:
        """Lower ``out[r]`` (one entry per reference point) to the squared distance of every query within the
        radius of reference point r: a parallel test finds the few queries near any reference, a serial pass
        updates the minima (no races)."""
        hits = np.flatnonzero(self.within(queries))
        if hits.size == 0:
            return
        q = native_array(np.reshape(queries, (-1, 3)), "query points", dtype=np.float64, shape=(None, 3))
        _min_d2_kernel(q, hits, self._ref, self._order, self._table, self._keys, self._starts, self._shift,
                       self._origin, self.radius, out)  # fmt: skip


def _empty_table(n: int, ids: int | None = None) -> tuple[np.ndarray, np.uint64]:
    """A zeroed hash table with at least twice as many slots as ``n`` keys (short probes), and at least the 64 of
    one block (`_slot`), and its shift; int32 slots unless ``ids`` (default n) cell ids need more."""
    bits = max(6, int(2 * n - 1).bit_length())
    wide = (n if ids is None else ids) >= (1 << 31) - 1
    return np.zeros(1 << bits, dtype=np.int64 if wide else np.int32), np.uint64(64 - bits)


@numba.njit(cache=True, nogil=True)
def _neighbour_blocks(keys: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """The block of every cell within one step of each key's cell (27 per key, with repeats)."""
    out = np.empty(27 * keys.shape[0], dtype=np.int64)
    mk = (np.int64(1) << _BITS) - 1
    for c in range(keys.shape[0]):
        k = keys[c]
        cx, cy, cz = k >> (2 * _BITS), (k >> _BITS) & mk, k & mk
        for j in range(27):  # reference cells are >= 1: no step leaves the grid
            out[27 * c + j] = _block_of(_key(cx + j // 9 - 1, cy + (j // 3) % 3 - 1, cz + j % 3 - 1))
    return out


def within_radius(reference: np.ndarray, queries: np.ndarray, radius: float) -> np.ndarray:
    """(M,) bool: which ``queries`` have a ``reference`` point within ``radius`` (one-shot convenience)."""
    return RadiusIndex(reference, radius).within(queries)
