"""A growing global voxel grid with a FIXED origin: per voxel float64 sums of position and intensity and counts,
kept apart for points labelled static and moving, plus per-voxel scan votes.

Open3D's legacy ``voxel_down_sample`` puts its grid origin at the cloud's bounding-box corner (so the grid moves as
the map grows) and the tensor version averages in float32; a map built scan by scan needs voxels that never move.
Voxel (i, j, k) covers [i*v, (i+1)*v) x ... from the world origin; the keys live in an open-addressing hash table
(numba), so memory grows with the number of occupied voxels, never with the number of scans.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..native.guards import native_array, same_length
from ..native.jit import numba

_BITS = 21  # bits per axis in a packed key: +-2^20 voxels (about +-105 km at 0.1 m)
_HALF = 1 << (_BITS - 1)
_MASK = (1 << _BITS) - 1
_EMPTY = -1


def voxel_keys(xyz: np.ndarray, voxel: float) -> np.ndarray:
    """Packed int64 key of the fixed-origin voxel holding each point (floor(p / voxel) per axis)."""
    xyz = native_array(xyz, "map points", dtype=np.float64, shape=(None, 3), finite=True)  # NaN has no voxel
    ijk = np.floor(xyz / voxel)
    if ijk.size and (ijk.min() < -_HALF or ijk.max() >= _HALF):
        raise ConfigError(
            f"points lie beyond +-{_HALF * voxel:.0f} m of the world origin at voxel {voxel} m; use a larger --voxel"
        )
    ijk = ijk.astype(np.int64) + _HALF
    return (ijk[:, 0] << (2 * _BITS)) | (ijk[:, 1] << _BITS) | ijk[:, 2]


def key_centres(keys: np.ndarray, voxel: float) -> np.ndarray:
    """(N, 3) float64 centres of the voxels with packed ``keys`` (for tests and previews)."""
    k = np.asarray(keys, dtype=np.int64)
    ijk = np.stack([(k >> (2 * _BITS)) & _MASK, (k >> _BITS) & _MASK, k & _MASK], axis=1) - _HALF
    return (ijk + 0.5) * voxel


@numba.njit(cache=True, nogil=True)
def _hash(key: np.int64, mask: np.int64) -> np.int64:  # pragma: no cover - compiled
    h = np.uint64(key) * np.uint64(0x9E3779B97F4A7C15)
    h ^= h >> np.uint64(29)
    return np.int64(h & np.uint64(mask))


@numba.njit(cache=True, nogil=True)
def _lookup_insert(
    table: np.ndarray, slot_keys: np.ndarray, n_slots: int, keys: np.ndarray, slots_out: np.ndarray
) -> int:  # pragma: no cover - compiled
    """Slot of every key (new keys get the next free slot, in input order); returns the new slot count."""
    mask = np.int64(table.shape[0] - 1)
    for i in range(keys.shape[0]):
        k = keys[i]
        h = _hash(k, mask)
        while True:
            s = table[h]
            if s == -1:
                table[h] = n_slots
                slot_keys[n_slots] = k
                slots_out[i] = n_slots
                n_slots += 1
                break
            if slot_keys[s] == k:
                slots_out[i] = s
                break
            h = (h + 1) & mask
    return n_slots


@numba.njit(cache=True, nogil=True)
def _accumulate(
    slots: np.ndarray, xyzi: np.ndarray, moving: np.ndarray, sums: np.ndarray, counts: np.ndarray
) -> None:  # pragma: no cover - compiled
    """Add points to their voxels' sums and counts (index 0 static, 1 moving), in input order."""
    for i in range(slots.shape[0]):
        s = slots[i]
        m = 1 if moving[i] else 0
        for c in range(4):
            sums[m, s, c] += xyzi[i, c]
        counts[m, s] += 1


@dataclass(frozen=True)
class VoxelCloud:
    """Voxel means in key order: xyz (N, 3) float64, intensity (N,) float64, count (N,) int64, keys (N,) int64,
    slots (N,) int64 (each voxel's slot, to look up per-slot data such as votes)."""

    xyz: np.ndarray
    intensity: np.ndarray
    count: np.ndarray
    keys: np.ndarray
    slots: np.ndarray | None = None


def _table_size(slots: int) -> int:
    """Hash-table length for ``slots`` voxels: a power of two, load factor at most one half."""
    return 1 << max(int(2 * slots - 1).bit_length(), 4)


class VoxelGrid:
    """Fixed-origin voxel accumulation of labelled scans; ``cloud`` gives the voxel means.

    Per voxel: its key (8 B), float64 sums of x, y, z, intensity for static and moving points (64 B), two int32
    counts (8 B), two int32 votes when ``votes`` (8 B), and 2-4 int32 hash-table entries; slot arrays grow by 1.5x.
    """

    def __init__(self, voxel: float, *, votes: bool = True, capacity: int = 1 << 16) -> None:
        if not voxel > 0:
            raise ConfigError(f"voxel size must be positive, got {voxel}")
        self.voxel = float(voxel)
        self.n = 0
        cap = max(int(capacity), 16)
        self._table = np.full(_table_size(cap), _EMPTY, dtype=np.int32)
        self._keys = np.zeros(cap, dtype=np.int64)
        self._sums = np.zeros((2, cap, 4), dtype=np.float64)
        self._counts = np.zeros((2, cap), dtype=np.int32)
        self._votes = np.zeros((2, cap), dtype=np.int32) if votes else None

    def __len__(self) -> int:
        return self.n

    @property
    def capacity(self) -> int:
        return int(self._keys.shape[0])

    @property
    def nbytes(self) -> int:
        arrays = (self._table, self._keys, self._sums, self._counts, self._votes)
        return sum(a.nbytes for a in arrays if a is not None)

    def _grow(self, need: int) -> None:
        cap = self.capacity
        if need <= cap:
            return
        new = max(need, cap + cap // 2)

        def grown(a: np.ndarray, axis: int) -> np.ndarray:
            shape = list(a.shape)
            shape[axis] = new
            b = np.zeros(shape, dtype=a.dtype)
            b[(slice(None),) * axis + (slice(0, cap),)] = a
            return b

        self._keys = grown(self._keys, 0)
        self._sums = grown(self._sums, 1)
        self._counts = grown(self._counts, 1)
        if self._votes is not None:
            self._votes = grown(self._votes, 1)
        if self._table.shape[0] < _table_size(new):  # rehash; slot ids stay (keys go in in slot order)
            self._table = np.full(_table_size(new), _EMPTY, dtype=np.int32)
            scratch = np.empty(self.n, dtype=np.int64)
            _lookup_insert(self._table, np.zeros(new, dtype=np.int64), 0, self._keys[: self.n].copy(), scratch)

    def slots(self, xyz: np.ndarray) -> np.ndarray:
        """Slot (dense voxel id, in order of first appearance) of every point; new voxels are created."""
        keys = voxel_keys(xyz, self.voxel)
        self._grow(self.n + keys.shape[0])
        out = np.empty(keys.shape[0], dtype=np.int64)
        self.n = _lookup_insert(self._table, self._keys, self.n, keys, out)
        return out

    def add(self, xyz: np.ndarray, intensity: np.ndarray, moving: np.ndarray) -> np.ndarray:
        """Accumulate one scan's world-frame points (float64 xyz) with their moving flags; returns their slots."""
        same_length("map points, intensities and moving flags", xyz, intensity, moving)  # the kernel reads all three
        slots = self.slots(xyz)
        xyzi = np.empty((slots.shape[0], 4), dtype=np.float64)
        xyzi[:, :3] = xyz
        xyzi[:, 3] = intensity
        mv = np.ascontiguousarray(moving, dtype=np.bool_)
        _accumulate(slots, xyzi, mv, self._sums, self._counts)
        if self._votes is not None:  # one vote per voxel this scan touched: moving iff moving >= static points
            uniq, inv = np.unique(slots, return_inverse=True)
            n_moving = np.bincount(inv.reshape(-1), weights=mv, minlength=uniq.size)
            n_all = np.bincount(inv.reshape(-1), minlength=uniq.size)
            seen_moving = 2 * n_moving >= n_all
            self._votes[1, uniq[seen_moving]] += 1
            self._votes[0, uniq[~seen_moving]] += 1
        return slots

    def votes(self) -> tuple[np.ndarray, np.ndarray]:
        """Per slot: in how many scans the voxel was seen static, and seen moving (per-scan point majority)."""
        if self._votes is None:
            raise RuntimeError("this grid was made with votes=False")
        return self._votes[0, : self.n].copy(), self._votes[1, : self.n].copy()

    def counts(self) -> tuple[np.ndarray, np.ndarray]:
        return self._counts[0, : self.n].copy(), self._counts[1, : self.n].copy()

    def occupied(self, which: str, select: np.ndarray | None = None) -> int:
        """How many voxels ``cloud(which, select)`` would return, without building it."""
        s, m = self._counts[0, : self.n], self._counts[1, : self.n]
        keep = {"static": s > 0, "moving": m > 0, "all": (s > 0) | (m > 0)}[which]
        return int((keep & select).sum() if select is not None else keep.sum())

    def cloud(self, which: str, select: np.ndarray | None = None) -> VoxelCloud:
        """Voxel means of 'static', 'moving' or 'all' points, over the voxels in ``select`` (bool per slot) that
        hold any such point, sorted by key so the output never depends on hash-table layout."""
        n = self.n
        if which == "all":
            sums = self._sums[0, :n] + self._sums[1, :n]
            count = self._counts[0, :n].astype(np.int64) + self._counts[1, :n]
        else:
            m = {"static": 0, "moving": 1}[which]
            sums, count = self._sums[m, :n], self._counts[m, :n]
        keep = count > 0
        if select is not None:
            keep &= select
        idx = np.flatnonzero(keep)
        idx = idx[np.argsort(self._keys[idx], kind="stable")]
        c = count[idx].astype(np.int64)
        mean = sums[idx] / c[:, None]
        return VoxelCloud(mean[:, :3], mean[:, 3], c, self._keys[idx].copy(), idx)
