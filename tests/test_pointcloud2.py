"""PointCloud2 decoding from the message's own field table: layouts real drivers send, built by hand."""

from __future__ import annotations

import struct
from dataclasses import asdict

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sgmos_tools.errors import InputError
from sgmos_tools.io.ros.pointcloud2 import (
    DATATYPES,
    FLOAT32,
    FLOAT64,
    UINT8,
    UINT16,
    UINT32,
    PackedCloud,
    decode_cloud,
    pack_cloud,
    scan_columns,
)

STAMP = 1_700_000_000.25


def as_msg(packed: PackedCloud, stamp: float = STAMP) -> dict:
    """A plain-dict PointCloud2 (the decoder reads dicts and any library's message objects alike)."""
    d = asdict(packed)
    sec = int(stamp)
    d["header"] = {"stamp": {"sec": sec, "nanosec": round((stamp - sec) * 1e9)}, "frame_id": "lidar"}
    return d


def cloud(n: int = 50, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "x": rng.uniform(-20, 20, n).astype(np.float32),
        "y": rng.uniform(-20, 20, n).astype(np.float32),
        "z": rng.uniform(-2, 2, n).astype(np.float32),
        "intensity": rng.uniform(0, 1, n).astype(np.float32),
    }


def xyzi(c: dict[str, np.ndarray]) -> np.ndarray:
    return np.stack([c["x"], c["y"], c["z"], c["intensity"]], axis=1).astype(np.float32)


def test_writer_layout_round_trips_exactly() -> None:
    c = cloud()
    t = np.linspace(0, 0.1, 50)
    labels = np.arange(50, dtype=np.uint32) * 65536 + 252
    d = decode_cloud(as_msg(pack_cloud(scan_columns(xyzi(c), t, labels))))
    np.testing.assert_array_equal(d.points, xyzi(c))
    np.testing.assert_array_equal(d.point_times, t.astype(np.float32).astype(np.float64))
    np.testing.assert_array_equal(d.labels, labels)
    assert d.dropped == 0 and d.warnings == [] and d.ring is None


def test_any_field_order_offsets_and_point_step_padding() -> None:
    c = cloud()
    cols = {"intensity": c["intensity"], "z": c["z"], "y": c["y"], "x": c["x"]}
    packed = pack_cloud(cols, offsets={"intensity": 0, "z": 12, "y": 20, "x": 36}, point_step=48)
    assert packed.point_step == 48 and len(packed.data) == 48 * 50
    np.testing.assert_array_equal(decode_cloud(as_msg(packed)).points, xyzi(c))


@pytest.mark.parametrize("datatype", sorted(DATATYPES))
def test_every_datatype(datatype: int) -> None:
    rng = np.random.default_rng(datatype)
    dt = np.dtype(DATATYPES[datatype])
    lo, hi = (0, 100) if dt.kind == "u" else (-100, 100)
    cols = {k: rng.integers(lo, hi, 30).astype(dt) for k in ("x", "y", "z", "intensity")}
    cols["x"][cols["x"] == 0] = 1  # no point at the origin (those are dropped as no-returns)
    d = decode_cloud(as_msg(pack_cloud(cols)))
    np.testing.assert_array_equal(d.points, np.stack([cols[k] for k in ("x", "y", "z", "intensity")], 1))


def test_count_greater_than_one() -> None:
    c = cloud()
    normals = np.random.default_rng(1).normal(size=(50, 3)).astype(np.float32)
    two = np.stack([c["intensity"], np.ones(50, np.float32)], axis=1)  # count 2: the first value is intensity
    cols = {"x": c["x"], "normal": normals, "y": c["y"], "z": c["z"], "intensity": two}
    packed = pack_cloud(cols)
    assert [f.count for f in packed.fields] == [1, 3, 1, 1, 2]
    np.testing.assert_array_equal(decode_cloud(as_msg(packed)).points, xyzi(c))


def test_organised_cloud_with_row_step_padding() -> None:
    c = cloud(n=4 * 12)
    packed = pack_cloud(c, height=4, row_padding=7, point_step=20)
    assert (packed.height, packed.width, packed.row_step) == (4, 12, 12 * 20 + 7)
    np.testing.assert_array_equal(decode_cloud(as_msg(packed)).points, xyzi(c))


def test_big_endian() -> None:
    c = cloud()
    c["ring"] = np.arange(50, dtype=np.uint16) % 16
    le, be = pack_cloud(c), pack_cloud(c, big_endian=True)
    assert le.data != be.data and be.is_bigendian
    d = decode_cloud(as_msg(be))
    np.testing.assert_array_equal(d.points, xyzi(c))
    np.testing.assert_array_equal(d.ring, c["ring"])


def test_nan_points_dropped_with_their_times_and_labels() -> None:
    c = cloud()
    bad = np.zeros(50, bool)
    bad[[3, 10, 11, 40]] = True
    c["x"][bad[:]] = np.nan
    c["y"][7] = np.inf
    bad[7] = True
    c["x"][20] = c["y"][20] = c["z"][20] = 0.0  # no return
    bad[20] = True
    t = np.arange(50, dtype=np.float32) * 1e-3
    lab = np.arange(50, dtype=np.uint32)
    packed = pack_cloud({**c, "t": t, "label": lab})
    assert not packed.is_dense
    d = decode_cloud(as_msg(packed))
    assert d.dropped == 6
    np.testing.assert_array_equal(d.points, xyzi(c)[~bad])
    np.testing.assert_array_equal(d.point_times, t[~bad].astype(np.float64))
    np.testing.assert_array_equal(d.labels, lab[~bad])


# (field name, raw values, expected seconds relative to the header stamp)
_REL = np.array([0.0, 0.025, 0.05, 0.0999])
TIME_CASES = {
    "ouster t (uint32 ns)": ("t", (_REL * 1e9).round().astype(np.uint32), (_REL * 1e9).round() * 1e-9),
    "velodyne time (float32 s)": ("time", _REL.astype(np.float32), _REL.astype(np.float32).astype(np.float64)),
    "hesai timestamp (float64 absolute s)": ("timestamp", STAMP + _REL, (STAMP + _REL) - STAMP),
    "livox offset_time (uint32 ns)": ("offset_time", (_REL * 1e9).astype(np.uint32), (_REL * 1e9).astype(int) * 1e-9),
}


@pytest.mark.parametrize("case", sorted(TIME_CASES))
def test_time_fields_normalised_to_seconds_relative_to_stamp(case: str) -> None:
    name, raw, expected = TIME_CASES[case]
    c = cloud(n=4)
    d = decode_cloud(as_msg(pack_cloud({**c, name: raw})))
    np.testing.assert_allclose(d.point_times, expected, atol=1e-12)


def test_times_relative_to_a_log_time_stamp() -> None:
    """With --time log the scan stamp differs from header.stamp; offsets are rebased onto it."""
    c = cloud(n=4)
    d = decode_cloud(as_msg(pack_cloud({**c, "t": _REL.astype(np.float32)})), scan_stamp_ns=round((STAMP + 0.5) * 1e9))
    np.testing.assert_allclose(d.point_times, _REL.astype(np.float32) - 0.5, atol=1e-6)
    d = decode_cloud(as_msg(pack_cloud({**c, "timestamp": STAMP + _REL})), scan_stamp_ns=round((STAMP + 0.5) * 1e9))
    np.testing.assert_allclose(d.point_times, _REL - 0.5, atol=1e-6)


@pytest.mark.parametrize("name", ["reflectivity", "signal"])
def test_intensity_aliases(name: str) -> None:
    c = cloud()
    cols = {"x": c["x"], "y": c["y"], "z": c["z"], name: (c["intensity"] * 1000).astype(np.uint16)}
    d = decode_cloud(as_msg(pack_cloud(cols)))
    np.testing.assert_array_equal(d.points[:, 3], cols[name].astype(np.float32))


def test_intensity_preferred_over_reflectivity() -> None:
    c = cloud()
    packed = pack_cloud({**c, "reflectivity": np.full(50, 7, np.uint16)}, datatypes={"reflectivity": UINT16})
    np.testing.assert_array_equal(decode_cloud(as_msg(packed)).points[:, 3], c["intensity"])


def test_missing_intensity_gives_zeros_and_a_warning() -> None:
    c = cloud()
    d = decode_cloud(as_msg(pack_cloud({"x": c["x"], "y": c["y"], "z": c["z"]})))
    assert np.all(d.points[:, 3] == 0) and d.points.shape == (50, 4)
    assert any("no intensity" in w for w in d.warnings)


def test_label_of_other_integer_type() -> None:
    c = cloud()
    d = decode_cloud(as_msg(pack_cloud({**c, "label": np.full(50, 9, np.uint16)})))
    assert d.labels.dtype == np.uint32 and np.all(d.labels == 9)


def test_empty_cloud() -> None:
    c = {k: v[:0] for k, v in cloud().items()}
    d = decode_cloud(as_msg(pack_cloud(c)))
    assert d.points.shape == (0, 4)


def test_bad_clouds_are_input_errors() -> None:
    c = cloud()
    with pytest.raises(InputError, match="no z field"):
        decode_cloud(as_msg(pack_cloud({"x": c["x"], "y": c["y"]})))
    short = pack_cloud(c)
    short.data = short.data[:-5]
    with pytest.raises(InputError, match="needs"):
        decode_cloud(as_msg(short))
    beyond = pack_cloud(c)
    beyond.point_step = 8
    with pytest.raises(InputError, match="beyond point_step"):
        decode_cloud(as_msg(beyond))
    unknown = pack_cloud(c)
    unknown.fields[0] = type(unknown.fields[0])("x", 0, 9, 1)
    with pytest.raises(InputError, match="unknown PointField datatype 9"):
        decode_cloud(as_msg(unknown))


_TYPES = [UINT8, UINT16, UINT32, FLOAT32, FLOAT64]


@settings(max_examples=40, deadline=None)
@given(
    order=st.permutations(["x", "y", "z", "intensity", "t"]),
    types=st.lists(st.sampled_from(_TYPES), min_size=2, max_size=2),
    pad=st.integers(0, 9),
    height=st.sampled_from([1, 2, 3]),
    row_padding=st.integers(0, 5),
    big=st.booleans(),
)
def test_random_layouts_round_trip(
    order: list[str], types: list[int], pad: int, height: int, row_padding: int, big: bool
) -> None:
    """Any field order, xyz / intensity datatype, padding, organisation and byte order decodes the same."""
    rng = np.random.default_rng(0)
    n = 6 * height
    xyz_dt, i_dt = (np.dtype(DATATYPES[t]) for t in types)
    xyz = rng.integers(1, 50, size=(n, 3)).astype(xyz_dt)
    inten = rng.integers(0, 200, size=n).astype(i_dt)
    t = (np.arange(n) * 1000).astype(np.uint32)
    cols_all = {"x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2], "intensity": inten, "t": t}
    cols = {k: cols_all[k] for k in order}
    step = sum(np.asarray(v).dtype.itemsize for v in cols.values()) + pad
    packed = pack_cloud(cols, point_step=step, height=height, row_padding=row_padding, big_endian=big)
    d = decode_cloud(as_msg(packed))
    np.testing.assert_array_equal(d.points, np.concatenate([xyz, inten[:, None]], 1).astype(np.float32))
    np.testing.assert_allclose(d.point_times, t * 1e-9)


# --- clouds encoded by a third party ------------------------------------------------------------------------------
# sensor_msgs/msg/PointField.msg, written out by hand: code -> (constant name, struct format, numpy type)
ROS_POINTFIELD = {
    1: ("INT8", "b", "int8"),
    2: ("UINT8", "B", "uint8"),
    3: ("INT16", "h", "int16"),
    4: ("UINT16", "H", "uint16"),
    5: ("INT32", "i", "int32"),
    6: ("UINT32", "I", "uint32"),
    7: ("FLOAT32", "f", "float32"),
    8: ("FLOAT64", "d", "float64"),
}


def test_datatype_codes_are_the_ros_message_definition() -> None:
    """The hand table above equals the constants rosbags generates from PointField.msg, and ours equal both."""
    from rosbags.typesys import Stores, get_typestore

    from sgmos_tools.io.ros import pointcloud2

    pf = get_typestore(Stores.ROS2_HUMBLE).types["sensor_msgs/msg/PointField"]
    for code, (name, fmt, np_name) in ROS_POINTFIELD.items():
        assert getattr(pf, name) == code
        assert getattr(pointcloud2, name) == code
        assert np.dtype(DATATYPES[code]) == np.dtype(np_name)
        assert np.dtype(np_name).itemsize == struct.calcsize("<" + fmt)
    assert sorted(DATATYPES) == sorted(ROS_POINTFIELD)


def rosbags_cloud(
    fields: list[tuple[str, int, int, int]], rows: list[list[tuple]], point_step: int, big: bool = False, pad: int = 0
):
    """A PointCloud2 packed with struct from a hand-laid field table, serialised and read back by rosbags (CDR).

    ``fields``: (name, offset, datatype code, count); ``rows``: per row, per point, one tuple of values per field.
    """
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    order = ">" if big else "<"
    data = bytearray()
    for row in rows:
        for point in row:
            buf = bytearray(point_step)
            for (_, off, code, count), values in zip(fields, point, strict=True):
                struct.pack_into(order + ROS_POINTFIELD[code][1] * count, buf, off, *values)
            data += buf
        data += bytes(pad)
    t = ts.types
    msg = t["sensor_msgs/msg/PointCloud2"](
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=1_700_000_000, nanosec=250_000_000), frame_id="lidar"
        ),
        height=len(rows),
        width=len(rows[0]),
        fields=[t["sensor_msgs/msg/PointField"](name=n, offset=o, datatype=d, count=c) for n, o, d, c in fields],
        is_bigendian=big,
        point_step=point_step,
        row_step=len(rows[0]) * point_step + pad,
        data=np.frombuffer(bytes(data), dtype=np.uint8),
        is_dense=True,
    )
    raw = ts.serialize_cdr(msg, "sensor_msgs/msg/PointCloud2")
    return ts.deserialize_cdr(raw, "sensor_msgs/msg/PointCloud2")


# values every type holds exactly; negative ones only for the signed types
_VALUES = {1: [-7, 3, 100], 2: [7, 3, 200], 3: [-300, 5, 30000], 4: [300, 5, 60000], 5: [-70000, 9, 2_000_000]}
_VALUES |= {6: [70000, 9, 4_000_000_000], 7: [-1.5, 0.25, 1e6], 8: [-2.5e-3, 1.0, 12345.125]}


@pytest.mark.parametrize("big", [False, True])
@pytest.mark.parametrize("code", sorted(ROS_POINTFIELD))
def test_third_party_cloud_of_each_datatype(code: int, big: bool) -> None:
    """x, y, z and intensity of one datatype, packed by struct at hand-laid offsets with padding, through rosbags."""
    size = struct.calcsize(ROS_POINTFIELD[code][1])
    fields = [("x", 0, code, 1), ("y", size, code, 1), ("z", 2 * size, code, 1), ("intensity", 3 * size + 2, code, 1)]
    vals = _VALUES[code]
    pts = [(a, b, c, a) for a, b, c in zip(vals, vals[1:] + vals[:1], vals[2:] + vals[:2], strict=True)]
    msg = rosbags_cloud(fields, [[tuple((v,) for v in p) for p in pts]], point_step=4 * size + 5, big=big)
    d = decode_cloud(msg)
    want = np.array(pts, dtype=np.float64).astype(np.float32)
    assert d.points.shape == (3, 4)
    np.testing.assert_array_equal(d.points, want)


def test_third_party_organised_cloud_with_times_labels_ring_and_count() -> None:
    """An Ouster-like layout written by hand: 2 x 3 points, a count-3 field, uint32 t in ns, uint16 ring, label."""
    fields = [
        ("x", 0, 7, 1),
        ("y", 4, 7, 1),
        ("z", 8, 7, 1),
        ("normal", 16, 7, 3),
        ("intensity", 28, 7, 1),
        ("t", 32, 6, 1),
        ("ring", 36, 4, 1),
        ("label", 40, 6, 1),
    ]
    rows = []
    for r in range(2):
        row = []
        for c in range(3):
            i = 3 * r + c
            row.append(((1.0 + i,), (-2.0 * i,), (0.5,), (0.0, 0.0, 1.0), (10.0 * i,), (i * 1000,), (r,), (252 + i,)))
        rows.append(row)
    d = decode_cloud(rosbags_cloud(fields, rows, point_step=48, pad=6))
    i = np.arange(6)
    np.testing.assert_array_equal(
        d.points, np.stack([1.0 + i, -2.0 * i, np.full(6, 0.5), 10.0 * i], 1).astype(np.float32)
    )
    np.testing.assert_allclose(d.point_times, i * 1e-6, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(d.ring, [0, 0, 0, 1, 1, 1])
    np.testing.assert_array_equal(d.labels, 252 + i)


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_pack_marks_a_cloud_with_a_non_finite_coordinate_not_dense(axis: str) -> None:
    c = cloud(n=5)
    assert pack_cloud(c).is_dense
    c[axis][2] = np.nan
    assert not pack_cloud(c).is_dense


def test_seconds_and_nanoseconds_convert_exactly() -> None:
    from sgmos_tools.io.ros.pointcloud2 import ns_to_seconds, seconds_to_ns, stamp_ns

    assert seconds_to_ns(1.5) == 1_500_000_000 and seconds_to_ns(0.0) == 0
    assert seconds_to_ns(1_700_000_000.25) == 1_700_000_000_250_000_000
    assert seconds_to_ns(-0.5) == -500_000_000
    assert ns_to_seconds(1_700_000_000_250_000_000) == 1_700_000_000.25
    assert stamp_ns({"sec": 3, "nanosec": 7}) == stamp_ns({"secs": 3, "nsecs": 7}) == 3_000_000_007


def test_a_field_without_count_is_one_value() -> None:
    """PointField's count defaults to 1, as in the message definition's usual use."""
    from sgmos_tools.io.ros.pointcloud2 import PointField

    c = cloud(n=3)
    packed = pack_cloud(c)
    packed.fields = [PointField(f.name, f.offset, f.datatype) for f in packed.fields]
    assert [f.count for f in packed.fields] == [1, 1, 1, 1]
    np.testing.assert_array_equal(decode_cloud(as_msg(packed)).points, xyzi(c))
