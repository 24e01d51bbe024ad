"""Relative poses between a store's scans, refined once per pair by point-to-plane ICP (`refine_pose`).

Real poses are not exact (KITTI's GPS/INS ground truth differs from the scans by decimetres over a few scans), and
every method that compares scans reads a pose error as motion. The geometric method and the network both take
their scan-to-scan poses from here, so both see the same refined poses.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

import numpy as np

from ..geometry import invert, relative_pose
from ..sensors.model import Sensor
from ..store.reader import SequenceStore
from .lru import LockedLru
from .normals import range_image_normals
from .params import GeometricParams
from .refine import coarse_image, refine_pose
from .sample import pixel_order

# the geometric method's settings, so that both methods refine alike: target points of a scan used to refine its
# pairs, and the range within which points (the vehicle itself) are not used
REFINE_POINTS = GeometricParams.refine_points
EGO_RANGE = GeometricParams.ego_range


class PairPoses(LockedLru):
    """T_j<-t for scans t, j of ``store``, from its poses, refined once per pair when ``refine`` (LRU caches of
    ``cache`` scans; safe to call from several threads)."""

    def __init__(
        self,
        store: SequenceStore,
        *,
        refine: bool = True,
        points: int = REFINE_POINTS,
        ego_range: float = EGO_RANGE,
        cache: int = 16,
    ) -> None:
        self.store, self.refine, self.points, self.ego_range = store, refine, points, ego_range
        self._cache_size = max(cache, 1)
        self._coarse: OrderedDict[int, tuple[np.ndarray, np.ndarray, Sensor]] = OrderedDict()
        self._pairs: OrderedDict[tuple[int, int], np.ndarray] = OrderedDict()  # (a, b), a < b -> refined T_b<-a
        self._samples: OrderedDict[int, np.ndarray] = OrderedDict()
        self._lock = threading.Lock()

    def coarse(self, i: int) -> tuple[np.ndarray, np.ndarray, Sensor]:
        """Scan i's coarse range image, its normals and sensor, for pose refinement (LRU cache)."""
        hit = self._cached(self._coarse, i)
        if hit is None:
            img, sensor = coarse_image(self.store.range_image(i, mmap=True), self.store.sensor)
            hit = (img, range_image_normals(img), sensor)
            self._keep(self._coarse, i, hit, self._cache_size)
        return hit

    def relative(self, t: int, j: int) -> np.ndarray:
        """T_j<-t (scan t's points into scan j's frame) from the store's poses, refined once per pair when asked.

        A pair is always refined the same way round (the earlier scan's points against the later scan's image),
        so the result does not depend on the order scans are processed in (a resumed run gives the same bytes).
        """
        if not self.refine:
            return relative_pose(self.store.pose(j), self.store.pose(t))
        a, b = min(t, j), max(t, j)
        T_ba = self._cached(self._pairs, (a, b))
        if T_ba is None:
            img, normals, sensor = self.coarse(b)
            T_ba, _ = refine_pose(self.sample(a), relative_pose(self.store.pose(b), self.store.pose(a)), img,
                                  normals, sensor)  # fmt: skip
            self._keep(self._pairs, (a, b), T_ba, 64 * self._cache_size)  # the oldest pairs of a long sequence go
        return T_ba if t == a else invert(T_ba)

    def sample(self, i: int, read: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """An evenly spread subset of scan i's points (inside the image, beyond the ego range) for refinement;
        ``read``: scan i's (xyz float64, row, col, ranges) when already read (its ranges numpy's norm to the last
        bit), so that they are not read again."""
        hit = self._cached(self._samples, i)
        if hit is None:
            if read is not None:
                xyz, row, col, r = read
            else:
                row, col = self.store.pixels(i)
                xyz = self.store.points(i)[:, :3].astype(np.float64)
                r = np.linalg.norm(xyz, axis=1)
            idx = np.flatnonzero((row >= 0) & (r >= self.ego_range))
            # taken in pixel order (then range), not file order, so a shuffled scan refines to the same pose
            idx = idx[pixel_order(row[idx], col[idx], r[idx], self.store.sensor.H, self.store.sensor.W)]
            step = max(1, idx.size // max(self.points, 1))
            hit = xyz[idx[::step]]
            self._keep(self._samples, i, hit, self._cache_size)
        return hit
