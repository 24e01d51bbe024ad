"""Map-cleaning scores of the KTH dynamic-points-removal benchmark (method.md section 9), plus a ghost count that
the benchmark's radius rule cannot give.

Benchmark rule: every ground-truth map point (all scans in the world frame, labelled by the ground truth) counts as
kept when the output map has a point within ``radius`` (0.05 m). SA = kept static / static, DA = removed dynamic /
dynamic, AA = sqrt(SA * DA), HA = 2 SA DA / (SA + DA). As in the benchmark, dynamic means a moving class
(251..259) and every other point, unlabeled included, is static.

The radius rule also counts a moving point as kept when a *static* point lies within 5 cm of it (a tyre on the
road, a foot on the pavement, a pedestrian who stood still in other scans), so even a perfect map scores DA < 100.
Hence also: every map point is credited to its nearest ground-truth point (within the radius); ``ghost_map_points``
are the map points whose nearest ground-truth point is dynamic (ties go to static), and ``DA_nn`` is the share of
dynamic points no map point is credited to. A voxelised map's point is the mean of its voxel's points and may lie
up to half a voxel diagonal from them, so there a map point is credited to the dynamic point only when it is nearer
by more than that slack (exact attribution for raw maps, slack 0). This needs a second pass over the static
points, for the few map points near a dynamic one only.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..mapping.neighbours import RadiusIndex

BENCHMARK_RADIUS = 0.05


class MapScorer:
    """Accumulates kept/removed counts over ground-truth scans against one output map.

    Pass 1: ``add`` every scan. Then, when ``needs_second_pass``, ``add_static`` every scan's static points again.
    """

    def __init__(self, map_xyz: np.ndarray, radius: float = BENCHMARK_RADIUS, voxel: float = 0.0) -> None:
        self.map_xyz = np.asarray(map_xyz).reshape(-1, 3)  # float32 (a map file) stays so: the index widens exactly
        self.radius = float(radius)
        self.slack = 0.5 * math.sqrt(3.0) * float(voxel or 0.0)  # a voxel mean's largest offset from its points
        self._index = RadiusIndex(self.map_xyz, self.radius)
        self.static = self.static_kept = self.dynamic = self.dynamic_kept = 0
        self._dynamic_parts: list[np.ndarray] = []
        self._cand: np.ndarray | None = None  # map points within radius of a dynamic point
        self._cand_index: RadiusIndex | None = None  # the candidates, for the second pass

    def add(self, world_xyz: np.ndarray, dynamic: np.ndarray) -> None:
        """One scan's ground-truth points (world frame) and their dynamic flags."""
        if self._cand is not None:
            raise RuntimeError("add() after the second pass started")
        kept = self._index.within(world_xyz)
        dynamic = np.asarray(dynamic, dtype=bool)
        self.static += int((~dynamic).sum())
        self.static_kept += int((kept & ~dynamic).sum())
        self.dynamic += int(dynamic.sum())
        self.dynamic_kept += int((kept & dynamic).sum())
        if dynamic.any():
            self._dynamic_parts.append(np.asarray(world_xyz, dtype=np.float64)[dynamic])

    def _candidates(self) -> None:
        """Nearest dynamic point (squared distance, index) of every map point within the radius of one."""
        self._cand = np.zeros(0, dtype=np.int64)
        self._d_dyn = np.zeros(0)
        self._i_dyn = np.zeros(0, dtype=np.int64)
        if not self._dynamic_parts or self.map_xyz.shape[0] == 0:
            return
        # the few dynamic points search the map's index (not the whole map a dynamic index)
        d2, idx = self._index.nearest_query(np.concatenate(self._dynamic_parts))
        self._cand = np.flatnonzero(idx >= 0)
        self._d_dyn = d2[self._cand]
        self._i_dyn = idx[self._cand]
        self._d_static = np.full(self._cand.size, np.inf)
        if self._cand.size:
            self._cand_index = RadiusIndex(self.map_xyz[self._cand], self.radius, dilated=True)

    @property
    def needs_second_pass(self) -> bool:
        if self._cand is None:
            self._candidates()
        assert self._cand is not None
        return self._cand.size > 0

    def add_static(self, world_xyz: np.ndarray) -> None:
        """Second pass: one scan's static ground-truth points, to find the static distance of the candidates."""
        if not self.needs_second_pass or world_xyz.shape[0] == 0:
            return
        assert self._cand_index is not None
        # non-finite queries are safe: the kernels turn them away before indexing
        self._cand_index.min_squared_distance(world_xyz, self._d_static)

    def result(self) -> dict[str, Any]:
        """Counts and scores in percent (None where a class has no ground-truth point)."""
        sa = 100.0 * self.static_kept / self.static if self.static else None
        da = 100.0 * (self.dynamic - self.dynamic_kept) / self.dynamic if self.dynamic else None
        aa = ha = None
        if sa is not None and da is not None:
            aa = math.sqrt(sa * da)
            ha = 2 * sa * da / (sa + da) if sa + da > 0 else 0.0
        if self._cand is None:
            self._candidates()
        if self._cand is not None and self._cand.size:
            ghost = np.sqrt(self._d_dyn) + self.slack < np.sqrt(self._d_static)
        else:
            ghost = np.zeros(0, bool)
        credited = np.unique(self._i_dyn[ghost]).size if ghost.size else 0
        da_nn = 100.0 * (self.dynamic - credited) / self.dynamic if self.dynamic else None
        return {
            "SA": sa,
            "DA": da,
            "AA": aa,
            "HA": ha,
            "static_points": self.static,
            "static_kept": self.static_kept,
            "dynamic_points": self.dynamic,
            "dynamic_kept": self.dynamic_kept,
            "DA_nn": da_nn,
            "ghost_map_points": int(ghost.sum()),
        }
