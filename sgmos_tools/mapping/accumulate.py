"""A static map folded together one scan at a time (:class:`MapAccumulator`): world-frame points into a
fixed-origin voxel grid, or kept raw, with per-voxel votes when asked; then split into the map and the removed
cloud (:class:`MapClouds`) and written as PCD/PLY files and a preview (:func:`write_clouds`).

Memory grows with the map (occupied voxels), not with the number of scans; voxels come out in key order, so the
same scans give the same bytes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..labels import PRED_MOVING
from .cloud_io import write_cloud
from .neighbours import RadiusIndex
from .voxel_grid import VoxelGrid

DEFAULT_VOTE_VOXEL = 0.1

_RawPart = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]


@dataclass
class MapClouds:
    """The map's points and intensities, the removed cloud's (empty unless asked for, at a voxel size > 0), the
    removed points' classes (None: unknown), how many points (raw) or voxels were removed, and the per-point
    attributes (``scans_seen``, ``moving_share``) when asked for."""

    map_xyz: np.ndarray
    map_intensity: np.ndarray
    removed_xyz: np.ndarray
    removed_intensity: np.ndarray
    removed_class: np.ndarray | None
    n_removed: int
    attributes: dict[str, np.ndarray] | None


class MapAccumulator:
    """Scans folded into a map: voxel means at ``voxel`` > 0, every point at 0.

    ``vote`` F (None: decide per point) keeps a voxel iff its static votes exceed F times all its votes (one vote
    per scan that put points in it); ``attributes`` keeps per-voxel ``scans_seen`` and ``moving_share``. At voxel 0
    both count on a grid of ``vote_voxel`` (default 0.1 m) beside the raw points. ``dilate_world`` R > 0 then also
    removes every map point (a voxel's mean at ``voxel`` > 0) within R of a point labelled moving in any scan (the
    ``seeds`` of `add`): the points of a moving object that its labels missed next to those they caught, in this
    scan or another, and what touches them (the road under tyres).
    """

    def __init__(
        self,
        voxel: float,
        *,
        vote: float | None = None,
        vote_voxel: float | None = None,
        attributes: bool = False,
        dilate_world: float = 0.0,
    ) -> None:
        self.voxel = voxel
        self.dilate_world = dilate_world
        self.n_dilated_world = 0  # map points (voxels at voxel > 0) that dilate_world removed
        self._seed_parts: list[np.ndarray] = []  # with dilate_world: the points labelled moving, float32
        self.vote = vote
        self.attributes = attributes
        with_votes = vote is not None or attributes
        self.with_votes = with_votes
        self.grid_voxel = voxel if voxel > 0 else (vote_voxel or DEFAULT_VOTE_VOXEL) if with_votes else None
        self.grid = VoxelGrid(self.grid_voxel, votes=with_votes) if self.grid_voxel else None
        self._raw_parts: list[_RawPart] = []
        self._slot_class = np.zeros(0, dtype=np.uint16)  # per voxel (voxel > 0, classes given): removed points' class

    def add(
        self,
        world: np.ndarray,
        intensity: np.ndarray,
        moving: np.ndarray,
        classes: np.ndarray | None,
        seeds: np.ndarray | None = None,
    ) -> None:
        """Fold in one scan's world-frame points (float64 (N, 3)), intensities, moving flags (the points removed)
        and, for the removed cloud's colours, classes (None: not wanted); ``seeds``: the points labelled moving,
        before any dilation (None: ``moving``), which ``dilate_world`` measures from."""
        grid = self.grid
        slots = grid.add(world, intensity, moving) if grid is not None else None
        if classes is not None and self.voxel > 0 and grid is not None and slots is not None:
            if self._slot_class.shape[0] < len(grid):
                grow = np.zeros(len(grid) - self._slot_class.shape[0], np.uint16)
                self._slot_class = np.concatenate([self._slot_class, grow])
            self._slot_class[slots] = classes  # every point, then the moving ones: a voxel shows what moved there
            self._slot_class[slots[moving]] = classes[moving]
        if self.voxel == 0:
            self._raw_parts.append((world.astype(np.float32), intensity.astype(np.float32), moving, slots, classes))
        if self.dilate_world > 0:
            seed = moving if seeds is None else seeds
            if seed.any():
                self._seed_parts.append(world[seed].astype(np.float32))

    def clouds(self, *, removed: bool, removed_classes: bool) -> MapClouds:
        """The map and what it removed; at a voxel size > 0 the removed cloud is built only when ``removed`` (someone
        looks at it), and its classes only with ``removed_classes``. Releases the raw points."""
        keep_voxel = None
        seen = share = None
        if self.with_votes and self.grid is not None:
            n_static, n_moving = self.grid.votes()
            if self.vote is not None:
                keep_voxel = n_static > self.vote * (n_static + n_moving)
            if self.attributes:
                seen = (n_static + n_moving).astype(np.int32)
                share = (n_moving / np.maximum(seen, 1)).astype(np.float32)
        map_slots: np.ndarray | None
        rem_class = None
        if self.voxel > 0:
            grid = self.grid
            assert grid is not None
            kept = grid.cloud("static") if keep_voxel is None else grid.cloud("all", keep_voxel)
            map_xyz, map_i, map_slots = kept.xyz, kept.intensity, kept.slots
            del kept
            rem_xyz, rem_i = np.zeros((0, 3)), np.zeros(0)
            n_removed = grid.occupied("moving") if keep_voxel is None else grid.occupied("all", ~keep_voxel)
            if removed:
                gone = grid.cloud("moving") if keep_voxel is None else grid.cloud("all", ~keep_voxel)
                rem_xyz, rem_i = gone.xyz, gone.intensity
                if removed_classes and gone.slots is not None:
                    sc = self._slot_class
                    rem_class = sc[gone.slots] if sc.shape[0] else np.full(len(gone.slots), PRED_MOVING)
        else:
            map_xyz, map_i, rem_xyz, rem_i, map_slots, rem_class = _split_raw(self._raw_parts, keep_voxel)
            self._raw_parts.clear()
            n_removed = rem_xyz.shape[0]
        if self.dilate_world > 0:
            refs = _concat_points(self._seed_parts)
            self._seed_parts.clear()
            near = RadiusIndex(refs, self.dilate_world).within(map_xyz) if refs.shape[0] else np.zeros(0, bool)
            if near.any():
                self.n_dilated_world = int(near.sum())
                n_removed += self.n_dilated_world
                if self.voxel == 0 or removed:
                    rem_xyz = np.concatenate([rem_xyz, map_xyz[near]]).astype(map_xyz.dtype)
                    rem_i = np.concatenate([rem_i, map_i[near]]).astype(map_i.dtype)
                    if rem_class is not None:
                        rem_class = np.concatenate(
                            [rem_class, np.full(self.n_dilated_world, PRED_MOVING, rem_class.dtype)]
                        )
                map_xyz, map_i = map_xyz[~near], map_i[~near]
                map_slots = None if map_slots is None else map_slots[~near]
        extra = None
        if seen is not None and share is not None and map_slots is not None:
            extra = {"scans_seen": seen[map_slots], "moving_share": share[map_slots]}
        return MapClouds(map_xyz, map_i, rem_xyz, rem_i, rem_class, n_removed, extra)


def _concat_points(parts: list[np.ndarray]) -> np.ndarray:
    return np.concatenate(parts) if parts else np.zeros((0, 3), dtype=np.float32)


def _split_raw(
    parts: list[_RawPart], keep_voxel: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Raw mode: kept and removed points, by their own labels or by their voxel's vote; also the kept points'
    voxel slots (when a grid ran) and the removed points' classes (when kept for --dynamic-out)."""
    if not parts:
        z = np.zeros((0, 3), dtype=np.float32)
        return z, np.zeros(0, np.float32), z, np.zeros(0, np.float32), None, None
    xyz = np.concatenate([p[0] for p in parts])
    inten = np.concatenate([p[1] for p in parts])
    slot_parts = [p[3] for p in parts if p[3] is not None]
    slots = np.concatenate(slot_parts) if parts[0][3] is not None else None
    if keep_voxel is None:
        gone = np.concatenate([p[2] for p in parts])
    else:
        assert slots is not None  # votes need the grid, which gives every point a slot
        gone = ~keep_voxel[slots]
    class_parts = [p[4] for p in parts if p[4] is not None]
    cls = np.concatenate(class_parts)[gone] if parts[0][4] is not None else None
    return xyz[~gone], inten[~gone], xyz[gone], inten[gone], None if slots is None else slots[~gone], cls


def write_clouds(clouds: MapClouds, out: Path, *, dynamic_out: Path | None = None, preview: Path | None = None) -> None:
    """Write the map to ``out`` (with its attributes), the removed cloud coloured by class to ``dynamic_out``
    (SemanticKITTI palette; red where the class is unknown) and a bird's-eye PNG of both to ``preview``."""
    write_cloud(out, clouds.map_xyz, clouds.map_intensity, extra=clouds.attributes)
    if dynamic_out is not None:
        from ..viz.colors import class_rgb

        cls = clouds.removed_class
        rgb = class_rgb(cls if cls is not None else np.full(clouds.removed_xyz.shape[0], PRED_MOVING))
        write_cloud(dynamic_out, clouds.removed_xyz, clouds.removed_intensity, colors=rgb)
    if preview is not None:
        from .preview import render_birdseye, save_png

        save_png(preview, render_birdseye(clouds.map_xyz, clouds.removed_xyz))
