"""A growing global voxel grid with a FIXED origin: per voxel float64 sums of position and intensity and counts,
kept apart for points labelled static and moving, plus per-voxel scan votes.

Open3D's legacy ``voxel_down_sample`` puts its grid origin at the cloud's bounding-box corner (so the grid moves as
the map grows) and the tensor version averages in float32; a map built scan by scan needs voxels that never move.
Voxel (i, j, k) covers [i*v, (i+1)*v) x ... from the world origin; the keys live in an open-addressing hash table
(numba), so memory grows with the number of occupied voxels, never with the number of scans.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from ..errors import ConfigError

_BITS = 21  # bits per axis in a packed key: +-2^20 voxels (about +-105 km at 0.1 m)
_HALF = 1 << (_BITS - 1)
_MASK = (1 << _BITS) - 1
_EMPTY = -1


def voxel_keys(xyz: np.ndarray, voxel: float) -> np.ndarray:
    """Packed int64 key of the fixed-origin voxel holding each point (floor(p / voxel) per axis)."""
    ijk = np.floor(np.asarray(xyz, dtype=np.float64) / voxel)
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
    slots: np.ndarray,
    xyzi: np.ndarray,
    moving: np.ndarray,
    sums: np.ndarray,
    counts: np.ndarray,
    votes: np.ndarray,
    cur: np.ndarray,
    touched: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """Add one scan's points to their voxels' sums (index 0 static, 1 moving), then give every voxel the scan
    touched one sighting: moving when its moving points in this scan are at least as many as its static ones."""
    nt = 0
    for i in range(slots.shape[0]):
        s = slots[i]
        m = 1 if moving[i] else 0
        for c in range(4):
            sums[m, s, c] += xyzi[i, c]
        counts[m, s] += 1
        if cur[0, s] == 0 and cur[1, s] == 0:
            touched[nt] = s
            nt += 1
        cur[m, s] += 1
    for j in range(nt):
        s = touched[j]
        if cur[1, s] >= cur[0, s]:
            votes[1, s] += 1
        else:
            votes[0, s] += 1
        cur[0, s] = 0
        cur[1, s] = 0


@dataclass(frozen=True)
class VoxelCloud:
    """Voxel means in key order: xyz (N, 3) float64, intensity (N,) float64, count (N,) int64, keys (N,) int64."""

    xyz: np.ndarray
    intensity: np.ndarray
    count: np.ndarray
    keys: np.ndarray


class VoxelGrid:
    """Fixed-origin voxel accumulation of labelled scans; ``static_cloud`` / ``moving_cloud`` give the results."""

    def __init__(self, voxel: float, *, capacity: int = 1 << 16) -> None:
        if not voxel > 0:
            raise ConfigError(f"voxel size must be positive, got {voxel}")
        self.voxel = float(voxel)
        self.n = 0
        cap = 1 << max(int(capacity - 1).bit_length(), 4)
        self._table = np.full(2 * cap, _EMPTY, dtype=np.int64)
        self._keys = np.zeros(cap, dtype=np.int64)
        self._sums = np.zeros((2, cap, 4), dtype=np.float64)
        self._counts = np.zeros((2, cap), dtype=np.int64)
        self._votes = np.zeros((2, cap), dtype=np.int32)
        self._cur = np.zeros((2, cap), dtype=np.int32)

    def __len__(self) -> int:
        return self.n

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self._table, self._keys, self._sums, self._counts, self._votes, self._cur))

    def _grow(self, need: int) -> None:
        cap = self._keys.shape[0]
        if need <= cap:
            return
        new = cap
        while new < need:
            new *= 2
        self._keys = np.concatenate([self._keys, np.zeros(new - cap, dtype=np.int64)])
        self._sums = np.concatenate([self._sums, np.zeros((2, new - cap, 4))], axis=1)
        self._counts = np.concatenate([self._counts, np.zeros((2, new - cap), dtype=np.int64)], axis=1)
        self._votes = np.concatenate([self._votes, np.zeros((2, new - cap), dtype=np.int32)], axis=1)
        self._cur = np.concatenate([self._cur, np.zeros((2, new - cap), dtype=np.int32)], axis=1)
        # rehash the existing keys into a table twice the slot capacity (load factor <= 1/2)
        self._table = np.full(2 * new, _EMPTY, dtype=np.int64)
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
        slots = self.slots(xyz)
        xyzi = np.empty((slots.shape[0], 4), dtype=np.float64)
        xyzi[:, :3] = xyz
        xyzi[:, 3] = intensity
        mv = np.ascontiguousarray(moving, dtype=np.bool_)
        touched = np.empty(slots.shape[0], dtype=np.int64)
        _accumulate(slots, xyzi, mv, self._sums, self._counts, self._votes, self._cur, touched)
        return slots

    def votes(self) -> tuple[np.ndarray, np.ndarray]:
        """Per slot: in how many scans the voxel was seen static, and seen moving (per-scan point majority)."""
        return self._votes[0, : self.n].copy(), self._votes[1, : self.n].copy()

    def counts(self) -> tuple[np.ndarray, np.ndarray]:
        return self._counts[0, : self.n].copy(), self._counts[1, : self.n].copy()

    def cloud(self, which: str, select: np.ndarray | None = None) -> VoxelCloud:
        """Voxel means of 'static', 'moving' or 'all' points, over the voxels in ``select`` (bool per slot) that
        hold any such point, sorted by key so the output never depends on hash-table layout."""
        n = self.n
        if which == "all":
            sums = self._sums[0, :n] + self._sums[1, :n]
            count = self._counts[0, :n] + self._counts[1, :n]
        else:
            m = {"static": 0, "moving": 1}[which]
            sums, count = self._sums[m, :n], self._counts[m, :n]
        keep = count > 0
        if select is not None:
            keep &= select
        idx = np.flatnonzero(keep)
        idx = idx[np.argsort(self._keys[idx], kind="stable")]
        c = count[idx]
        mean = sums[idx] / c[:, None]
        return VoxelCloud(mean[:, :3], mean[:, 3], c, self._keys[idx].copy())
