"""info: a summary of a store (manifest and statistics) or of a log (topics, types, counts, time range)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from sgmos_tools.io.kinds import guess_kind


def describe(path: str | Path) -> dict[str, Any]:
    """A JSON-ready description of ``path``: a store's manifest and statistics, or a log's topics."""
    path = Path(path)
    kind = guess_kind(path)
    if kind == "store":
        return describe_store(path)
    if kind == "kitti":
        from sgmos_tools.io.kitti_source import KittiSequence, available_sequences

        return {"kind": "kitti", "sequences": [KittiSequence(p).describe() for p in available_sequences(path)]}
    if kind == "dynamic-map":
        from sgmos_tools.io.dynamic_map import DynamicMapScene

        return DynamicMapScene(path).describe()
    from sgmos_tools.io.logs.source import log_info

    return log_info(path)


def describe_store(path: Path) -> dict[str, Any]:
    from sgmos_tools.store import open_store

    store = open_store(path)
    m = store.manifest
    npts = np.asarray([s["points"] for s in m["scans"]])
    poses = store.poses
    steps = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1) if len(store) > 1 else np.zeros(0)
    times = store.times
    size = sum(f.stat().st_size for f in path.rglob("*") if f.is_file())
    pred = store.predictions_dir
    return {
        "kind": "store",
        "path": str(path),
        "format_version": m["version"],
        "tool_version": m.get("tool_version"),
        "created": m.get("created"),
        "sensor": m["sensor"],
        "source": m["params"].get("source"),
        "poses_source": m.get("poses_source"),
        "scans": len(store),
        "points_total": int(npts.sum()),
        "points_per_scan": {"min": int(npts.min()), "mean": float(npts.mean()), "max": int(npts.max())},
        "duration_s": float(times[-1] - times[0]) if len(times) > 1 else 0.0,
        "path_length_m": float(steps.sum()),
        "has_labels": store.has_labels,
        "has_point_times": store.has_point_times,
        "predictions": len(list(pred.glob("*.label"))) if pred.is_dir() else 0,
        "stats": m.get("stats"),
        "drift": m.get("drift"),
        "size_bytes": int(size),
        "bytes_per_scan": int(size / max(len(store), 1)),
    }
