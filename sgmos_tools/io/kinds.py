"""The kind of an input path, guessed from the path alone (like kiss-icp does): a KITTI folder, a log, a store."""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError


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
    from .dynamic_map import is_scene

    if is_scene(path):
        return "dynamic-map"
    raise InputError(path, "cannot tell the input's kind (no velodyne/, sequences/, metadata.yaml or .mcap inside)")
