"""The model-free moving-point detector over a sequence store (map-cleaning.md section 6).

A point of scan t is moving when enough other scans, past and future, saw through its location; see
`GeometricParams` for the thresholds and `visibility` for the per-pair test.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ..errors import ConfigError
from ..labels import MOS_MOVING, MOS_STATIC
from ..store.reader import SequenceStore
from .firing import column_frames
from .grow import grow_3d, grow_region
from .lru import LockedLru
from .normals import point_geometry, range_image_normals
from .pairs import PairPoses
from .params import GeometricParams, neighbours
from .visibility import FREE, HIT, classify, count_states


@dataclass
class Detection:
    """Per point of one scan, in the scan's original order.

    mos: MOS class (1 static, 2 moving). prob: moving probability, the largest n_free / (n_free + n_hit + 1) of the
    vote bands (raised to 0.5 for points joined by region growing). n_free, n_hit: how many neighbouring scans saw
    through / hit the point (all of them).
    """

    mos: np.ndarray
    prob: np.ndarray
    n_free: np.ndarray
    n_hit: np.ndarray
    grown: int = 0

    @property
    def moving(self) -> np.ndarray:
        return self.mos == MOS_MOVING


class Evidence(NamedTuple):
    """What `GeometricDetector.decide` needs of one scan t: its points (float64, original order), their pixels
    (row -1: off the image), range image, ranges, active mask, normal image and per-point normals, and the FREE /
    HIT counts per vote band (n_bands, N)."""

    t: int
    xyz: np.ndarray
    row: np.ndarray
    col: np.ndarray
    image: np.ndarray
    r: np.ndarray
    active: np.ndarray
    normal_img: np.ndarray
    normals: np.ndarray
    n_free: np.ndarray
    n_hit: np.ndarray


class GeometricDetector(LockedLru):
    """Runs the visibility test of every scan of ``store`` against its neighbours; caches query range images."""

    def __init__(
        self, store: SequenceStore, params: GeometricParams | None = None, *, cache: int | None = None
    ) -> None:
        if store.sensor.projection != "uniform":
            raise ConfigError(
                f"{store.root}: the geometric method reads uniform range images, this store is in the "
                f"{store.sensor.projection!r} mode; preprocess it with a uniform sensor (run does so itself)"
            )
        self.store = store
        self.params = params or GeometricParams()
        # every scan within +-far of the target is reused by the next targets: keep them all, no more
        cache = cache if cache is not None else 2 * max(self.params.far, self.params.near) + 3
        self._cache: OrderedDict[int, np.ndarray] = OrderedDict()
        self._cache_size = max(cache, 1)
        p = self.params  # scan-to-scan poses, refined once per pair (the network reads the same ones)
        self.pairs = PairPoses(store, refine=p.refine_poses, points=p.refine_points, ego_range=p.ego_range,
                               cache=self._cache_size)  # fmt: skip
        self._firing: OrderedDict[int, tuple[np.ndarray, np.ndarray]] = OrderedDict()
        self._lock = threading.Lock()  # `detect` of several scans may run at once, in threads, on one detector

    def relative(self, t: int, j: int) -> np.ndarray:
        """T_j<-t from the store's poses, refined once per pair when asked (`PairPoses.relative`)."""
        return self.pairs.relative(t, j)

    def _points(self, t: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(xyz float64, row, col) of scan t's points."""
        row, col = self.store.pixels(t)
        return self.store.points(t)[:, :3].astype(np.float64), row, col

    def _active(self, row: np.ndarray, r: np.ndarray) -> np.ndarray:
        """The points the test labels: inside the image and beyond the ego range."""
        return (row >= 0) & (r >= self.params.ego_range)

    def _scan_inputs(self, t: int) -> tuple[np.ndarray, ...]:
        """(xyz float64, row, col, range image, ranges, active mask, normal image, per-point normals) of scan t."""
        xyz, row, col = self._points(t)
        image = np.asarray(self.store.range_image(t))
        normal_img = range_image_normals(image)
        r, normals = point_geometry(xyz, row, col, normal_img)
        return xyz, row, col, image, r, self._active(row, r), normal_img, normals

    def sample(self, i: int, inputs: tuple[np.ndarray, ...] | None = None) -> np.ndarray:
        """Scan i's refinement sample (`PairPoses.sample`); ``inputs``: its `_scan_inputs` when already read."""
        if inputs is None:
            return self.pairs.sample(i)
        xyz, row, col, _, r = inputs[:5]
        return self.pairs.sample(i, (xyz, row, col, r))

    def ranges(self, i: int) -> np.ndarray:
        """(H, W) float32 ranges of scan i (-1 empty), from a small LRU cache."""
        img = self._cached(self._cache, i)
        if img is None:
            img = np.ascontiguousarray(self.store.range_image(i, mmap=True)[0], dtype=np.float32)
            self._keep(self._cache, i, img, self._cache_size)
        return img

    def firing(self, i: int) -> tuple[np.ndarray, np.ndarray] | None:
        """(range image of scan i as fired (H, W) float32, its columns' firing frames <- its reference frame
        (W, 4, 4)) when scan i was deskewed and ``firing_poses`` is on; None: scan i is read as stored."""
        if not self.params.firing_poses or not self.store.is_deskewed(i):
            return None
        hit = self._cached(self._firing, i)
        if hit is None:
            from ..projection import project

            fired = self.store.raw_points(i)
            proj = project(fired, self.store.sensor)
            frames = column_frames(fired[:, :3], self.store.points(i)[:, :3], proj.col, self.store.sensor.W)
            hit = (np.ascontiguousarray(proj.image[0], dtype=np.float32), frames)
            self._keep(self._firing, i, hit, self._cache_size)
        return hit

    def states(self, t: int, xyz: np.ndarray, normals: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, ...]:
        """(offsets (K,), states (K, N) int8 NONE/FREE/HIT) of scan t's points against each neighbouring scan,
        one pair at a time (the reference for `counts`)."""
        store = self.store
        js = neighbours(t, len(store), self.params)
        out = np.zeros((len(js), xyz.shape[0]), dtype=np.int8)
        for k, j in enumerate(js):
            T = self.relative(t, j)  # takes scan t's points into scan j's frame
            fired = self.firing(j)
            ranges, columns = (self.ranges(j), None) if fired is None else (fired[0], fired[1] @ T)
            out[k] = classify(xyz, normals, active, T, ranges, store.sensor, columns, **self._test_kwargs(t))
        return np.asarray(js, dtype=np.int64) - t, out

    def half_cols(self, t: int) -> int:
        """The column half window for scan t: none when the scan has ``dense_columns`` points or more per pixel
        of its image (a real sensor's firings binned into fewer columns), as each pixel's nearest return then
        already spans the azimuths between its firings; else ``window_cols`` (one ray per column)."""
        p, sensor = self.params, self.store.sensor
        dense = p.dense_columns > 0 and self.store.num_points(t) >= p.dense_columns * sensor.H * sensor.W
        return 0 if dense else p.window_cols

    def _test_kwargs(self, t: int) -> dict[str, float | int]:
        p = self.params
        return {
            "half_rows": p.window_rows,
            "half_cols": self.half_cols(t),
            "tau0": p.tau0,
            "tau_rel": p.tau_rel,
            "beam_scale": p.beam_scale,
            "max_incidence": p.max_incidence,
            "default_incidence": p.default_incidence,
            "ego_range": p.ego_range,
            "max_view_change": p.max_view_change,
            "lateral_margin": p.lateral_margin,
            "wide_from": p.dense_wide_from if p.dense_wide_from > 0 else math.inf,
        }

    def counts(self, t: int, xyz: np.ndarray, normals: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, ...]:
        """(n_free, n_hit), each (len(vote_from), N): the FREE / HIT counts of `states` per vote band, computed in
        one parallel pass over all neighbouring scans (the fast path of `detect`)."""
        Ts, ranges, band_of, n_bands, columns, rolling = self._query_stack(t)
        return count_states(xyz, normals, active, Ts, ranges, band_of, n_bands, self.store.sensor, columns, rolling,
                            **self._test_kwargs(t))  # fmt: skip

    def _query_stack(self, t: int) -> tuple[Any, ...]:
        """(poses T_j<-t (K, 4, 4), range images (K, H, W), vote bands reached by each, band count, firing poses
        (K, W, 4, 4) or None, rolling (K,) bool or None) of scan t's K neighbours j, as `count_states` takes them
        (refining the pairs not yet refined); a deskewed neighbour is read as fired (`firing`)."""
        js = neighbours(t, len(self.store), self.params)
        bands = np.asarray(sorted(set(self.params.vote_from)), dtype=np.int64)
        offsets = np.abs(np.asarray(js, dtype=np.int64) - t)
        band_of = np.searchsorted(bands, offsets, side="right")  # how many bands' "at least m apart" it meets
        Ts = np.stack([self.relative(t, j) for j in js]) if js else np.zeros((0, 4, 4))
        sensor = self.store.sensor
        fired = [self.firing(j) for j in js]
        images = [self.ranges(j) if f is None else f[0] for j, f in zip(js, fired, strict=True)]
        ranges = np.stack(images) if js else np.zeros((0, sensor.H, sensor.W), np.float32)
        if all(f is None for f in fired):
            return Ts, ranges, band_of, len(bands), None, None
        rolling = np.array([f is not None for f in fired])
        columns = np.stack([np.broadcast_to(T, (sensor.W, 4, 4)) if f is None else f[1] @ T
                            for f, T in zip(fired, Ts, strict=True)])  # fmt: skip
        return Ts, ranges, band_of, len(bands), columns, rolling

    def states_counts(self, offsets: np.ndarray, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n_free, n_hit) per vote band from per-scan `states`: the reference the fused `counts` must equal."""
        bands = sorted(set(self.params.vote_from))
        n_free = np.zeros((len(bands), states.shape[1]), dtype=np.int16)
        n_hit = np.zeros_like(n_free)
        for b, m in enumerate(bands):
            sel = np.abs(offsets) >= m
            n_free[b] = np.count_nonzero(states[sel] == FREE, axis=0)
            n_hit[b] = np.count_nonzero(states[sel] == HIT, axis=0)
        return n_free, n_hit

    def vote(self, n_free: np.ndarray, n_hit: np.ndarray) -> tuple[np.ndarray, ...]:
        """(moving, prob, n_free, n_hit) per point: the vote rule over the scans at least m apart, for each m of
        ``vote_from`` (one row of the counts each); a slow object still answers HIT from near scans, yet far ones
        see through its place. The counts returned are those of the first band (all neighbours)."""
        p = self.params
        moving = np.zeros(n_free.shape[1], dtype=bool)
        prob = np.zeros(n_free.shape[1], dtype=np.float32)
        for f, h in zip(n_free, n_hit, strict=True):
            moving |= (f >= p.min_free) & (f >= p.free_ratio * (f + h))
            prob = np.maximum(prob, f / (f + h + 1.0))
        return moving, prob, n_free[0], n_hit[0]

    def detect(self, t: int) -> Detection:
        """MOS classes and moving probabilities of every point of scan t."""
        return self.decide(self.evidence(t))

    def evidence(self, t: int) -> Evidence:
        """Scan t's points, normals and their FREE / HIT counts against every neighbour: the test part of `detect`,
        which `decide` finishes (vote and growth)."""
        inputs = self._scan_inputs(t)
        xyz, row, col, image, r, active, normal_img, normals = inputs
        if self.params.refine_poses:
            self.sample(t, inputs)  # from what was just read, for the pairs `counts` refines, not read again
        n_free_b, n_hit_b = self.counts(t, xyz, normals, active)
        return Evidence(t, xyz, row, col, image, r, active, normal_img, normals, n_free_b, n_hit_b)

    def decide(self, ev: Evidence) -> Detection:
        """The vote and region growing over scan ``ev.t``'s `evidence`: its `Detection`."""
        p, store, t = self.params, self.store, ev.t
        xyz, row, col, image, r, active = ev.xyz, ev.row, ev.col, ev.image, ev.r, ev.active
        normal_img, normals, n_hit_b = ev.normal_img, ev.normals, ev.n_hit
        moving, prob, n_free, n_hit = self.vote(ev.n_free, ev.n_hit)
        n_neighbours = len(neighbours(t, len(store), p))
        moving &= active
        grown_count = 0
        if p.grow and moving.any():
            grown = self._grow(image, store.index_map(t), moving, n_free, n_hit, normal_img, n_neighbours)
            rg = image[0][np.maximum(row, 0), np.maximum(col, 0)]
            near_winner = np.abs(r - rg) <= p.grow_tau0 + p.grow_rel * r
            joined = active & ~moving & grown[np.maximum(row, 0), np.maximum(col, 0)] & near_winner
            grown_count = int(joined.sum())
            moving |= joined
            prob[joined] = np.maximum(prob[joined], 0.5)
        if p.grow and p.grow_radius > 0.0 and moving.any():
            # the far band confirms static when it holds 4 scans or more (so that half of them is 2 at least);
            # a short sequence (six KITTI scans) uses all of them
            bands = sorted(set(p.vote_from))
            band = max(b for b, m in enumerate(bands) if m <= p.static_from) if bands[0] <= p.static_from else 0
            n_far = sum(abs(j - t) >= bands[band] for j in neighbours(t, len(store), p))
            band = band if n_far >= 4 else 0
            n_far = n_far if band else n_neighbours
            joined = self._grow_3d(xyz, moving, active, normals, n_free, n_hit_b[band], n_far)
            grown_count += int(joined.sum())
            moving |= joined
            prob[joined] = np.maximum(prob[joined], 0.5)
        mos = np.where(moving, MOS_MOVING, MOS_STATIC).astype(np.int64)
        return Detection(mos, prob, n_free, n_hit, grown_count)

    def _max_hits(self, n_neighbours: int) -> int:
        # "seen occupied, never seen through" needs grow_max_hits scans, or half of them in a short sequence
        return min(self.params.grow_max_hits, max(2, -(-n_neighbours // 2)))

    def _grow_3d(
        self,
        xyz: np.ndarray,
        moving: np.ndarray,
        active: np.ndarray,
        normals: np.ndarray,
        n_free: np.ndarray,
        n_hit_far: np.ndarray,
        n_far: int,
    ) -> np.ndarray:
        """(N,) bool points joined by `grow_3d` from the moving points; level surfaces and points confirmed static
        (by the far band's hits) are closed to it."""
        p = self.params
        level = np.abs(np.nan_to_num(normals[:, 2])) > p.ground_normal_z
        static = (n_free == 0) & (n_hit_far >= self._max_hits(n_far)) & (p.grow_max_hits > 0)
        open_ = active & ~moving & ~level & ~static
        return grow_3d(xyz, moving, open_, radius=p.grow_radius, steps=p.grow_radius_steps)

    def _grow(
        self,
        image: np.ndarray,
        index: np.ndarray,
        moving: np.ndarray,
        n_free: np.ndarray,
        n_hit: np.ndarray,
        normal_img: np.ndarray,
        n_neighbours: int,
    ) -> np.ndarray:
        p = self.params
        max_hits = self._max_hits(n_neighbours)
        win = index >= 0
        idx = np.where(win, index, 0)
        seeds = win & moving[idx]
        confirmed_static = win & (n_free[idx] == 0) & (n_hit[idx] >= max_hits) & (p.grow_max_hits > 0)
        level = np.abs(np.nan_to_num(normal_img[..., 2])) > p.ground_normal_z
        blocked = confirmed_static | level | ~win
        return grow_region(image[0], seeds, blocked, tau0=p.grow_tau0, rel=p.grow_rel, steps=p.grow_steps)
