"""Robot logs (MCAP, ROS 2 bags, ROS 1 bags) as a :class:`ScanSource` of one PointCloud2 topic, and log summaries.

Streaming: messages are read in file order and decoded one at a time; a small window (``REORDER_WINDOW``
messages, kept as raw bytes) puts out-of-order messages back in time order. Messages later than the window can
repair, and duplicates (same time as the previous scan), are dropped and reported in ``warnings``. Scan times
come from header.stamp (default) or the log time (``time_source='log'``).
"""

from __future__ import annotations

import heapq
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import ConfigError, InputError
from ...sensors.guess import SensorEvidence, fit_warnings, sensor_evidence
from ...sensors.model import Sensor
from ..ros.messages import POSE_TYPES, normalize_type
from ..ros.pointcloud2 import decode_cloud, ns_to_seconds
from ..source import Scan
from .topics import choose_cloud_topic, header_stamp_ns, is_cloud_type, open_backend, topic_table

REORDER_WINDOW = 16
TIME_SOURCES = ("header", "log")
_EVIDENCE_SCANS = 5


class LogSource:
    """One PointCloud2 topic of a log, in time order; see the module docstring for ordering and warnings."""

    def __init__(
        self,
        path: str | Path,
        *,
        kind: str,
        topic: str | None = None,
        frames: slice | None = None,
        time_source: str = "header",
        poses_topic: str | None = None,
    ) -> None:
        if time_source not in TIME_SOURCES:
            raise ConfigError(f"--time must be 'header' or 'log', not {time_source!r}")
        self.path = Path(path)
        self._kind = kind
        self.backend = open_backend(self.path, kind)
        self.warnings: list[str] = self.backend.warnings
        self.table, self.time_range_ns = topic_table(self.backend)
        if not self.table:
            why = f": {self.warnings[-1].split(': ', 1)[-1]}" if self.warnings else ""
            raise InputError(self.path, f"holds no readable messages{why}")
        self.topic = choose_cloud_topic(self.path, self.table, topic)
        self.time_source = time_source
        self.frames = frames
        self.poses_topic = poses_topic
        if poses_topic is not None:
            if poses_topic not in self.table:
                raise InputError(self.path, f"has no poses topic {poses_topic!r}")
            if normalize_type(self.table[poses_topic][0]) not in POSE_TYPES:
                raise InputError(
                    self.path,
                    f"poses topic {poses_topic} is {self.table[poses_topic][0]}; "
                    "expected tf2_msgs/TFMessage, nav_msgs/Odometry or geometry_msgs/PoseStamped",
                )
        self._first: Any = None
        self._evidence: list[SensorEvidence] = []
        self._intensity_p99: list[float] = []
        self._poses: np.ndarray | None = None
        self._stamps: np.ndarray | None = None

    @property
    def kind(self) -> str:
        return self._kind

    def _warn(self, text: str) -> None:
        if text not in self.warnings:
            self.warnings.append(text)

    @property
    def message_count(self) -> int:
        return int(self.table[self.topic][1])

    def __len__(self) -> int:
        n = self.message_count
        return len(range(n)[self.frames]) if self.frames is not None else n

    def decode(self, data: bytes, handle: Any, topic: str, index: int) -> Any:
        """One message decoded by the log's library; a message it cannot decode is an InputError naming it."""
        try:
            return self.backend.decode(data, handle)
        except Exception as e:  # each library raises its own decode errors (struct, its McapError, SerdeError)
            raise InputError(self.path, f"{topic} message {index}: cannot decode ({type(e).__name__}: {e})") from None

    def _first_message(self) -> Any:
        if self._first is None:
            for _topic, _typ, _t, data, handle in self.backend.messages({self.topic}):
                self._first = self.decode(data, handle, self.topic, 0)
                break
        return self._first

    @property
    def has_labels(self) -> bool:
        first = self._first_message()
        return first is not None and any(str(f.name) == "label" for f in first.fields)

    @property
    def points_ref(self) -> str | None:
        return None

    def _ordered(self) -> Iterator[tuple[int, int, bytes, Any]]:
        """(index, time ns, raw bytes, handle) of the cloud topic in time order (module docstring)."""
        use_log = self.time_source == "log"
        heap: list[tuple[int, int, bytes, Any]] = []
        last: int | None = None
        newest: int | None = None
        dup = late = fixed = 0
        index = 0

        def emit(item: tuple[int, int, bytes, Any]) -> Iterator[tuple[int, int, bytes, Any]]:
            nonlocal last, dup, late, index
            key = item[0]
            if last is not None and key == last:
                dup += 1
                return
            if last is not None and key < last:
                late += 1
                return
            last = key
            yield index, key, item[2], item[3]
            index += 1

        for seq, (_topic, _typ, log_ns, data, handle) in enumerate(self.backend.messages({self.topic})):
            key = log_ns if use_log else header_stamp_ns(data, self.backend.encoding(handle))
            if key is None:
                raise InputError(self.path, f"message {seq} on {self.topic} is too short to hold a header")
            if newest is not None and key < newest:
                fixed += 1
            newest = key if newest is None else max(newest, key)
            heapq.heappush(heap, (key, seq, data, handle))
            if len(heap) > REORDER_WINDOW:
                yield from emit(heapq.heappop(heap))
        while heap:
            yield from emit(heapq.heappop(heap))
        where = f"{self.path.name} {self.topic}"
        if fixed - late > 0:
            self._warn(f"{where}: {fixed - late} out-of-order messages put back in time order")
        if late:
            self._warn(f"{where}: {late} messages more than {REORDER_WINDOW} places out of order dropped")
        if dup:
            self._warn(f"{where}: {dup} duplicate messages (same {self.time_source} time as the previous) dropped")

    def _selected(self) -> Iterator[tuple[int, int, bytes, Any]]:
        start, stop, step = (0, None, 1) if self.frames is None else self.frames.indices(self.message_count)
        for item in self._ordered():
            i = item[0]
            if stop is not None and i >= stop:
                break
            if i >= start and (i - start) % step == 0:
                yield item

    def scan_stamps(self) -> np.ndarray:
        """The selected scans' times in seconds (one pass over the topic without decoding the clouds)."""
        if self._stamps is None:
            self._stamps = np.array([ns_to_seconds(k) for _i, k, _d, _h in self._selected()], dtype=np.float64)
        return self._stamps

    def __iter__(self) -> Iterator[Scan]:
        """Decoded scans in time order; a message that cannot be decoded (after the first) is skipped and
        counted in ``warnings``, so one corrupt message does not stop a long log."""
        labels_expected = self.has_labels  # also decodes the first message: a topic that never decodes fails here
        bad: list[str] = []
        for i, key, data, handle in self._selected():
            stamp = ns_to_seconds(key)
            try:
                msg = self.decode(data, handle, self.topic, i)
                cloud = decode_cloud(msg, scan_stamp_ns=key)
            except InputError as e:
                where = f"{self.topic} message {i}: "
                bad.append(e.problem if e.problem.startswith(where) else where + e.problem)
                self._warn_bad(bad)
                continue
            for w in cloud.warnings:
                self._warn(f"{self.path.name} {self.topic}: {w}")
            if labels_expected and cloud.labels is None:
                raise InputError(self.path, f"{self.topic} message {i} has no label field (the first one has)")
            # a cloud without a valid point is still a scan: preprocess stores it empty and reports it
            if len(self._evidence) < _EVIDENCE_SCANS and cloud.points.shape[0] > 0:
                rows = int(msg.height) if int(msg.height) > 1 else None
                self._evidence.append(sensor_evidence(cloud.points, ring=cloud.ring, rows=rows))
                self._intensity_p99.append(float(np.percentile(cloud.points[:, 3], 99)))
            yield Scan(
                name=f"{i:06d}",
                points=cloud.points,
                stamp=stamp,
                labels=cloud.labels if labels_expected else None,
                point_times=cloud.point_times,
                ring=cloud.ring,
                ring_order=cloud.ring_order,
            )

    def _warn_bad(self, bad: list[str]) -> None:
        where = f"{self.path.name} {self.topic}"
        self.warnings[:] = [w for w in self.warnings if not w.startswith(f"{where}: skipped ")]
        self.warnings.append(f"{where}: skipped {len(bad)} messages that cannot be decoded (first: {bad[0]})")

    def sensor_evidence(self) -> SensorEvidence | None:
        """What the first scans read say about the sensor (median over up to five scans)."""
        if not self._evidence:
            return None
        ev = self._evidence
        beams = int(np.median([e.beams for e in ev]))
        return SensorEvidence(
            float(np.median([e.beams_raw for e in ev])),
            beams,
            float(np.median([e.fov_up for e in ev])),
            float(np.median([e.fov_down for e in ev])),
            ev[0].source,
        )

    def check_sensor(self, sensor: Sensor) -> list[str]:
        """Warnings when the scans read so far do not fit ``sensor`` (called by preprocess after the scans)."""
        ev = self.sensor_evidence()
        out = fit_warnings(ev, sensor) if ev is not None else []
        from ...sensors.model import KITTI_MEANS

        top = float(np.median(self._intensity_p99)) if self._intensity_p99 else 0.0
        if top > 1.5 and tuple(sensor.means) == KITTI_MEANS:
            out.append(
                f"intensity reaches {top:.4g} (99th percentile) while sensor {sensor.name!r} normalises with "
                "KITTI's statistics (intensity 0..1); the store is kept raw: give the sensor its own means/stds "
                "(the store's manifest holds this sequence's) before using KITTI-trained weights"
            )
        return out

    def dataset_poses(self) -> np.ndarray | None:
        """With ``poses_topic``: its poses interpolated to the scan times (first scan = identity), else None."""
        if self.poses_topic is None:
            return None
        if self._poses is None:
            from .poses import poses_at

            frame = str(self._first_message().header.frame_id)
            self._poses = poses_at(self, self.poses_topic, self.scan_stamps(), cloud_frame=frame)
        return self._poses

    def describe(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "path": str(self.path.resolve()),
            "topic": self.topic,
            "messages": self.message_count,
            "time_source": self.time_source,
            "poses_topic": self.poses_topic,
            "frames": None if self.frames is None else [self.frames.start, self.frames.stop, self.frames.step],
        }


def open_log(
    path: str | Path,
    *,
    kind: str,
    topic: str | None = None,
    frames: slice | None = None,
    time_source: str = "header",
    poses_topic: str | None = None,
) -> LogSource:
    """The scan source of one PointCloud2 topic of a log (called by :func:`sgmos_tools.io.open.open_sources`)."""
    return LogSource(path, kind=kind, topic=topic, frames=frames, time_source=time_source, poses_topic=poses_topic)


def log_info(path: str | Path) -> dict[str, Any]:
    """Topics (type, message count), time range and duration of a log, and which topic preprocess would take."""
    from ..kinds import guess_kind

    path = Path(path)
    kind = guess_kind(path)
    backend = open_backend(path, kind)
    table, trange = topic_table(backend)
    clouds = [t for t, (typ, _) in table.items() if is_cloud_type(typ)]
    info: dict[str, Any] = {
        "kind": kind,
        "path": str(path),
        "topics": [{"topic": t, "type": typ, "messages": n} for t, (typ, n) in sorted(table.items())],
        "messages": sum(n for _, n in table.values()),
        "start_s": None if trange is None else ns_to_seconds(trange[0]),
        "end_s": None if trange is None else ns_to_seconds(trange[1]),
        "duration_s": None if trange is None else round((trange[1] - trange[0]) * 1e-9, 6),
        "pointcloud_topics": clouds,
        "pose_topics": [t for t, (typ, _) in table.items() if normalize_type(typ) in POSE_TYPES],
        "indexed": getattr(backend, "summary", True) is not None,
    }
    if len(clouds) == 1:
        info["default_topic"] = clouds[0]
        info["sensor_guess"] = _sensor_guess(path, kind, clouds[0])
    if backend.warnings:
        info["warnings"] = list(backend.warnings)
    return info


def _sensor_guess(path: Path, kind: str, topic: str) -> dict[str, Any] | None:
    """Beams, elevation range and suggested preset from the topic's first scans (for `info`)."""
    import itertools

    try:
        src = LogSource(path, kind=kind, topic=topic)
        for _ in itertools.islice(src, _EVIDENCE_SCANS):
            pass
    except InputError:
        return None
    ev = src.sensor_evidence()
    if ev is None:
        return None
    from ...sensors.guess import suggest_preset

    return {
        "beams": ev.beams,
        "from": ev.source,
        "elevation_deg": [round(ev.fov_down, 2), round(ev.fov_up, 2)],
        "preset": suggest_preset(ev.beams, ev.fov_up, ev.fov_down),
    }
