"""build-map: a store's scans, moved by their poses into the world frame, minus the points labelled moving,
accumulated into a fixed-origin voxel grid (or kept raw) and written as a PCD/PLY map.

Memory grows with the map (occupied voxels), not with the number of scans: scans are read and folded in one at a
time. The output depends only on the input (voxels are written in key order), so the same store and options give
the same bytes.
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
from sgmos_tools.mapping.cloud_io import check_cloud_path, write_cloud
from sgmos_tools.mapping.neighbours import RadiusIndex
from sgmos_tools.mapping.voxel_grid import VoxelGrid
from sgmos_tools.store import SequenceStore, open_store
from sgmos_tools.store.scan_labels import ScanLabels, has_semantics, movable_mask, moving_mask

from .progress import NullProgress, Progress

DEFAULT_VOTE_VOXEL = 0.1


@dataclass
class BuildMapResult:
    out: Path
    dynamic_out: Path | None
    preview: Path | None
    meta: Path
    scans: int
    points_read: int
    points_used: int  # finite and inside the range window
    points_moving: int  # labelled moving (after --movable-only, with --dilate)
    points_dilated: int  # static-labelled points removed by --dilate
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
) -> None:
    if voxel < 0:
        raise ConfigError(f"--voxel must be 0 (raw points) or positive, got {voxel}")
    if min_range is not None and min_range < 0:
        raise ConfigError(f"--min-range must not be negative, got {min_range}")
    if max_range is not None and max_range <= (min_range or 0.0):
        raise ConfigError(f"--max-range ({max_range}) must exceed --min-range ({min_range or 0.0})")
    if dilate < 0:
        raise ConfigError(f"--dilate must not be negative, got {dilate}")
    if vote is not None and not 0.0 <= vote < 1.0:
        raise ConfigError(f"--vote is the share of static sightings a voxel must exceed, in [0, 1); got {vote}")
    if vote_voxel is not None and vote_voxel <= 0:
        raise ConfigError(f"--vote-voxel must be positive, got {vote_voxel}")
    if not drop_moving and (dilate > 0 or vote is not None or dynamic_out is not None or movable_only):
        raise ConfigError("--dilate, --vote, --movable-only and --dynamic-out need --drop-moving")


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
    _check_options(voxel, min_range, max_range, dilate, vote, vote_voxel, drop_moving, dyn, movable_only)
    sel = select_frames(frames, len(store))
    source = ScanLabels(store, labels) if drop_moving else None
    sem_source = ScanLabels(store, semantics, what="--semantics") if movable_only and semantics else None
    for s in (source, sem_source):
        if s is not None:
            s.check(sel)

    with_votes = vote is not None or attributes
    grid_voxel = voxel if voxel > 0 else (vote_voxel or DEFAULT_VOTE_VOXEL) if with_votes else None
    grid = VoxelGrid(grid_voxel, votes=with_votes) if grid_voxel else None
    raw_parts: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]] = []
    slot_class = np.zeros(0, dtype=np.uint16)  # per voxel (voxel > 0, --dynamic-out): class of its removed points
    c = dict.fromkeys(("read", "used", "moving", "dilated", "spared", "no_sem"), 0)
    lo = min_range or 0.0
    hi = max_range if max_range is not None else np.inf

    with progress.task("build-map", total=len(sel)) as bar:
        for i in sel:
            pts = store.points(i)
            c["read"] += pts.shape[0]
            xyz = pts[:, :3].astype(np.float64)
            r = np.linalg.norm(xyz, axis=1)
            valid = np.isfinite(pts).all(axis=1) & (r > lo) & (r <= hi) & (r > 0)
            cls = None
            if source is not None:
                raw = source.raw(i)
                moving = moving_mask(raw) & valid
                if dyn is not None:
                    sem = sem_source.raw(i) if sem_source is not None else raw
                    cls = (sem & 0xFFFF).astype(np.uint16)
                if movable_only:
                    sem = sem_source.raw(i) if sem_source is not None else raw if has_semantics(raw) else None
                    if sem is None:
                        c["no_sem"] += 1
                    else:
                        spare = moving & ~movable_mask(sem)
                        c["spared"] += int(spare.sum())
                        moving &= ~spare
                if dilate > 0 and moving.any():
                    cand = valid & ~moving
                    near = RadiusIndex(xyz[moving], dilate).within(xyz[cand])
                    c["dilated"] += int(near.sum())
                    moving[np.flatnonzero(cand)[near]] = True
            else:
                moving = np.zeros(pts.shape[0], dtype=bool)
            world = transform_points(store.pose(i), xyz[valid])
            inten = pts[valid, 3].astype(np.float64)
            mv = moving[valid]
            c["used"] += int(valid.sum())
            c["moving"] += int(mv.sum())
            slots = grid.add(world, inten, mv) if grid is not None else None
            cv = cls[valid] if cls is not None else None
            if cv is not None and voxel > 0 and slots is not None:
                if slot_class.shape[0] < len(grid):
                    slot_class = np.concatenate([slot_class, np.zeros(len(grid) - slot_class.shape[0], np.uint16)])
                slot_class[slots] = cv  # every point, then the moving ones: a voxel shows what moved there
                slot_class[slots[mv]] = cv[mv]
            if voxel == 0:
                raw_parts.append((world.astype(np.float32), inten.astype(np.float32), mv, slots, cv))
            bar.advance()

    keep_voxel = None
    seen = share = None
    if with_votes and grid is not None:
        n_static, n_moving = grid.votes()
        if vote is not None:
            keep_voxel = n_static > vote * (n_static + n_moving)
        if attributes:
            seen = (n_static + n_moving).astype(np.int32)
            share = (n_moving / np.maximum(seen, 1)).astype(np.float32)
    map_slots = rem_class = None
    if voxel > 0:
        assert grid is not None
        kept = grid.cloud("static") if keep_voxel is None else grid.cloud("all", keep_voxel)
        map_xyz, map_i, map_slots = kept.xyz, kept.intensity, kept.slots
        del kept
        rem_xyz, rem_i = np.zeros((0, 3)), np.zeros(0)
        n_removed = grid.occupied("moving") if keep_voxel is None else grid.occupied("all", ~keep_voxel)
        if dyn is not None or preview is not None:  # the removed cloud only when someone looks at it
            gone = grid.cloud("moving") if keep_voxel is None else grid.cloud("all", ~keep_voxel)
            rem_xyz, rem_i = gone.xyz, gone.intensity
            if dyn is not None and gone.slots is not None:
                rem_class = slot_class[gone.slots] if slot_class.shape[0] else np.full(len(gone.slots), 251)
    else:
        map_xyz, map_i, rem_xyz, rem_i, map_slots, rem_class = _split_raw(raw_parts, keep_voxel)
        raw_parts.clear()
        n_removed = rem_xyz.shape[0]

    extra = None
    if attributes and seen is not None and share is not None and map_slots is not None:
        extra = {"scans_seen": seen[map_slots], "moving_share": share[map_slots]}
    write_cloud(out, map_xyz, map_i, extra=extra)
    if dyn is not None:
        from sgmos_tools.viz.colors import class_rgb

        rgb = class_rgb(rem_class if rem_class is not None else np.full(rem_xyz.shape[0], 251))
        write_cloud(dyn, rem_xyz, rem_i, colors=rgb)
    prev = None
    if preview is not None:
        from sgmos_tools.mapping.preview import render_birdseye, save_png

        prev = Path(preview)
        save_png(prev, render_birdseye(map_xyz, rem_xyz))

    warnings = []
    if c["no_sem"]:
        warnings.append(
            f"--movable-only: {c['no_sem']} scans have labels without semantic classes (only static/moving); "
            "every moving point of those scans was dropped (give --semantics ground-truth or a folder)"
        )
    result = BuildMapResult(
        out=out,
        dynamic_out=dyn,
        preview=prev,
        meta=meta_path(out),
        scans=len(sel),
        points_read=c["read"],
        points_used=c["used"],
        points_moving=c["moving"],
        points_dilated=c["dilated"],
        points_spared=c["spared"],
        map_points=int(map_xyz.shape[0]),
        removed_points=n_removed,
        voxel=float(voxel),
        labels=source.describe() if source is not None else "none (moving points kept)",
        seconds=time.perf_counter() - t0,
        warnings=warnings,
    )
    meta = {
        "format": "sgmos-map",
        "store": str(store.root),
        "frames": [sel.start, sel.stop],
        "labels": result.labels,
        "drop_moving": drop_moving,
        "voxel": float(voxel),
        "min_range": min_range,
        "max_range": max_range,
        "dilate": dilate,
        "movable_only": movable_only,
        "semantics": None if semantics is None else str(semantics),
        "vote": vote,
        "vote_voxel": grid_voxel if vote is not None else None,
        "map_points": result.map_points,
        "removed_points": result.removed_points,
        "dynamic_out": None if dyn is None else str(dyn),
        "attributes": ["scans_seen", "moving_share"] if extra is not None else [],
    }
    atomic_write_text(result.meta, json.dumps(meta, indent=1) + "\n")
    return result


def _split_raw(
    parts: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]],
    keep_voxel: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Raw mode: kept and removed points, by their own labels or by their voxel's vote; also the kept points'
    voxel slots (when a grid ran) and the removed points' classes (when kept for --dynamic-out)."""
    if not parts:
        z = np.zeros((0, 3), dtype=np.float32)
        return z, np.zeros(0, np.float32), z, np.zeros(0, np.float32), None, None
    xyz = np.concatenate([p[0] for p in parts])
    inten = np.concatenate([p[1] for p in parts])
    slots = np.concatenate([p[3] for p in parts]) if parts[0][3] is not None else None  # type: ignore[misc]
    if keep_voxel is None:
        gone = np.concatenate([p[2] for p in parts])
    else:
        gone = ~keep_voxel[slots]  # type: ignore[index]
    cls = np.concatenate([p[4] for p in parts])[gone] if parts[0][4] is not None else None  # type: ignore[misc]
    return xyz[~gone], inten[~gone], xyz[gone], inten[gone], None if slots is None else slots[~gone], cls
