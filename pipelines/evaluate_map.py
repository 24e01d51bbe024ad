"""evaluate-map: SA / DA / AA of a map against a store's ground truth (KTH benchmark rules, method.md section 9).

The ground-truth map is every selected scan's points in the world frame (the store's poses) with the store's
labels. By default the scans and the range window are those the map was built with (read from ``MAP.json``
written by build-map), so points the build never looked at do not count as lost.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from sgmos_tools.errors import InputError, StoreError
from sgmos_tools.evaluation.map import BENCHMARK_RADIUS, MapScorer
from sgmos_tools.frame_ranges import select_frames
from sgmos_tools.geometry import transform_points
from sgmos_tools.labels import is_moving_raw
from sgmos_tools.mapping.cloud_io import read_cloud
from sgmos_tools.mapping.neighbours import point_bounds
from sgmos_tools.mapping.range_window import range_window_mask
from sgmos_tools.store import SequenceStore, open_store

from .build_map import meta_path
from .progress import NullProgress, Progress

STATIC_CACHE_BYTES = 1 << 30  # static ground-truth points kept between the two passes (float64 world frame)


def read_map_meta(map_path: str | Path) -> dict[str, Any] | None:
    """The build-map metadata beside a map, or None (a map made elsewhere)."""
    p = meta_path(map_path)
    if not p.is_file():
        return None
    try:
        meta = json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise InputError(p, f"corrupt map metadata: {e}") from None
    return meta if isinstance(meta, dict) and meta.get("format") == "sgmos-map" else None


def evaluate_map(
    map_path: str | Path,
    gt_store: SequenceStore | str | Path,
    *,
    frames: str | None = None,
    min_range: float | None = None,
    max_range: float | None = None,
    radius: float = BENCHMARK_RADIUS,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Scores (percent), counts, ghosts and size of the map at ``map_path``; options default to the build's."""
    t0 = time.perf_counter()
    progress = progress or NullProgress()
    store = gt_store if isinstance(gt_store, SequenceStore) else open_store(gt_store)
    if not store.has_labels:
        raise StoreError(store.root, "has no ground-truth labels to evaluate a map against")
    map_xyz, _ = read_cloud(map_path)
    meta = read_map_meta(map_path) or {}
    if frames is None and meta.get("frames"):
        a, b = meta["frames"]
        frames = f"{a}:{b}"
    if min_range is None:
        min_range = meta.get("min_range")
    if max_range is None:
        max_range = meta.get("max_range")
    sel = select_frames(frames, len(store))
    lo = min_range or 0.0
    hi = max_range if max_range is not None else np.inf

    scorer = MapScorer(map_xyz, radius, voxel=float(meta.get("voxel") or 0.0))
    # the second pass needs every scan's static points again: keep them from the first pass while they fit in
    # STATIC_CACHE_BYTES (a short sequence), else read and transform them again
    cache: dict[int, np.ndarray] | None = {}
    cached = 0
    with progress.task("evaluate-map", total=len(sel)) as bar:
        for i in sel:
            world, dynamic = _gt_scan(store, i, lo, hi)
            scorer.add(world, dynamic)
            if cache is not None:
                cache[i] = world[~dynamic]
                cached += cache[i].nbytes
                if cached > STATIC_CACHE_BYTES:
                    cache = None
            bar.advance()

    if scorer.needs_second_pass:  # static distances of the few map points near a dynamic point
        with progress.task("evaluate-map (ghosts)", total=len(sel)) as bar:
            for i in sel:
                if cache is not None:
                    static = cache.pop(i)
                else:
                    world, dynamic = _gt_scan(store, i, lo, hi)
                    static = world[~dynamic]
                scorer.add_static(static)
                bar.advance()
    scores = scorer.result()
    if map_xyz.shape[0]:  # finite: the scorer's index refuses anything else
        lo_xyz, hi_xyz = point_bounds(map_xyz)
        extent = (hi_xyz - lo_xyz).round(3).tolist()
    else:
        extent = [0, 0, 0]
    return {
        "map": str(map_path),
        "gt_store": str(store.root),
        "frames": [sel.start, sel.stop],
        "min_range": min_range,
        "max_range": max_range,
        "radius_m": radius,
        **scores,
        "ghost_points": scores["dynamic_kept"],
        "map_points": int(map_xyz.shape[0]),
        "map_bytes": Path(map_path).stat().st_size,
        "map_extent_m": extent,
        "voxel": meta.get("voxel"),
        "labels": meta.get("labels"),
        "seconds": round(time.perf_counter() - t0, 3),
    }


def _gt_scan(store: SequenceStore, i: int, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """Ground-truth points of scan i in the world frame (inside the range window) and their dynamic flags."""
    pts = store.points(i)
    labels = store.labels(i)
    assert labels is not None
    valid = range_window_mask(pts, lo, hi)
    return transform_points(store.pose(i), pts[valid, :3].astype(np.float64)), is_moving_raw(labels[valid])


def evaluate_gt_cloud(
    map_path: str | Path,
    gt_cloud: str | Path,
    *,
    radius: float = BENCHMARK_RADIUS,
    export_gt: str | Path | None = None,
) -> dict[str, Any]:
    """Score a map against a DynamicMap_Benchmark ``gt_cloud.pcd`` exactly as the benchmark's scripts do.

    export_eval_pcd.cpp labels each ground-truth point 1 (removed) when the map's nearest point is farther than
    ``radius`` (0.05 m) and 0 (kept) otherwise; evaluate_all.py then counts SA = kept static / static and DA =
    removed dynamic / dynamic (ground truth: intensity 1 dynamic, anything else nonzero counts as dynamic in its
    totals too), AA = sqrt(SA DA), HA = 2 SA DA / (SA + DA), in percent. ``export_gt`` writes that labelled
    ground truth (the benchmark's ``eval/<method>_output_exportGT.pcd``). An empty map removes every point.
    """
    from sgmos_tools.io.pcd import read_pcd, write_pcd
    from sgmos_tools.mapping.neighbours import RadiusIndex

    t0 = time.perf_counter()
    map_xyz, _ = read_cloud(map_path)
    gt = read_pcd(gt_cloud)
    if "intensity" not in gt.fields:
        raise InputError(gt_cloud, "has no intensity field (the benchmark's label: 1 dynamic, 0 static)")
    label = gt.fields["intensity"]
    kept = RadiusIndex(map_xyz, radius).within(gt.xyz)
    et = np.where(kept, 0.0, 1.0).astype(np.float32)
    n_dynamic = int(np.count_nonzero(label))  # cnt_staticAdynamic
    n_static = int(label.shape[0] - n_dynamic)
    correct_static = int(np.count_nonzero((et == 0) & (label == 0)))
    correct_dynamic = int(np.count_nonzero((et == 1) & (label == 1)))
    sa = 100.0 * correct_static / n_static if n_static else None
    da = 100.0 * correct_dynamic / n_dynamic if n_dynamic else None
    aa = math.sqrt(sa * da) if sa is not None and da is not None else None
    ha = 2 * sa * da / (sa + da) if sa is not None and da is not None and sa + da > 0 else None
    if export_gt is not None:
        g = gt.fields
        write_pcd(export_gt, {"x": g["x"].astype(np.float32), "y": g["y"].astype(np.float32),
                              "z": g["z"].astype(np.float32), "intensity": et})  # fmt: skip
    return {
        "map": str(map_path),
        "gt_cloud": str(gt_cloud),
        "rule": f"benchmark: GT point kept iff the map's nearest point is within {radius} m",
        "SA": sa,
        "DA": da,
        "AA": aa,
        "HA": ha,
        "static_points": n_static,
        "dynamic_points": n_dynamic,
        "static_kept": correct_static,
        "dynamic_removed": correct_dynamic,
        "exported_static": int(np.count_nonzero(et == 0)),
        "exported_dynamic": int(np.count_nonzero(et)),
        "map_points": int(map_xyz.shape[0]),
        "radius_m": radius,
        "export_gt": None if export_gt is None else str(export_gt),
        "seconds": round(time.perf_counter() - t0, 2),
    }
