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

from ..atomic import atomic_open
from ..ros.messages import POINTCLOUD2, POSE_STAMPED, cloud_message, pose_message, schema_text, serialize
from ..ros.point_layouts import LAYOUTS, driver_columns
from ..ros.pointcloud2 import PackedCloud, pack_cloud, scan_columns, seconds_to_ns
from ..source import Scan

_ENCODING = {"ros2": ("cdr", "ros2msg"), "ros1": ("ros1", "ros1msg")}
# A latched topic (its last message goes to late subscribers): rosbag2's QoS metadata for ROS 2, ROS 1's flag.
_LATCHED_QOS = (
    "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 1\n  deadline:\n    sec: 2147483647\n"
    "    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n"
    "  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n"
    "  avoid_ros_namespace_conventions: false\n"
)
_LATCHED = {"ros2": {"offered_qos_profiles": _LATCHED_QOS}, "ros1": {"latching": "1"}}


class McapLogWriter:
    """Writes rosbags messages to an MCAP file of one profile ('ros2' CDR or 'ros1'); atomic on close."""

    def __init__(
        self, path: str | Path, *, profile: str = "ros2", compression: str = "zstd", chunk_size: int = 1 << 20
    ) -> None:
        from mcap.writer import CompressionType, Writer

        if profile not in _ENCODING:
            raise ValueError(f"profile must be 'ros2' or 'ros1', not {profile!r}")
        self.path = Path(path)
        self.profile = profile
        self._stack = contextlib.ExitStack()
        self._file = self._stack.enter_context(atomic_open(self.path, "wb"))
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType[compression.upper()])
        self._writer.start(profile=profile, library="sgmos-tools")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}

    def channel(self, topic: str, typename: str, *, latched: bool = False) -> int:
        """The channel id of ``topic`` (registered on first use; ``latched`` marks it as ROS latching does)."""
        if topic not in self._channels:
            if typename not in self._schemas:
                name, text = schema_text(typename, self.profile)
                self._schemas[typename] = self._writer.register_schema(name, _ENCODING[self.profile][1], text.encode())
            meta = _LATCHED[self.profile] if latched else {}
            self._channels[topic] = self._writer.register_channel(
                topic, _ENCODING[self.profile][0], self._schemas[typename], metadata=meta
            )
        return self._channels[topic]

    def foreign_channel(self, topic: str, schema_name: str, schema_encoding: str, schema: bytes, encoding: str) -> int:
        """A channel of a non-ROS encoding (e.g. foxglove.PointCloud in protobuf); write with :meth:`write_raw`."""
        if topic not in self._channels:
            sid = self._writer.register_schema(schema_name, schema_encoding, schema)
            self._schemas[schema_name] = sid
            self._channels[topic] = self._writer.register_channel(topic, encoding, sid)
        return self._channels[topic]

    def write_raw(self, topic: str, typename: str, data: bytes, log_time_ns: int, *, latched: bool = False) -> None:
        """Write already serialised bytes (tests use this for malformed messages)."""
        cid = self.channel(topic, typename, latched=latched)
        seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + 1
        self._writer.add_message(cid, log_time=log_time_ns, data=data, publish_time=log_time_ns, sequence=seq)

    def write(self, topic: str, typename: str, msg: Any, log_time_ns: int, *, latched: bool = False) -> None:
        self.write_raw(topic, typename, serialize(msg, typename, self.profile), log_time_ns, latched=latched)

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
        chunk_size: int = 1 << 20,
        layout: str = "generic",
    ) -> None:
        if layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {', '.join(LAYOUTS)}, not {layout!r}")
        self.path = Path(path)
        self.topic, self.frame_id = topic, frame_id
        self.pose_topic, self.world_frame = pose_topic, world_frame
        self.profile = profile
        self.layout = layout
        self._log = McapLogWriter(path, profile=profile, compression=compression, chunk_size=chunk_size)
        self._count = 0

    def write_cloud(self, packed: PackedCloud, stamp: float, *, log_time: float | None = None) -> None:
        """Write any PointCloud2 payload (the decoder's tests use odd layouts); log time defaults to ``stamp``."""
        msg = cloud_message(packed, stamp, self.frame_id, self.profile, seq=self._count)
        self._log.write(self.topic, POINTCLOUD2, msg, seconds_to_ns(stamp if log_time is None else log_time))
        self._count += 1

    def write(self, scan: Scan, pose: np.ndarray | None = None) -> None:
        """PointCloud2 with float32 x, y, z, intensity, float32 t (seconds relative to header.stamp, when
        scan.point_times is not None) and uint32 label (when scan.labels is not None); header.stamp = scan.stamp;
        pose (4x4, LiDAR frame, world <- sensor) as geometry_msgs/msg/PoseStamped on pose_topic.

        A driver ``layout`` (point_layouts.py) writes that driver's fields instead (scan.ring is the driver's
        ring), with header.stamp at the scan's first firing and the times counted from it; the pose keeps
        scan.stamp."""
        if self.layout == "generic":
            self.write_cloud(pack_cloud(scan_columns(scan.points, scan.point_times, scan.labels)), scan.stamp)
        else:
            if scan.ring is None:
                raise ValueError(f"a {self.layout} cloud needs the scan's rings")
            t = None if scan.point_times is None else np.asarray(scan.point_times, dtype=np.float64)
            first = float(t.min()) if t is not None and t.size else 0.0
            header = scan.stamp + first
            rel = None if t is None else t - first
            cols = driver_columns(self.layout, scan.points, rel, scan.ring, header, scan.labels)
            self.write_cloud(pack_cloud(cols), header)
        if pose is not None:
            self.write_pose(pose, scan.stamp)

    def write_pose(self, pose: np.ndarray, stamp: float) -> None:
        msg = pose_message(pose, stamp, self.world_frame, self.profile)
        self._log.write(self.pose_topic, POSE_STAMPED, msg, seconds_to_ns(stamp))

    def write_message(self, topic: str, typename: str, msg: Any, log_time: float, *, latched: bool = False) -> None:
        """Any other rosbags message (e.g. /tf, odometry) on its own topic; ``latched`` for a map or a path."""
        self._log.write(topic, typename, msg, seconds_to_ns(log_time), latched=latched)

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


class McapBackend:
    """Streams the raw messages of an MCAP file in file order; decodes ROS 2 CDR and ROS 1 on demand.

    An MCAP without a usable summary (unindexed, or cut short) is read linearly up to the damage, and the damage
    is recorded in ``warnings`` instead of raised.
    """

    kind = "mcap"

    def __init__(self, path: Path) -> None:
        from mcap.reader import SeekingReader
        from mcap_ros1.decoder import DecoderFactory as Ros1Decoders
        from mcap_ros2.decoder import DecoderFactory as Ros2Decoders

        self.path = path
        self.warnings: list[str] = []
        self._factories = [Ros2Decoders(), Ros1Decoders()]
        self._decoders: dict[int, Any] = {}
        self.summary = None
        try:
            with path.open("rb") as f:
                self.summary = SeekingReader(f).get_summary()
        except Exception as e:  # a damaged footer raises whatever the parser hit; all mean "no summary"
            self._warn(f"no readable summary ({type(e).__name__}: {e}); reading the file linearly")
        if self.summary is not None and not self.summary.chunk_indexes and self.summary.statistics is None:
            self.summary = None

    def _warn(self, text: str) -> None:
        msg = f"{self.path.name}: {text}"
        if msg not in self.warnings:
            self.warnings.append(msg)

    def topic_counts(self) -> dict[str, tuple[str, int | None]] | None:
        """topic -> (message type, count) from the summary, or None when the file has none."""
        s = self.summary
        if s is None:
            return None
        counts = s.statistics.channel_message_counts if s.statistics is not None else {}
        out: dict[str, tuple[str, int | None]] = {}
        for cid, ch in s.channels.items():
            typ = s.schemas[ch.schema_id].name if ch.schema_id in s.schemas else "?"
            n = counts.get(cid) if s.statistics is not None else None
            prev = out.get(ch.topic)
            total = n if prev is None or prev[1] is None or n is None else prev[1] + n
            out[ch.topic] = (typ, total)
        return out

    def time_range_ns(self) -> tuple[int, int] | None:
        st = self.summary.statistics if self.summary is not None else None
        return (st.message_start_time, st.message_end_time) if st is not None and st.message_count else None

    def messages(self, topics: set[str] | None = None) -> Iterator[tuple[str, str, int, bytes, Any]]:
        """(topic, type, log time ns, raw bytes, decode handle) in file order, up to any damage."""
        with self.path.open("rb") as f:
            try:
                it = self._indexed(f, topics) if self.summary is not None and self.summary.chunk_indexes else None
                if it is None:
                    from mcap.reader import NonSeekingReader

                    it = NonSeekingReader(f).iter_messages(topics=topics, log_time_order=False)
                for schema, channel, message in it:
                    handle = (schema, channel)
                    yield channel.topic, schema.name if schema else "?", message.log_time, message.data, handle
            except Exception as e:  # truncated / corrupt data: keep what was read, report the damage
                self._warn(f"cut short or corrupt ({type(e).__name__}: {e}); read up to the damage")

    def _indexed(self, f: Any, topics: set[str] | None) -> Iterator[tuple[Any, Any, Any]]:
        """Messages chunk by chunk in file order, skipping chunks without the topics (one chunk in memory).

        mcap's own SeekingReader queues every chunk's messages before yielding any when log_time_order is
        False, which would hold the whole log in memory.
        """
        from mcap.data_stream import ReadDataStream
        from mcap.records import Chunk, Message
        from mcap.stream_reader import breakup_chunk

        s = self.summary
        assert s is not None  # messages() reads chunk by chunk only with a summary
        wanted = {cid for cid, ch in s.channels.items() if topics is None or ch.topic in topics}
        for ci in sorted(s.chunk_indexes, key=lambda c: c.chunk_start_offset):
            if ci.message_index_offsets and not wanted & set(ci.message_index_offsets):
                continue
            f.seek(ci.chunk_start_offset + 1 + 8)
            chunk = Chunk.read(ReadDataStream(f))
            for record in breakup_chunk(chunk):
                if isinstance(record, Message) and record.channel_id in wanted:
                    channel = s.channels[record.channel_id]
                    yield s.schemas.get(channel.schema_id), channel, record
            del chunk

    def decode(self, data: bytes, handle: Any) -> Any:
        schema, channel = handle
        dec = self._decoders.get(channel.id)
        if dec is None and self.encoding(handle) == "protobuf":
            from ..ros.foxglove_cloud import decode_pointcloud

            dec = self._decoders[channel.id] = decode_pointcloud
        if dec is None:
            for fac in self._factories:
                dec = fac.decoder_for(channel.message_encoding, schema)
                if dec is not None:
                    break
            if dec is None:
                raise ValueError(f"no decoder for {channel.message_encoding!r} messages on {channel.topic}")
            self._decoders[channel.id] = dec
        return dec(data)

    def encoding(self, handle: Any) -> str:
        """'ros1', 'cdr', or 'protobuf' (foxglove.PointCloud, the one protobuf schema read)."""
        from ..ros.foxglove_cloud import SCHEMA_NAME

        schema, channel = handle
        if channel.message_encoding == "protobuf" and schema is not None and schema.name == SCHEMA_NAME:
            return "protobuf"
        return "ros1" if channel.message_encoding == "ros1" else "cdr"
