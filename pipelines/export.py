"""export: a labelled store as a log Foxglove and RViz open (MCAP, ROS 2 bag, ROS 1 bag) plus a Foxglove layout.

Topics (frames ``map`` = the world frame of the store's poses, ``lidar`` = the sensor):

- ``/points`` sensor_msgs/PointCloud2 per scan (frame ``lidar``, header.stamp = the store's scan time) with the
  fields of :mod:`sgmos_tools.export.labelled_cloud` (x, y, z, intensity, moving, moving_prob, label, pred_class);
- ``/points_moving`` the moving points of the same scan alone (same fields, same stamp);
- ``/tf`` tf2_msgs/TFMessage ``map -> lidar`` at every scan time (written before its scan);
- ``/path`` nav_msgs/Path of every pose, ``/map`` the static map (frame ``map``, x y z intensity): one message
  each at the first scan time, on latched topics (transient-local QoS in ROS 2, ``latching=1`` in ROS 1).

The file and the layout appear only when complete (the writers write under a temporary name and rename).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sgmos_tools.errors import ConfigError
from sgmos_tools.export.foxglove_layout import export_layout, layout_path
from sgmos_tools.export.labelled_cloud import labelled_columns, select_rows
from sgmos_tools.frame_ranges import select_frames
from sgmos_tools.io.atomic import atomic_write_text
from sgmos_tools.io.ros.messages import PATH, POINTCLOUD2, TF_MESSAGE, cloud_message, path_message, tf_message
from sgmos_tools.io.ros.pointcloud2 import pack_cloud
from sgmos_tools.mapping.cloud_io import read_cloud
from sgmos_tools.store import SequenceStore, open_store
from sgmos_tools.store.predictions import read_probability
from sgmos_tools.store.scan_labels import AUTO, GROUND_TRUTH, has_semantics, moving_mask, resolve_labels

from .progress import NullProgress, Progress

FORMATS = {"mcap": ".mcap", "ros1-bag": ".bag", "ros2-bag": ""}
TOPICS = {"points": "/points", "moving": "/points_moving", "tf": "/tf", "path": "/path", "map": "/map"}


@dataclass
class ExportResult:
    out: Path
    layout: Path
    format: str
    scans: int
    labels: str
    fields: list[str]
    map: Path | None
    map_points: int
    moving_points: int
    messages: dict[str, int]
    seconds: float
    warnings: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return {k: str(v) if isinstance(v, Path) else v for k, v in asdict(self).items()}


def check_out(out: Path, fmt: str) -> Path:
    """The output path, refused when it does not fit the format (a .mcap, a .bag, a ROS 2 bag folder)."""
    if fmt not in FORMATS:
        raise ConfigError(f"--format must be one of {', '.join(FORMATS)}, not {fmt!r}")
    want = FORMATS[fmt]
    if want and out.suffix.lower() != want:
        raise ConfigError(f"{out}: --format {fmt} writes a {want} file; name the output *{want}")
    if not want and out.suffix:
        raise ConfigError(f"{out}: --format ros2-bag writes a bag folder; give a name without an extension")
    return out


def find_map(store: SequenceStore) -> Path | None:
    """The map `run` or `build-map` wrote beside the store for it (``DIR/map.ply`` for ``DIR/store``), if any."""
    for cand in (store.root.parent / "map.ply", store.root.parent / f"{store.root.name}-map.ply"):
        meta = cand.with_name(cand.name + ".json")
        if cand.is_file() and meta.is_file():
            try:
                built_from = Path(json.loads(meta.read_text()).get("store", ""))
            except (json.JSONDecodeError, AttributeError):
                continue
            if built_from.resolve() == store.root.resolve():
                return cand
    return None


def _open_writer(out: Path, fmt: str, sensor_frame: str, world_frame: str) -> Any:
    topic = TOPICS["points"]
    if fmt == "mcap":
        from sgmos_tools.io.logs.mcap import McapScanWriter

        return McapScanWriter(out, profile="ros2", topic=topic, frame_id=sensor_frame, world_frame=world_frame)
    from sgmos_tools.io.logs.rosbag import BagScanWriter

    profile = "ros1" if fmt == "ros1-bag" else "ros2"
    return BagScanWriter(out, profile=profile, topic=topic, frame_id=sensor_frame, world_frame=world_frame)


def export_store(
    store: SequenceStore | str | Path,
    out: str | Path,
    *,
    fmt: str = "mcap",
    labels: str | Path = "auto",
    map_path: str | Path | None = None,
    no_map: bool = False,
    frames: str | None = None,
    sensor_frame: str = "lidar",
    world_frame: str = "map",
    progress: Progress | None = None,
) -> ExportResult:
    """Write ``store``'s scans with their labels, poses and static map to ``out`` and a Foxglove layout beside it."""
    t0 = time.perf_counter()
    progress = progress or NullProgress()
    store = store if isinstance(store, SequenceStore) else open_store(store)
    out = check_out(Path(out), fmt)
    sel = select_frames(frames, len(store))
    source = resolve_labels(store, labels, keywords=(AUTO,))
    assert source is not None  # None only when "none" is among the keywords
    source.check(sel)
    with_prob = source.kind != GROUND_TRUTH and all(
        source.path(i).with_name(f"{store.names[i]}.prob.npy").is_file() for i in sel
    )
    with_pred_class = source.kind != GROUND_TRUTH and len(sel) > 0 and has_semantics(source.raw(sel[0]))
    warnings: list[str] = []
    if map_path is None and not no_map:
        map_path = find_map(store)
        if map_path is None:
            warnings.append("no map of this store found beside it (give --map MAP.ply); /map not written")
    map_xyz = map_int = None
    if map_path is not None and not no_map:
        map_xyz, map_int = read_cloud(map_path)
    times = store.times
    poses = store.poses
    counts = dict.fromkeys(TOPICS.values(), 0)
    fields: list[str] = []
    n_moving = 0
    profile = "ros1" if fmt == "ros1-bag" else "ros2"
    with _open_writer(out, fmt, sensor_frame, world_frame) as w, progress.task("export", total=len(sel)) as bar:
        first = float(times[sel[0]]) if len(sel) else 0.0
        if len(sel):
            path = path_message(poses[list(sel)], times[list(sel)], world_frame, profile)
            w.write_message(TOPICS["path"], PATH, path, first, latched=True)
            counts[TOPICS["path"]] += 1
        if map_xyz is not None:
            inten = map_int if map_int is not None else np.zeros(map_xyz.shape[0])
            cols = {"x": map_xyz[:, 0], "y": map_xyz[:, 1], "z": map_xyz[:, 2], "intensity": inten}
            packed = pack_cloud({k: np.asarray(v, dtype=np.float32) for k, v in cols.items()})
            w.write_message(
                TOPICS["map"], POINTCLOUD2, cloud_message(packed, first, world_frame, profile), first, latched=True
            )
            counts[TOPICS["map"]] += 1
        for i in sel:
            stamp = float(times[i])
            raw = source.raw(i)
            moving = moving_mask(raw)
            prob = read_probability(source.path(i).with_name(f"{store.names[i]}.prob.npy")) if with_prob else None
            cols = labelled_columns(
                store.points(i),
                moving,
                moving_prob=prob,
                ground_truth=store.labels(i),
                predicted_raw=raw if with_pred_class else None,
            )
            fields = list(cols)
            w.write_message(
                TOPICS["tf"], TF_MESSAGE, tf_message(poses[i], stamp, world_frame, sensor_frame, profile), stamp
            )
            w.write_cloud(pack_cloud(cols), stamp)
            moving_cloud = cloud_message(pack_cloud(select_rows(cols, moving)), stamp, sensor_frame, profile)
            w.write_message(TOPICS["moving"], POINTCLOUD2, moving_cloud, stamp)
            counts[TOPICS["tf"]] += 1
            counts[TOPICS["points"]] += 1
            counts[TOPICS["moving"]] += 1
            n_moving += int(moving.sum())
            bar.advance()
    layout = export_layout(
        points=TOPICS["points"],
        moving=TOPICS["moving"],
        map_topic=TOPICS["map"] if map_xyz is not None else None,
        path=TOPICS["path"],
        sensor_frame=sensor_frame,
        world_frame=world_frame,
    )
    lay = layout_path(out)
    atomic_write_text(lay, json.dumps(layout, indent=1) + "\n")
    return ExportResult(
        out=out,
        layout=lay,
        format=fmt,
        scans=len(sel),
        labels=source.describe(),
        fields=fields,
        map=None if map_xyz is None else Path(map_path),  # type: ignore[arg-type]
        map_points=0 if map_xyz is None else int(map_xyz.shape[0]),
        moving_points=n_moving,
        messages={k: v for k, v in counts.items() if v},
        seconds=time.perf_counter() - t0,
        warnings=warnings,
    )
