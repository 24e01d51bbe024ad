"""ROS 1 .bag files and ROS 2 bags (folder with metadata.yaml, or a bare .db3) through rosbags 0.11.

A reader backend for :mod:`sgmos_tools.io.logs.source` and a writer (tests and fixtures) for both bag formats.
"""

from __future__ import annotations

import contextlib
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from ...errors import InputError
from ..ros.messages import POINTCLOUD2, POSE_STAMPED, cloud_message, pose_message, serialize, typestore
from ..ros.pointcloud2 import PackedCloud, pack_cloud, scan_columns, seconds_to_ns
from ..source import Scan


def bag_paths(path: Path) -> Path:
    """The path rosbags should open: a .db3 inside a bag folder opens the folder (split bags)."""
    if path.suffix == ".db3" and (path.parent / "metadata.yaml").is_file():
        return path.parent
    return path


def _latched_qos() -> Any:
    """The QoS rosbag2 records for a latched (transient-local) publisher."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    never = QosTime(2147483647, 4294967295)
    return Qos(
        QosHistory.UNKNOWN,
        0,
        QosReliability.RELIABLE,
        QosDurability.TRANSIENT_LOCAL,
        never,
        never,
        QosLiveliness.AUTOMATIC,
        never,
        avoid_ros_namespace_conventions=False,
    )


class RosbagBackend:
    """Streams raw messages of a ROS 1 or ROS 2 bag in rosbags' (log time) order; decodes on demand."""

    def __init__(self, path: Path) -> None:
        from rosbags.highlevel import AnyReader

        self.path = path
        self.warnings: list[str] = []
        self.is_ros1 = path.suffix == ".bag"
        self.kind = "ros1-bag" if self.is_ros1 else "ros2-bag"
        self._open_path = bag_paths(path)
        self._default = typestore("ros1" if self.is_ros1 else "ros2")
        try:
            self._reader = AnyReader([self._open_path], default_typestore=self._default)
            self._reader.open()
        except Exception as e:  # rosbags raises its own errors, sqlite3's and OSError: all mean unreadable
            raise InputError(path, f"cannot open bag: {type(e).__name__}: {e}".splitlines()[0]) from None

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._reader.close()

    def _warn(self, text: str) -> None:
        msg = f"{self.path.name}: {text}"
        if msg not in self.warnings:
            self.warnings.append(msg)

    def topic_counts(self) -> dict[str, tuple[str, int | None]]:
        return {t: (info.msgtype or "?", info.msgcount) for t, info in self._reader.topics.items()}

    def time_range_ns(self) -> tuple[int, int] | None:
        r = self._reader
        return (r.start_time, r.end_time) if r.message_count else None

    def messages(self, topics: set[str] | None = None) -> Iterator[tuple[str, str, int, bytes, Any]]:
        conns = [c for c in self._reader.connections if topics is None or c.topic in topics]
        if not conns:
            return
        try:
            for conn, t_ns, raw in self._reader.messages(connections=conns):
                yield conn.topic, conn.msgtype, int(t_ns), raw, conn
        except Exception as e:  # damaged bag: keep what was read, report the damage
            self._warn(f"cut short or corrupt ({type(e).__name__}: {e}); read up to the damage")

    def decode(self, data: bytes, handle: Any) -> Any:
        return self._reader.deserialize(data, handle.msgtype)

    def encoding(self, handle: Any) -> str:
        return "ros1" if self.is_ros1 else "cdr"


class BagScanWriter:
    """Scans and poses into a ROS 1 .bag (``profile='ros1'``) or a ROS 2 sqlite bag folder ('ros2').

    Like :class:`~sgmos_tools.io.logs.mcap.McapScanWriter`; the bag appears at ``path`` only on a clean close.
    ``compression`` ('none', 'bz2', 'lz4') applies to ROS 1 chunks, ``storage`` ('sqlite3', 'mcap') to ROS 2 bags.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        profile: str = "ros2",
        topic: str = "/points",
        frame_id: str = "lidar",
        pose_topic: str = "/pose",
        world_frame: str = "map",
        compression: str = "none",
        storage: str = "sqlite3",
    ) -> None:
        self.path = Path(path)
        self.profile = profile
        self.topic, self.frame_id, self.pose_topic, self.world_frame = topic, frame_id, pose_topic, world_frame
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmpdir = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.", dir=self.path.parent))
        self._tmp = self._tmpdir / self.path.name
        self._ts = typestore(profile)
        if profile == "ros1":
            from rosbags.rosbag1 import Writer as Writer1

            self._writer: Any = Writer1(self._tmp)
            if compression != "none":  # ROS 1 chunk compression: bz2 or lz4
                self._writer.set_compression(Writer1.CompressionFormat[compression.upper()])
        else:
            from rosbags.rosbag2 import StoragePlugin
            from rosbags.rosbag2 import Writer as Writer2

            self._writer = Writer2(self._tmp, version=9, storage_plugin=StoragePlugin[storage.upper()])
        self._writer.open()
        self._conns: dict[str, Any] = {}
        self._count = 0

    def _conn(self, topic: str, typename: str, latched: bool) -> Any:
        if topic not in self._conns:
            kw: dict[str, Any] = {}
            if latched and self.profile == "ros1":
                kw["latching"] = 1
            elif latched:
                kw["offered_qos_profiles"] = [_latched_qos()]
            self._conns[topic] = self._writer.add_connection(topic, typename, typestore=self._ts, **kw)
        return self._conns[topic]

    def write_message(self, topic: str, typename: str, msg: Any, log_time: float, *, latched: bool = False) -> None:
        """Any rosbags message on its own topic (/tf, a path); ``latched`` marks the topic as ROS latching does."""
        data = serialize(msg, typename, self.profile)
        self._writer.write(self._conn(topic, typename, latched), seconds_to_ns(log_time), data)

    def write_cloud(self, packed: PackedCloud, stamp: float, *, log_time: float | None = None) -> None:
        msg = cloud_message(packed, stamp, self.frame_id, self.profile, seq=self._count)
        self.write_message(self.topic, POINTCLOUD2, msg, stamp if log_time is None else log_time)
        self._count += 1

    def write(self, scan: Scan, pose: np.ndarray | None = None) -> None:
        self.write_cloud(pack_cloud(scan_columns(scan.points, scan.point_times, scan.labels)), scan.stamp)
        if pose is not None:
            self.write_pose(pose, scan.stamp)

    def write_pose(self, pose: np.ndarray, stamp: float) -> None:
        msg = pose_message(pose, stamp, self.world_frame, self.profile)
        self.write_message(self.pose_topic, POSE_STAMPED, msg, stamp)

    def close(self) -> None:
        self._writer.close()
        if self.path.exists():
            shutil.rmtree(self.path) if self.path.is_dir() else self.path.unlink()
        self._tmp.replace(self.path)
        shutil.rmtree(self._tmpdir, ignore_errors=True)

    def __enter__(self) -> BagScanWriter:
        return self

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None) -> None:
        if et is None:
            self.close()
        else:
            with contextlib.suppress(Exception):
                self._writer.close()
            shutil.rmtree(self._tmpdir, ignore_errors=True)
