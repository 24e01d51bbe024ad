"""Map-cleaning scores of the KTH dynamic-points-removal benchmark (method.md section 9).

Every ground-truth map point (all scans in the world frame, labelled by the ground truth) counts as kept when the
output map has a point within ``radius`` (0.05 m). SA = kept static / static, DA = removed dynamic / dynamic,
AA = sqrt(SA * DA), HA = 2 SA DA / (SA + DA). As in the benchmark, dynamic means a moving class (251..259) and
every other point, unlabeled included, is static.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .neighbours import RadiusIndex

BENCHMARK_RADIUS = 0.05


class MapScorer:
    """Accumulates kept/removed counts over ground-truth scans against one output map."""

    def __init__(self, map_xyz: np.ndarray, radius: float = BENCHMARK_RADIUS) -> None:
        self.map_xyz = np.asarray(map_xyz, dtype=np.float64).reshape(-1, 3)
        self.radius = float(radius)
        self._index = RadiusIndex(self.map_xyz, self.radius)
        self.static = self.static_kept = self.dynamic = self.dynamic_kept = 0
        self._dynamic_parts: list[np.ndarray] = []

    def add(self, world_xyz: np.ndarray, dynamic: np.ndarray) -> None:
        """One scan's ground-truth points (world frame) and their dynamic flags."""
        kept = self._index.within(world_xyz)
        dynamic = np.asarray(dynamic, dtype=bool)
        self.static += int((~dynamic).sum())
        self.static_kept += int((kept & ~dynamic).sum())
        self.dynamic += int(dynamic.sum())
        self.dynamic_kept += int((kept & dynamic).sum())
        if dynamic.any():
            self._dynamic_parts.append(np.asarray(world_xyz, dtype=np.float64)[dynamic])

    def ghost_map_points(self) -> int:
        """Output map points lying within ``radius`` of a ground-truth dynamic point: the ghosts left."""
        if not self._dynamic_parts or self.map_xyz.shape[0] == 0:
            return 0
        dyn = np.concatenate(self._dynamic_parts)
        return int(RadiusIndex(dyn, self.radius).within(self.map_xyz).sum())

    def result(self) -> dict[str, Any]:
        """Counts and scores in percent (None where a class has no ground-truth point)."""
        sa = 100.0 * self.static_kept / self.static if self.static else None
        da = 100.0 * (self.dynamic - self.dynamic_kept) / self.dynamic if self.dynamic else None
        aa = ha = None
        if sa is not None and da is not None:
            aa = math.sqrt(sa * da)
            ha = 2 * sa * da / (sa + da) if sa + da > 0 else 0.0
        return {
            "SA": sa,
            "DA": da,
            "AA": aa,
            "HA": ha,
            "static_points": self.static,
            "static_kept": self.static_kept,
            "dynamic_points": self.dynamic,
            "dynamic_kept": self.dynamic_kept,
            "ghost_map_points": self.ghost_map_points(),
        }
