"""Logs written in every supported format (MCAP ROS 2 / ROS 1, ROS 1 .bag, ROS 2 bag folder and .db3) read back."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from logs_fixtures import T0, moving_poses, spinning_cloud, synthetic_scans

from sgmos_tools.errors import InputError
from sgmos_tools.io.logs.mcap import McapScanWriter
from sgmos_tools.io.logs.rosbag import BagScanWriter
from sgmos_tools.io.logs.source import REORDER_WINDOW, log_info, open_log
from sgmos_tools.io.open import open_sources
from sgmos_tools.io.ros.pointcloud2 import pack_cloud

FORMATS = ["mcap-ros2", "mcap-ros1", "ros1-bag", "ros2-bag", "db3", "ros2-bag-mcap"]


def writer(tmp: Path, fmt: str, **kw: Any) -> tuple[Any, Path]:
    """(writer, path to open) for a format."""
    if fmt.startswith("mcap"):
        p = tmp / f"{fmt}.mcap"
        return McapScanWriter(p, profile=fmt.split("-")[1], **kw), p
    if fmt == "ros1-bag":
        p = tmp / "log.bag"
        return BagScanWriter(p, profile="ros1", **kw), p
    p = tmp / "bag2"
    storage = "mcap" if fmt == "ros2-bag-mcap" else "sqlite3"
    return BagScanWriter(p, profile="ros2", storage=storage, **kw), (p / "bag2.db3" if fmt == "db3" else p)


def kind_of(fmt: str) -> str:
    return {"ros1-bag": "ros1-bag", "ros2-bag": "ros2-bag", "db3": "ros2-bag", "ros2-bag-mcap": "ros2-bag"}.get(
        fmt, "mcap"
    )


@pytest.mark.parametrize("fmt", FORMATS)
def test_scans_round_trip_exactly(tmp_path: Path, fmt: str) -> None:
    scans = synthetic_scans(4)
    w, path = writer(tmp_path, fmt)
    with w:
        for s, p in zip(scans, moving_poses(4), strict=True):
            w.write(s, p)
    [src] = open_sources(path)
    assert src.kind == kind_of(fmt) and len(src) == 4 and src.has_labels
    got = list(src)
    assert [g.name for g in got] == [f"{i:06d}" for i in range(4)]
    for g, s in zip(got, scans, strict=True):
        np.testing.assert_array_equal(g.points, s.points)
        np.testing.assert_array_equal(g.labels, s.labels)
        np.testing.assert_array_equal(g.point_times, s.point_times)
        assert g.stamp == pytest.approx(s.stamp, abs=1e-6)  # float64 resolution of a UNIX time
    assert src.describe()["topic"] == "/points"
    assert src.dataset_poses() is None  # the /pose topic is used only when asked for


@pytest.mark.parametrize("fmt", FORMATS)
def test_driver_layouts_through_each_reader(tmp_path: Path, fmt: str) -> None:
    """Padded, big-endian, organised and NaN-bearing clouds decode the same through mcap-ros2/ros1 and rosbags."""
    pts, ring, sweep = spinning_cloud(8, 24)
    xyz = pts[:, :3].copy()
    xyz[::17] = np.nan
    keep = np.isfinite(xyz).all(axis=1)
    cols = {"intensity": pts[:, 3], "ring": ring.astype(np.uint16), "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2]}
    cols["t"] = (sweep * 1e9).astype(np.uint32)
    layouts = [
        pack_cloud(cols, point_step=32),
        pack_cloud(cols, big_endian=True),
        pack_cloud(cols, height=8, row_padding=5),
    ]
    w, path = writer(tmp_path, fmt)
    with w:
        for i, packed in enumerate(layouts):
            w.write_cloud(packed, T0 + i * 0.1)
    src = open_log(path, kind=kind_of(fmt))
    got = list(src)
    assert len(got) == 3 and not src.has_labels
    for g in got:
        assert g.points.shape == (int(keep.sum()), 4) and g.labels is None
        np.testing.assert_array_equal(g.points[:, :3], xyz[keep])
        np.testing.assert_array_equal(g.points[:, 3], pts[keep, 3])
        np.testing.assert_allclose(g.point_times, (sweep[keep] * 1e9).astype(np.uint32) * 1e-9)
    ev = src.sensor_evidence()
    assert ev is not None and ev.beams == 8 and ev.source == "ring"


def _two_topic_log(tmp_path: Path) -> Path:
    path = tmp_path / "multi.mcap"
    scans = synthetic_scans(3, labels=False)
    with McapScanWriter(path) as w:
        for s in scans:
            w.write(s)
        w.topic = "/velodyne_points"
        for s in scans[:2]:
            w.write(s)
        w.write_pose(np.eye(4), T0)
    return path


def test_topic_choice(tmp_path: Path) -> None:
    path = _two_topic_log(tmp_path)
    with pytest.raises(InputError, match=r"several PointCloud2 topics.*/points \(3 messages\).*/velodyne_points \(2"):
        open_log(path, kind="mcap")
    assert len(open_log(path, kind="mcap", topic="/velodyne_points")) == 2
    with pytest.raises(InputError, match="has no topic '/nope'"):
        open_log(path, kind="mcap", topic="/nope")
    with pytest.raises(InputError, match="not sensor_msgs/PointCloud2"):
        open_log(path, kind="mcap", topic="/pose")
    with pytest.raises(InputError, match="has no poses topic"):
        open_log(path, kind="mcap", topic="/points", poses_topic="/odom")


def test_log_without_clouds(tmp_path: Path) -> None:
    path = tmp_path / "poses.mcap"
    with McapScanWriter(path) as w:
        w.write_pose(np.eye(4), T0)
    with pytest.raises(InputError, match="no sensor_msgs/PointCloud2 topic"):
        open_log(path, kind="mcap")


def test_log_info_lists_topics_counts_and_time(tmp_path: Path) -> None:
    info = log_info(_two_topic_log(tmp_path))
    topics = {t["topic"]: (t["type"], t["messages"]) for t in info["topics"]}
    assert topics == {
        "/points": ("sensor_msgs/msg/PointCloud2", 3),
        "/velodyne_points": ("sensor_msgs/msg/PointCloud2", 2),
        "/pose": ("geometry_msgs/msg/PoseStamped", 1),
    }
    assert info["start_s"] == pytest.approx(T0) and info["end_s"] == pytest.approx(T0 + 0.2)
    assert info["indexed"] and "default_topic" not in info and info["pose_topics"] == ["/pose"]


def _truncate(path: Path, fraction: float) -> Path:
    out = path.with_name("cut.mcap")
    data = path.read_bytes()
    out.write_bytes(data[: int(len(data) * fraction)])
    return out


def test_truncated_mcap_is_read_up_to_the_damage(tmp_path: Path) -> None:
    scans = synthetic_scans(12, labels=False)
    path = tmp_path / "full.mcap"
    with McapScanWriter(path, compression="none", chunk_size=1) as w:  # one message per chunk
        for s in scans:
            w.write(s)
    cut = _truncate(path, 0.6)
    src = open_log(cut, kind="mcap")
    assert len(src) >= 6  # counted by reading up to the damage (there is no summary)
    got = list(src)
    assert 5 <= len(got) <= 8
    for g, s in zip(got, scans, strict=False):
        np.testing.assert_array_equal(g.points, s.points)
    assert any("no readable summary" in w for w in src.warnings)
    assert any("cut short or corrupt" in w for w in src.warnings)
    info = log_info(cut)
    assert not info["indexed"] and info["warnings"]
    assert {t["topic"] for t in info["topics"]} == {"/points"}


def test_mcap_cut_inside_the_first_chunk_yields_nothing_but_does_not_crash(tmp_path: Path) -> None:
    path = tmp_path / "full.mcap"
    with McapScanWriter(path) as w:
        for s in synthetic_scans(3):
            w.write(s)
    cut = _truncate(path, 0.5)
    with pytest.raises(InputError, match="holds no readable messages: cut short or corrupt"):
        open_log(cut, kind="mcap")  # the schema and channel records were in the lost chunk
    assert log_info(cut)["warnings"]


def _stamped_log(tmp_path: Path, stamps: list[float], log_times: list[float]) -> Path:
    path = tmp_path / "order.mcap"
    pts, _ring, _sweep = spinning_cloud(4, 8)
    with McapScanWriter(path) as w:
        for i, (st, lt) in enumerate(zip(stamps, log_times, strict=True)):
            p = pts.copy()
            p[:, 3] = i  # remember the message's position in the file
            w.write_cloud(pack_cloud({"x": p[:, 0], "y": p[:, 1], "z": p[:, 2], "intensity": p[:, 3]}), st, log_time=lt)
    return path


def test_out_of_order_sorted_and_duplicates_reported(tmp_path: Path) -> None:
    stamps = [T0 + x for x in (0.0, 0.2, 0.1, 0.3, 0.3, 0.5, 0.4)]
    path = _stamped_log(tmp_path, stamps, [T0 + 0.1 * i for i in range(7)])
    src = open_log(path, kind="mcap")
    got = list(src)
    assert [round(g.stamp - T0, 3) for g in got] == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    assert [int(g.points[0, 3]) for g in got] == [0, 2, 1, 3, 6, 5]  # the first of the duplicates is kept
    assert any("1 duplicate" in w for w in src.warnings)
    assert any("out-of-order messages put back" in w for w in src.warnings)
    # --time log: scans in log-time order with log-time stamps
    by_log = list(open_log(path, kind="mcap", time_source="log"))
    assert [int(g.points[0, 3]) for g in by_log] == list(range(7))
    assert by_log[2].stamp == pytest.approx(T0 + 0.2)


def test_messages_beyond_the_reorder_window_are_dropped_and_reported(tmp_path: Path) -> None:
    n = REORDER_WINDOW + 4
    stamps = [T0 + 0.1 * (i + 1) for i in range(n)] + [T0]  # the very first scan arrives last
    path = _stamped_log(tmp_path, stamps, [T0 + 0.1 * i for i in range(n + 1)])
    src = open_log(path, kind="mcap")
    got = list(src)
    assert len(got) == n and all(np.diff([g.stamp for g in got]) > 0)
    assert any("more than" in w and "dropped" in w for w in src.warnings)


def test_frames_select_a_slice_with_original_names(tmp_path: Path) -> None:
    w, path = writer(tmp_path, "mcap-ros2")
    with w:
        for s in synthetic_scans(5, labels=False):
            w.write(s)
    src = open_log(path, kind="mcap", frames=slice(1, 4))
    assert len(src) == 3
    assert [s.name for s in src] == ["000001", "000002", "000003"]
    assert src.scan_stamps() == pytest.approx(T0 + np.array([0.1, 0.2, 0.3]))


def test_bad_time_source(tmp_path: Path) -> None:
    from sgmos_tools.errors import ConfigError

    path = _two_topic_log(tmp_path)
    with pytest.raises(ConfigError, match="--time"):
        open_log(path, kind="mcap", topic="/points", time_source="publish")


def test_damaged_bag_is_an_input_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.bag"
    bad.write_bytes(b"#ROSBAG V2.0\n" + b"\x00" * 40)
    with pytest.raises(InputError, match="holds no readable messages: cut short or corrupt"):
        open_log(bad, kind="ros1-bag")
    bad.write_bytes(b"not a bag at all")
    with pytest.raises(InputError, match="cannot open bag"):
        open_log(bad, kind="ros1-bag")
    db = tmp_path / "bad.db3"
    db.write_bytes(b"SQLite format 3\x00" + b"\xff" * 100)
    with pytest.raises(InputError, match="cannot open bag"):
        open_log(db, kind="ros2-bag")


def test_reading_holds_a_window_not_the_log(tmp_path: Path) -> None:
    """Peak memory while streaming stays well below the log's size (regression: mcap's FIFO queue held it all)."""
    import tracemalloc

    pts, _ring, _sweep = spinning_cloud(16, 512)  # 8192 points, 128 KiB per message
    path = tmp_path / "long.mcap"
    n = 4 * REORDER_WINDOW + 40
    with McapScanWriter(path, compression="none", chunk_size=1) as w:
        for i in range(n):
            w.write_cloud(pack_cloud({"x": pts[:, 0], "y": pts[:, 1], "z": pts[:, 2], "intensity": pts[:, 3]}), T0 + i)
    log_bytes = path.stat().st_size
    src = open_log(path, kind="mcap")
    tracemalloc.start()
    count = sum(1 for _ in src)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert count == n
    assert peak < 0.4 * log_bytes, (peak, log_bytes)


def test_truncated_ros1_bag_is_read_linearly_up_to_the_damage(tmp_path: Path) -> None:
    scans = synthetic_scans(8)
    w, path = writer(tmp_path, "ros1-bag")
    with w:
        for s in scans:
            w.write(s, np.eye(4))
    path.write_bytes(path.read_bytes()[: int(path.stat().st_size * 0.6)])
    src = open_log(path, kind="ros1-bag")
    got = list(src)
    assert 2 <= len(got) < 8 and len(src) == len(got) and src.has_labels
    for g, s in zip(got, scans, strict=False):
        np.testing.assert_array_equal(g.points, s.points)
        np.testing.assert_array_equal(g.labels, s.labels)
        np.testing.assert_array_equal(g.point_times, s.point_times)
    assert any("reading it linearly" in w for w in src.warnings)
    assert any("cut short or corrupt" in w for w in src.warnings)
    assert not log_info(path)["indexed"]


@pytest.mark.parametrize("compression", ["bz2", "lz4"])
def test_unindexed_compressed_ros1_bag(tmp_path: Path, compression: str) -> None:
    """A bag whose index records were lost (they follow the chunks at the end) still reads whole."""
    scans = synthetic_scans(5)
    path = tmp_path / "c.bag"
    with BagScanWriter(path, profile="ros1", compression=compression) as w:
        for s in scans:
            w.write(s)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 64])
    src = open_log(path, kind="ros1-bag")
    got = list(src)
    assert len(got) == 5 and any("reading it linearly" in w for w in src.warnings)
    for g, s in zip(got, scans, strict=True):
        np.testing.assert_array_equal(g.points, s.points)
        np.testing.assert_array_equal(g.labels, s.labels)


def test_undecodable_messages_are_skipped_and_reported(tmp_path: Path) -> None:
    from sgmos_tools.io.ros.messages import POINTCLOUD2

    garbage = b"\x00\x01\x00\x00" + (1_700_000_001).to_bytes(4, "little") + b"\x00" * 4 + b"\xff" * 12
    path = tmp_path / "bad.mcap"
    scans = synthetic_scans(3)
    with McapScanWriter(path) as w:
        w.write(scans[0])
        w._log.write_raw("/points", POINTCLOUD2, garbage, 1_700_000_001_000_000_000)
        w.write(scans[1])
    src = open_log(path, kind="mcap")
    got = list(src)
    assert len(got) == 2
    np.testing.assert_array_equal(got[1].points, scans[1].points)
    assert any(
        "skipped 1 messages that cannot be decoded (first: /points message 2: cannot decode" in w for w in src.warnings
    )
    # a topic whose first message cannot be decoded is an error, not an empty store
    path2 = tmp_path / "bad2.mcap"
    with McapScanWriter(path2) as w:
        w._log.write_raw("/points", POINTCLOUD2, garbage, 1_700_000_001_000_000_000)
    with pytest.raises(InputError, match=r"/points message 0: cannot decode"):
        list(open_log(path2, kind="mcap"))


def _foxglove_cloud(pts: np.ndarray, inten: np.ndarray, t: np.ndarray, ns: int) -> bytes:
    """A foxglove.PointCloud serialised by the protobuf runtime (Foxglove's published schema), data laid by hand."""
    from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
    from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud

    layout = np.dtype(
        {"names": ["x", "y", "z", "intensity", "t"], "formats": ["<f4", "<f4", "<f4", "u1", "<f8"],
         "offsets": [0, 4, 8, 13, 24], "itemsize": 40}
    )  # fmt: skip
    arr = np.zeros(len(pts), layout)
    arr["x"], arr["y"], arr["z"], arr["intensity"], arr["t"] = pts[:, 0], pts[:, 1], pts[:, 2], inten, t
    E = PackedElementField
    msg = PointCloud(frame_id="lidar", point_stride=40, data=arr.tobytes())
    msg.timestamp.seconds, msg.timestamp.nanos = divmod(ns, 1_000_000_000)
    table = [("x", 0, E.FLOAT32), ("y", 4, E.FLOAT32), ("z", 8, E.FLOAT32), ("intensity", 13, E.UINT8)]
    for name, off, typ in [*table, ("t", 24, E.FLOAT64)]:
        msg.fields.add(name=name, offset=off, type=typ)
    return msg.SerializeToString()


def test_foxglove_pointcloud_in_mcap(tmp_path: Path) -> None:
    """foxglove.PointCloud (protobuf) messages encoded by the protobuf runtime read like PointCloud2 (own NumericType
    numbering, stride padding)."""
    from sgmos_tools.io.ros.foxglove_cloud import SCHEMA_NAME

    pts, _ring, sweep = spinning_cloud(8, 30)
    pts[5, 0] = np.nan
    keep = np.isfinite(pts).all(axis=1)
    inten = (pts[:, 3] * 255).astype(np.uint8)
    path = tmp_path / "fox.mcap"
    with McapScanWriter(path) as w:
        log = w._log
        log.foreign_channel("/cloud", SCHEMA_NAME, "protobuf", b"", "protobuf")
        for i in range(3):
            ns = 1_700_000_000_000_000_000 + (2 - i) * 100_000_000  # written newest first
            log.write_raw("/cloud", SCHEMA_NAME, _foxglove_cloud(pts, inten, sweep.astype(np.float64), ns), ns)
    info = log_info(path)
    assert info["default_topic"] == "/cloud" and info["topics"][0]["type"] == SCHEMA_NAME
    src = open_log(path, kind="mcap")
    got = list(src)
    assert [round(g.stamp - T0, 3) for g in got] == [0.0, 0.1, 0.2]
    for g in got:
        np.testing.assert_array_equal(g.points[:, :3], pts[keep, :3])
        np.testing.assert_array_equal(g.points[:, 3], inten[keep].astype(np.float32))
        np.testing.assert_array_equal(g.point_times, sweep[keep])


def test_foxglove_encoder_is_read_by_the_protobuf_runtime() -> None:
    """Our encode_pointcloud parses with the protobuf runtime into the fields, types, stamp and bytes given."""
    from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField as E
    from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud

    from sgmos_tools.io.ros.foxglove_cloud import decode_pointcloud, encode_pointcloud
    from sgmos_tools.io.ros.pointcloud2 import DATATYPES, PointField

    # every PointField datatype, with the NumericType name the Foxglove schema gives it
    names = {1: "INT8", 2: "UINT8", 3: "INT16", 4: "UINT16", 5: "INT32", 6: "UINT32", 7: "FLOAT32", 8: "FLOAT64"}
    fields, off = [], 0
    for code in sorted(names):
        fields.append(PointField(f"f{code}", off, code, 1))
        off += np.dtype(DATATYPES[code]).itemsize
    data = bytes(range(off)) * 2
    ns = 1_700_000_000_123_456_789
    msg = PointCloud.FromString(encode_pointcloud(fields, off, data, ns, "lidar"))
    assert [(f.name, f.offset, E.NumericType.Name(f.type)) for f in msg.fields] == [
        (f.name, f.offset, names[f.datatype]) for f in fields
    ]
    assert (msg.timestamp.seconds, msg.timestamp.nanos, msg.frame_id) == (1_700_000_000, 123_456_789, "lidar")
    assert (msg.point_stride, msg.data) == (off, data)
    # and the decoder maps the runtime's own encoding of those fields back onto the PointField codes
    back = decode_pointcloud(msg.SerializeToString())
    assert [(f.name, f.offset, f.datatype) for f in back.fields] == [(f.name, f.offset, f.datatype) for f in fields]
    assert back.width == 2 and back.data == data
