"""build-map: a store's scans, moved by their poses into the world frame, minus the points labelled moving,
accumulated into a fixed-origin voxel grid (or kept raw) and written as a PCD/PLY map.

Memory grows with the map (occupied voxels), not with the number of scans: scans are read and folded in one at a
time. The output depends only on the input (voxels are written in key order), so the same store and options give
the same bytes. Here: the options, the label sources and the loop over scans; which points are moving
(sgmos_tools/mapping/moving.py), the grid and the files (sgmos_tools/mapping/accumulate.py) are the library's.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sgmos_tools.errors import ConfigError
from sgmos_tools.frame_ranges import select_frames
from sgmos_tools.geometry import transform_points
from sgmos_tools.io.atomic import atomic_write_text
from sgmos_tools.mapping.accumulate import MapAccumulator, write_clouds
from sgmos_tools.mapping.cloud_io import check_cloud_path
from sgmos_tools.mapping.moving import select_moving
from sgmos_tools.store import SequenceStore, open_store
from sgmos_tools.store.scan_labels import ScanLabels

from .progress import NullProgress, Progress


@dataclass
class BuildMapResult:
    """What build-map wrote (map, removed cloud, preview, the JSON beside the map) and its counts, for the summary
    and the JSON."""

    out: Path
    dynamic_out: Path | None
    preview: Path | None
    meta: Path
    scans: int
    points_read: int
    points_used: int  # finite and inside the range window
    points_moving: int  # labelled moving (after --movable-only, with --dilate)
    points_dilated: int  # static-labelled points removed by --dilate
    points_dilated_world: int  # map points (voxels at --voxel > 0) removed by --dilate-world
    points_spared: int  # moving-labelled points kept by --movable-only
    map_points: int
    removed_points: int  # points (raw) or voxels in the removed cloud
    voxel: float
    labels: str
    seconds: float
    warnings: list[str] = field(default_factory=list)

    @property
    def scans_per_second(self) -> float:
        return self.scans / self.seconds if self.seconds > 0 else float("inf")

    def as_dict(self) -> dict[str, Any]:
        d = {k: str(v) if isinstance(v, Path) else v for k, v in asdict(self).items()}
        d["scans_per_second"] = round(self.scans_per_second, 2)
        return d


def meta_path(map_path: str | Path) -> Path:
    """The JSON written beside a map (``map.pcd`` -> ``map.pcd.json``): how it was built, read by evaluate-map."""
    p = Path(map_path)
    return p.with_name(p.name + ".json")


def _check_options(
    voxel: float,
    min_range: float | None,
    max_range: float | None,
    dilate: float,
    vote: float | None,
    vote_voxel: float | None,
    drop_moving: bool,
    dynamic_out: Path | None,
    movable_only: bool,
    dilate_world: float = 0.0,
) -> None:
    """ConfigError for options build-map cannot run with, or that need --drop-moving without it."""
    if voxel < 0:
        raise ConfigError(f"--voxel must be 0 (raw points) or positive, got {voxel}")
    if min_range is not None and min_range < 0:
        raise ConfigError(f"--min-range must not be negative, got {min_range}")
    if max_range is not None and max_range <= (min_range or 0.0):
        raise ConfigError(f"--max-range ({max_range}) must exceed --min-range ({min_range or 0.0})")
    if dilate < 0:
        raise ConfigError(f"--dilate must not be negative, got {dilate}")
    if not dilate_world >= 0:
        raise ConfigError(f"--dilate-world must not be negative, got {dilate_world}")
    if vote is not None and not 0.0 <= vote < 1.0:
        raise ConfigError(f"--vote is the share of static sightings a voxel must exceed, in [0, 1); got {vote}")
    if vote_voxel is not None and vote_voxel <= 0:
        raise ConfigError(f"--vote-voxel must be positive, got {vote_voxel}")
    if not drop_moving and (
        dilate > 0 or dilate_world > 0 or vote is not None or dynamic_out is not None or movable_only
    ):
        raise ConfigError("--dilate, --dilate-world, --vote, --movable-only and --dynamic-out need --drop-moving")


def _label_sources(
    store: SequenceStore,
    labels: str | Path,
    semantics: str | Path | None,
    *,
    drop_moving: bool,
    movable_only: bool,
    sel: range,
) -> tuple[ScanLabels | None, ScanLabels | None]:
    """Label selection: the labels that say which points move (None without --drop-moving) and those that name
    their classes for --movable-only (None: the labels' own), each checked over the frames ``sel`` up front."""
    source = ScanLabels(store, labels) if drop_moving else None
    sem_source = ScanLabels(store, semantics, what="--semantics") if movable_only and semantics else None
    for s in (source, sem_source):
        if s is not None:
            s.check(sel)
    return source, sem_source


@dataclass
class _Counts:
    """Points read, used (finite, inside the range window), moving, dilated and spared; scans without semantics."""

    read: int = 0
    used: int = 0
    moving: int = 0
    dilated: int = 0
    spared: int = 0
    no_sem: int = 0


def _accumulate(
    store: SequenceStore,
    sel: range,
    acc: MapAccumulator,
    source: ScanLabels | None,
    sem_source: ScanLabels | None,
    *,
    lo: float,
    hi: float,
    dilate: float,
    movable_only: bool,
    classes: bool,
    progress: Progress,
) -> _Counts:
    """Fold the scans ``sel`` of ``store`` into ``acc`` one at a time: the points inside the range window (lo, hi],
    moved into the world frame, flagged moving by the labels (none without ``source``)."""
    c = _Counts()
    with progress.task("build-map", total=len(sel)) as bar:
        for i in sel:
            pts = store.points(i)
            c.read += pts.shape[0]
            xyz = pts[:, :3].astype(np.float64)
            r = np.linalg.norm(xyz, axis=1)
            valid = np.isfinite(pts).all(axis=1) & (r > lo) & (r <= hi) & (r > 0)
            cls = None
            if source is not None:
                raw = source.raw(i)
                sem = sem_source.raw(i) if sem_source is not None else None
                picked = select_moving(
                    raw, valid, xyz, semantics=sem, classes=classes, movable_only=movable_only, dilate=dilate
                )
                moving, cls = picked.moving, picked.classes
                c.spared += picked.spared
                c.dilated += picked.dilated
                c.no_sem += picked.no_semantics
                labelled = picked.labelled
            else:
                moving = labelled = np.zeros(pts.shape[0], dtype=bool)
            world = transform_points(store.pose(i), xyz[valid])
            inten = pts[valid, 3].astype(np.float64)
            mv = moving[valid]
            c.used += int(valid.sum())
            c.moving += int(mv.sum())
            acc.add(world, inten, mv, cls[valid] if cls is not None else None, seeds=labelled[valid])
            bar.advance()
    return c


def _write_meta(
    result: BuildMapResult,
    store: SequenceStore,
    sel: range,
    *,
    drop_moving: bool,
    min_range: float | None,
    max_range: float | None,
    dilate: float,
    movable_only: bool,
    semantics: str | Path | None,
    vote: float | None,
    grid_voxel: float | None,
    attributes: bool,
    dilate_world: float = 0.0,
) -> None:
    """Write the JSON beside the map (:func:`meta_path`): how it was built, read back by evaluate-map."""
    meta = {
        "format": "sgmos-map",
        "store": str(store.root),
        "frames": [sel.start, sel.stop],
        "labels": result.labels,
        "drop_moving": drop_moving,
        "voxel": result.voxel,
        "min_range": min_range,
        "max_range": max_range,
        "dilate": dilate,
        "dilate_world": dilate_world,
        "movable_only": movable_only,
        "semantics": None if semantics is None else str(semantics),
        "vote": vote,
        "vote_voxel": grid_voxel if vote is not None else None,
        "map_points": result.map_points,
        "removed_points": result.removed_points,
        "dynamic_out": None if result.dynamic_out is None else str(result.dynamic_out),
        "attributes": ["scans_seen", "moving_share"] if attributes else [],
    }
    atomic_write_text(result.meta, json.dumps(meta, indent=1) + "\n")


def build_map(
    store: SequenceStore | str | Path,
    out: str | Path,
    *,
    labels: str | Path = "predictions",
    voxel: float = 0.1,
    drop_moving: bool = True,
    min_range: float | None = None,
    max_range: float | None = None,
    frames: str | None = None,
    dynamic_out: str | Path | None = None,
    dilate: float = 0.0,
    movable_only: bool = False,
    semantics: str | Path | None = None,
    vote: float | None = None,
    vote_voxel: float | None = None,
    preview: str | Path | None = None,
    attributes: bool = False,
    dilate_world: float = 0.0,
    progress: Progress | None = None,
) -> BuildMapResult:
    """Build the static map of ``store`` into ``out`` (.pcd or .ply); see the module docstring.

    ``voxel`` 0 keeps every point (raw resolution). ``vote`` F decides per voxel instead of per point: each scan
    that puts points in a voxel casts one vote, moving when at least half of its points there are labelled moving,
    else static; the voxel is kept, with all its points, iff its static votes exceed F times all its votes, and
    removed, with all its points, otherwise (so F = 0.5: kept when seen static in most scans that saw it).

    ``attributes`` adds per map point ``scans_seen`` (int32: the scans that put points into its voxel) and
    ``moving_share`` (float32: the share of those scans whose points there were mostly labelled moving), from the
    map's voxels or, at ``voxel`` 0, from a ``vote_voxel`` grid (0.1 m). The ``dynamic_out`` cloud is coloured by
    class (RGB): the SemanticKITTI palette when the labels or ``semantics`` name classes, else red.
    """
    t0 = time.perf_counter()
    progress = progress or NullProgress()
    store = store if isinstance(store, SequenceStore) else open_store(store)
    out = check_cloud_path(out)
    dyn = None if dynamic_out is None else check_cloud_path(dynamic_out)
    _check_options(voxel, min_range, max_range, dilate, vote, vote_voxel, drop_moving, dyn, movable_only, dilate_world)
    sel = select_frames(frames, len(store))
    source, sem_source = _label_sources(
        store, labels, semantics, drop_moving=drop_moving, movable_only=movable_only, sel=sel
    )
    acc = MapAccumulator(voxel, vote=vote, vote_voxel=vote_voxel, attributes=attributes, dilate_world=dilate_world)
    c = _accumulate(
        store,
        sel,
        acc,
        source,
        sem_source,
        lo=min_range or 0.0,
        hi=max_range if max_range is not None else np.inf,
        dilate=dilate,
        movable_only=movable_only,
        classes=dyn is not None,
        progress=progress,
    )
    clouds = acc.clouds(removed=dyn is not None or preview is not None, removed_classes=dyn is not None)
    prev = None if preview is None else Path(preview)
    write_clouds(clouds, out, dynamic_out=dyn, preview=prev)

    warnings = []
    if c.no_sem:
        warnings.append(
            f"--movable-only: {c.no_sem} scans have labels without semantic classes (only static/moving); "
            "every moving point of those scans was dropped (give --semantics ground-truth or a folder)"
        )
    result = BuildMapResult(
        out=out,
        dynamic_out=dyn,
        preview=prev,
        meta=meta_path(out),
        scans=len(sel),
        points_read=c.read,
        points_used=c.used,
        points_moving=c.moving,
        points_dilated=c.dilated,
        points_dilated_world=acc.n_dilated_world,
        points_spared=c.spared,
        map_points=int(clouds.map_xyz.shape[0]),
        removed_points=clouds.n_removed,
        voxel=float(voxel),
        labels=source.describe() if source is not None else "none (moving points kept)",
        seconds=time.perf_counter() - t0,
        warnings=warnings,
    )
    _write_meta(
        result,
        store,
        sel,
        drop_moving=drop_moving,
        min_range=min_range,
        max_range=max_range,
        dilate=dilate,
        movable_only=movable_only,
        semantics=semantics,
        vote=vote,
        grid_voxel=acc.grid_voxel,
        attributes=clouds.attributes is not None,
        dilate_world=dilate_world,
    )
    return result
