"""Open the right :class:`ScanSource` for a path, whatever its kind (io/kinds.py)."""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from .kinds import guess_kind
from .source import ScanSource


def open_sources(
    path: str | Path,
    *,
    sequences: list[str] | None = None,
    topic: str | None = None,
    frames: slice | None = None,
    time_source: str = "header",
    poses_topic: str | None = None,
) -> list[ScanSource]:
    """The sources an input path holds: one per KITTI sequence, one per log."""
    path = Path(path)
    kind = guess_kind(path)
    if kind == "kitti":
        from .kitti_source import KittiSequence, resolve_kitti

        return [KittiSequence(p, frames=frames) for p in resolve_kitti(path, sequences)]
    if kind == "store":
        raise InputError(path, "is already a sequence store; give the raw data to preprocess")
    if kind == "dynamic-map":  # a DynamicMap_Benchmark scene: pcd/*.pcd with VIEWPOINT poses
        from .dynamic_map import DynamicMapScene

        return [DynamicMapScene(path, frames=frames)]
    if sequences:
        raise InputError(path, "--sequence applies to KITTI dataset roots only")
    if kind == "kitti" and poses_topic:
        raise InputError(path, "--poses-topic applies to logs only")
    from .logs.source import open_log

    return [open_log(path, kind=kind, topic=topic, frames=frames, time_source=time_source, poses_topic=poses_topic)]
