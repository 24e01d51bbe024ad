"""What a log holds before any cloud is decoded: the reader backend for its kind, topics and counts, stamps.

Backends (:class:`~sgmos_tools.io.logs.mcap.McapBackend`, :class:`~sgmos_tools.io.logs.rosbag.RosbagBackend`,
:class:`~sgmos_tools.io.logs.ros1_linear.Ros1LinearBackend`) share one small interface: ``messages(topics)`` yields
(topic, type, log time ns, raw bytes, handle) in file order, ``decode(data, handle)``, ``encoding(handle)``,
``topic_counts()`` (None without a summary), ``time_range_ns()`` and a ``warnings`` list.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

from ...errors import InputError
from ..ros.messages import POINTCLOUD2, normalize_type


def open_backend(path: Path, kind: str) -> Any:
    if kind == "mcap":
        from .mcap import McapBackend

        if path.is_dir():
            files = sorted(path.glob("*.mcap"))
            if len(files) != 1:
                raise InputError(path, f"holds {len(files)} .mcap files; give one of them")
            path = files[0]
        return McapBackend(path)
    from .rosbag import RosbagBackend

    try:
        return RosbagBackend(path)
    except InputError as e:
        if kind != "ros1-bag":
            raise
        from .ros1_linear import DamagedBagError, Ros1LinearBackend

        try:  # unindexed or cut short: read it front to back up to the damage
            return Ros1LinearBackend(path, [f"{path.name}: {e.problem}; reading it linearly"])
        except (DamagedBagError, OSError):
            raise e from None


def header_stamp_ns(data: bytes, encoding: str) -> int | None:
    """header.stamp of a serialised message whose first field is a std_msgs/Header, without decoding it.

    ROS 1: uint32 seq, uint32 secs, uint32 nsecs; CDR: 4-byte encapsulation, int32 sec, uint32 nanosec;
    foxglove.PointCloud (protobuf): its timestamp field.
    """
    if encoding == "protobuf":
        from ..ros.foxglove_cloud import timestamp_ns

        return timestamp_ns(data)
    if len(data) < 12:
        return None
    if encoding == "ros1":
        sec, nsec = struct.unpack_from("<II", data, 4)
    else:
        little = data[1] & 1
        sec, nsec = struct.unpack_from("<iI" if little else ">iI", data, 4)
    return sec * 1_000_000_000 + nsec


def is_cloud_type(typename: str) -> bool:
    """sensor_msgs/PointCloud2 (ROS 1 or 2 spelling) or foxglove.PointCloud."""
    from ..ros.foxglove_cloud import SCHEMA_NAME

    return normalize_type(typename) == POINTCLOUD2 or typename == SCHEMA_NAME


def topic_table(backend: Any) -> tuple[dict[str, tuple[str, int]], tuple[int, int] | None]:
    """topic -> (type, count) and the log's time range (ns): from the summary, else by reading the log once."""
    counts = backend.topic_counts()
    if counts is not None and all(n is not None for _, n in counts.values()):
        return counts, backend.time_range_ns()
    table: dict[str, list[Any]] = {}
    t0: int | None = None
    t1: int | None = None
    for topic, typ, log_ns, _data, _h in backend.messages(None):
        entry = table.setdefault(topic, [typ, 0])
        entry[1] += 1
        t0 = log_ns if t0 is None else min(t0, log_ns)
        t1 = log_ns if t1 is None else max(t1, log_ns)
    return {k: (v[0], v[1]) for k, v in table.items()}, (None if t0 is None or t1 is None else (t0, t1))


def choose_cloud_topic(path: Path, table: dict[str, tuple[str, int]], topic: str | None) -> str:
    clouds = {t: n for t, (typ, n) in table.items() if is_cloud_type(typ)}
    listing = ", ".join(f"{t} ({n} messages)" for t, n in sorted(clouds.items()))
    if topic is not None:
        if topic not in table:
            raise InputError(path, f"has no topic {topic!r}; PointCloud2 topics: {listing or 'none'}")
        if topic not in clouds:
            raise InputError(
                path, f"topic {topic} is {table[topic][0]}, not sensor_msgs/PointCloud2 (or foxglove.PointCloud)"
            )
        return topic
    if len(clouds) == 1:
        return next(iter(clouds))
    if not clouds:
        others = ", ".join(f"{t} ({typ})" for t, (typ, _) in sorted(table.items()))
        raise InputError(path, f"has no sensor_msgs/PointCloud2 topic (topics: {others or 'none'})")
    raise InputError(path, f"has several PointCloud2 topics, choose one with --topic: {listing}")
