"""MCAP logs: a scan writer (simulator output, test fixtures) and a streaming message reader.

The writer serialises with rosbags' type stores; the reader decodes with mcap-ros2-support (CDR) and
mcap-ros1-support (ROS 1), so every round trip crosses two independent implementations.
"""

from __future__ import annotations

import contextlib
import itertools
from collections.abc import Iterable, Iterator
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from .atomic import atomic_open
from .pointcloud2 import PackedCloud, pack_cloud, scan_columns
from .ros_msgs import POINTCLOUD2, POSE_STAMPED, cloud_message, pose_message, schema_text, serialize
from .source import Scan

_ENCODING = {"ros2": ("cdr", "ros2msg"), "ros1": ("ros1", "ros1msg")}


class McapLogWriter:
    """Writes rosbags messages to an MCAP file of one profile ('ros2' CDR or 'ros1'); atomic on close."""

    def __init__(self, path: str | Path, *, profile: str = "ros2", compression: str = "zstd") -> None:
        from mcap.writer import CompressionType, Writer

        if profile not in _ENCODING:
            raise ValueError(f"profile must be 'ros2' or 'ros1', not {profile!r}")
        self.path = Path(path)
        self.profile = profile
        self._stack = contextlib.ExitStack()
        self._file = self._stack.enter_context(atomic_open(self.path, "wb"))
        self._writer = Writer(self._file, compression=CompressionType[compression.upper()])
        self._writer.start(profile=profile, library="sgmos-tools")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}

    def channel(self, topic: str, typename: str) -> int:
        if topic not in self._channels:
            if typename not in self._schemas:
                name, text = schema_text(typename, self.profile)
                self._schemas[typename] = self._writer.register_schema(name, _ENCODING[self.profile][1], text.encode())
            self._channels[topic] = self._writer.register_channel(
                topic, _ENCODING[self.profile][0], self._schemas[typename]
            )
        return self._channels[topic]

    def write_raw(self, topic: str, typename: str, data: bytes, log_time_ns: int) -> None:
        """Write already serialised bytes (tests use this for malformed messages)."""
        cid = self.channel(topic, typename)
        seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + 1
        self._writer.add_message(cid, log_time=log_time_ns, data=data, publish_time=log_time_ns, sequence=seq)

    def write(self, topic: str, typename: str, msg: Any, log_time_ns: int) -> None:
        self.write_raw(topic, typename, serialize(msg, typename, self.profile), log_time_ns)

    def close(self) -> None:
        self._writer.finish()
        self._stack.close()

    def abort(self) -> None:
        """Drop the temporary file (nothing is left at ``path``)."""
        self._stack.__exit__(RuntimeError, RuntimeError("aborted"), None)

    def __enter__(self) -> McapLogWriter:
        return self

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None) -> None:
        if et is None:
            self.close()
        else:
            self._stack.__exit__(et, ev, tb)


class McapScanWriter:
    """Scans (and optional poses) as sensor_msgs/PointCloud2 + geometry_msgs/PoseStamped in an MCAP log.

    Context manager; the file appears at ``path`` only when closed without error (temporary name + rename).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        topic: str = "/points",
        frame_id: str = "lidar",
        pose_topic: str = "/pose",
        world_frame: str = "map",
        profile: str = "ros2",
        compression: str = "zstd",
    ) -> None:
        self.path = Path(path)
        self.topic, self.frame_id = topic, frame_id
        self.pose_topic, self.world_frame = pose_topic, world_frame
        self.profile = profile
        self._log = McapLogWriter(path, profile=profile, compression=compression)
        self._count = 0

    def write_cloud(self, packed: PackedCloud, stamp: float, *, log_time: float | None = None) -> None:
        """Write any PointCloud2 payload (the decoder's tests use odd layouts); log time defaults to ``stamp``."""
        msg = cloud_message(packed, stamp, self.frame_id, self.profile, seq=self._count)
        self._log.write(self.topic, POINTCLOUD2, msg, round((stamp if log_time is None else log_time) * 1e9))
        self._count += 1

    def write(self, scan: Scan, pose: np.ndarray | None = None) -> None:
        """PointCloud2 with float32 x, y, z, intensity, float32 t (seconds relative to header.stamp, when
        scan.point_times is not None) and uint32 label (when scan.labels is not None); header.stamp = scan.stamp;
        pose (4x4, LiDAR frame, world <- sensor) as geometry_msgs/msg/PoseStamped on pose_topic."""
        self.write_cloud(pack_cloud(scan_columns(scan.points, scan.point_times, scan.labels)), scan.stamp)
        if pose is not None:
            self.write_pose(pose, scan.stamp)

    def write_pose(self, pose: np.ndarray, stamp: float) -> None:
        msg = pose_message(pose, stamp, self.world_frame, self.profile)
        self._log.write(self.pose_topic, POSE_STAMPED, msg, round(stamp * 1e9))

    def write_message(self, topic: str, typename: str, msg: Any, log_time: float) -> None:
        """Any other rosbags message (e.g. /tf, odometry) on its own topic."""
        self._log.write(topic, typename, msg, round(log_time * 1e9))

    def close(self) -> None:
        self._log.close()

    def __enter__(self) -> McapScanWriter:
        return self

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None) -> None:
        self._log.__exit__(et, ev, tb)


def write_mcap_scans(
    path: str | Path, scans: Iterable[Scan], poses: Iterable[np.ndarray] | None = None, **kwargs: Any
) -> Path:
    """Write ``scans`` (and matching ``poses``) to an MCAP log in one call."""
    with McapScanWriter(path, **kwargs) as w:
        pose_iter: Iterator[np.ndarray | None] = iter(poses) if poses is not None else itertools.repeat(None)
        for scan in scans:
            w.write(scan, next(pose_iter))
    return Path(path)
