"""Open the right :class:`ScanSource` for a path, guessing its kind from the path (like kiss-icp does)."""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from .source import ScanSource


def guess_kind(path: Path) -> str:
    """'kitti', 'mcap', 'ros2-bag' (folder with metadata.yaml or a .db3), 'ros1-bag', 'store', or 'dynamic-map'
    (a DynamicMap_Benchmark scene: a folder with pcd/*.pcd)."""
    if not path.exists():
        raise InputError(path, "input not found")
    suffix = path.suffix.lower()
    if path.is_file():
        if suffix == ".mcap":
            return "mcap"
        if suffix == ".db3":
            return "ros2-bag"
        if suffix == ".bag":
            return "ros1-bag"
        raise InputError(path, "unknown input file type (expected .mcap, .db3, .bag or a KITTI folder)")
    if (path / "manifest.json").is_file():
        return "store"
    if (path / "metadata.yaml").is_file():
        return "ros2-bag"
    if (path / "velodyne").is_dir() or (path / "sequences").is_dir():
        return "kitti"
    if any(path.glob("*.mcap")):
        return "mcap"
    from .dynamic_map_source import is_scene

    if is_scene(path):
        return "dynamic-map"
    raise InputError(path, "cannot tell the input's kind (no velodyne/, sequences/, metadata.yaml or .mcap inside)")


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
        from .dynamic_map_source import DynamicMapScene

        return [DynamicMapScene(path, frames=frames)]
    if sequences:
        raise InputError(path, "--sequence applies to KITTI dataset roots only")
    if kind == "kitti" and poses_topic:
        raise InputError(path, "--poses-topic applies to logs only")
    from .logs import open_log

    return [open_log(path, kind=kind, topic=topic, frames=frames, time_source=time_source, poses_topic=poses_topic)]
