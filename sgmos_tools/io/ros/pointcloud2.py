"""sensor_msgs/PointCloud2 decoded from its own field table, and encoded for writers and test fixtures.

Works on any message object that has the PointCloud2 attributes (mcap-ros2-support, mcap-ros1-support / genpy
and rosbags messages all do), so no reader's idea of PointField constants is needed.

Conventions of :func:`decode_cloud` (what drivers send, normalised):

- xyz: fields ``x``, ``y``, ``z`` of any datatype; points with a non-finite coordinate (``is_dense`` false) and
  points at exactly (0, 0, 0) (no return, as Ouster's organised clouds send) are dropped together with their time,
  label and ring; organised clouds (height > 1) are read row-major.
- intensity: the first of ``intensity``, ``reflectivity``, ``signal``, as float32 in the sensor's own units
  (not rescaled); absent -> zeros and a warning.
- per-point time: the first of ``t``, ``time``, ``timestamp``, ``offset_time``. Integer fields are nanoseconds,
  float fields seconds. Values above 1e6 s are absolute (UNIX) times and are made relative to the header stamp;
  smaller ones are taken as already relative to the header stamp (Ouster ``t``, Livox ``offset_time``,
  Velodyne ``time``). The result is seconds relative to the scan stamp handed in (header or log time).
- ``label`` (any integer type) -> raw SemanticKITTI uint32 labels; ``ring`` -> the driver's beam number, with
  ``ring_order`` saying what it counts (point_layouts.py: Velodyne's ROS driver ranks beams by elevation, Ouster
  numbers rows, Hesai laser lines).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...errors import InputError
from .point_layouts import ring_order

# sensor_msgs/PointField datatypes
INT8, UINT8, INT16, UINT16, INT32, UINT32, FLOAT32, FLOAT64 = range(1, 9)
DATATYPES: dict[int, str] = {INT8: "i1", UINT8: "u1", INT16: "i2", UINT16: "u2", INT32: "i4", UINT32: "u4"}
DATATYPES |= {FLOAT32: "f4", FLOAT64: "f8"}
NUMPY_TO_DATATYPE: dict[str, int] = {v: k for k, v in DATATYPES.items()}

INTENSITY_NAMES = ("intensity", "reflectivity", "signal")
TIME_NAMES = ("t", "time", "timestamp", "offset_time")
ABSOLUTE_TIME_S = 1e6  # a per-point time above this (seconds) is a UNIX time, not an offset within the sweep


@dataclass(frozen=True)
class PointField:
    """One entry of a PointCloud2 field table."""

    name: str
    offset: int
    datatype: int
    count: int = 1


@dataclass
class PackedCloud:
    """The PointCloud2 payload (everything but the header), ready to put into any library's message class."""

    height: int
    width: int
    fields: list[PointField]
    is_bigendian: bool
    point_step: int
    row_step: int
    data: bytes
    is_dense: bool = True


@dataclass
class DecodedCloud:
    """What a PointCloud2 holds, as the rest of the tool wants it (see the module docstring)."""

    points: np.ndarray  # (N, 4) float32 x, y, z, intensity
    point_times: np.ndarray | None  # (N,) float64 seconds relative to the scan stamp
    labels: np.ndarray | None  # (N,) uint32
    ring: np.ndarray | None  # (N,) int32
    dropped: int = 0  # invalid (NaN / no-return) points removed
    warnings: list[str] = field(default_factory=list)
    ring_order: str = "laser"  # what ``ring`` counts (point_layouts.RING_ORDERS)


def _get(msg: Any, name: str) -> Any:
    return msg[name] if isinstance(msg, Mapping) else getattr(msg, name)


def stamp_ns(stamp: Any) -> int:
    """A ROS time (ROS 2 sec/nanosec, ROS 1 secs/nsecs) in integer nanoseconds."""
    if isinstance(stamp, Mapping):
        sec, nsec = stamp.get("sec", stamp.get("secs", 0)), stamp.get("nanosec", stamp.get("nsecs", 0))
    elif hasattr(stamp, "nanosec"):
        sec, nsec = stamp.sec, stamp.nanosec
    else:
        sec, nsec = stamp.secs, stamp.nsecs
    return int(sec) * 1_000_000_000 + int(nsec)


def ns_to_seconds(ns: int) -> float:
    """Integer nanoseconds -> float seconds, as exactly as a float64 holds a UNIX time (about 0.2 us)."""
    return ns // 1_000_000_000 + (ns % 1_000_000_000) * 1e-9


def seconds_to_ns(t: float) -> int:
    """Float seconds -> integer nanoseconds (whole seconds and fraction apart, so no precision is lost)."""
    sec = math.floor(t)
    return sec * 1_000_000_000 + round((t - sec) * 1e9)


def stamp_seconds(stamp: Any) -> float:
    """A ROS time in seconds."""
    return ns_to_seconds(stamp_ns(stamp))


def field_table(msg: Any) -> list[PointField]:
    """The message's fields as :class:`PointField` (whatever class the reader produced)."""
    return [
        PointField(str(_get(f, "name")), int(_get(f, "offset")), int(_get(f, "datatype")), int(_get(f, "count")))
        for f in _get(msg, "fields")
    ]


def cloud_dtype(fields: list[PointField], point_step: int, big_endian: bool) -> np.dtype:
    """A structured dtype that views one point (``point_step`` bytes, padding included)."""
    order = ">" if big_endian else "<"
    names, formats, offsets = [], [], []
    for f in fields:
        if f.datatype not in DATATYPES:
            raise ValueError(f"field {f.name!r} has unknown PointField datatype {f.datatype}")
        if f.name in names or not f.name:
            continue  # duplicate or empty names: keep the first (some drivers pad with unnamed fields)
        base = np.dtype(order + DATATYPES[f.datatype])
        names.append(f.name)
        formats.append(base if f.count <= 1 else np.dtype((base, (f.count,))))
        offsets.append(f.offset)
        end = f.offset + base.itemsize * max(f.count, 1)
        if end > point_step:
            raise ValueError(f"field {f.name!r} ends at byte {end}, beyond point_step {point_step}")
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})


def cloud_array(msg: Any) -> np.ndarray:
    """The message's points as a structured (height * width,) array, row_step padding removed."""
    height, width = int(_get(msg, "height")), int(_get(msg, "width"))
    point_step, row_step = int(_get(msg, "point_step")), int(_get(msg, "row_step"))
    dtype = cloud_dtype(field_table(msg), point_step, bool(_get(msg, "is_bigendian")))
    data = _get(msg, "data")
    buf = np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data.view(np.uint8).ravel()
    n = height * width
    if n == 0:
        return np.zeros(0, dtype=dtype)
    row_step = max(row_step, width * point_step) if height == 1 else row_step
    if row_step < width * point_step:
        raise ValueError(f"row_step {row_step} < width {width} x point_step {point_step}")
    need = (height - 1) * row_step + width * point_step
    if buf.size < need:
        raise ValueError(f"data holds {buf.size} bytes, the field table needs {need}")
    if row_step == width * point_step:
        return buf[: n * point_step].view(dtype)
    rows = np.lib.stride_tricks.as_strided(buf, shape=(height, width * point_step), strides=(row_step, 1))
    return np.ascontiguousarray(rows).reshape(-1).view(dtype)


def _column(arr: np.ndarray, name: str) -> np.ndarray:
    col = arr[name]
    return col[:, 0] if col.ndim > 1 else col


def _first(names: tuple[str, ...], available: tuple[str, ...]) -> str | None:
    return next((n for n in names if n in available), None)


def point_times_seconds(raw: np.ndarray, header_ns: int, scan_ns: int) -> np.ndarray:
    """Per-point times (see the module docstring) -> float64 seconds relative to the scan stamp ``scan_ns``."""
    t = raw.astype(np.float64)
    if raw.dtype.kind in "iu":
        t *= 1e-9
    if t.size and np.nanmax(np.abs(t)) > ABSOLUTE_TIME_S:
        return t - ns_to_seconds(scan_ns)
    return t + (header_ns - scan_ns) * 1e-9 if header_ns != scan_ns else t


def decode_cloud(msg: Any, *, scan_stamp_ns: int | None = None) -> DecodedCloud:
    """Decode a PointCloud2 message (see the module docstring); the scan stamp defaults to header.stamp."""
    try:
        arr = cloud_array(msg)
    except ValueError as e:
        raise InputError(None, f"bad PointCloud2: {e}") from None
    names = arr.dtype.names or ()
    missing = [c for c in ("x", "y", "z") if c not in names]
    if missing:
        raise InputError(None, f"PointCloud2 has no {', '.join(missing)} field (fields: {', '.join(names)})")
    warnings: list[str] = []
    n = arr.shape[0]
    points = np.empty((n, 4), dtype=np.float32)
    for j, c in enumerate(("x", "y", "z")):
        points[:, j] = _column(arr, c)
    iname = _first(INTENSITY_NAMES, names)
    if iname is None:
        points[:, 3] = 0.0
        warnings.append(f"PointCloud2 has no intensity field ({', '.join(INTENSITY_NAMES)}); using zeros")
    else:
        points[:, 3] = _column(arr, iname)
    # |x| + |y| + |z|: not finite for NaN / inf coordinates, 0 for no-return points
    with np.errstate(over="ignore"):  # 3e38 + 3e38 is inf in float32: such points are dropped as well
        l1 = np.abs(points[:, 0]) + np.abs(points[:, 1]) + np.abs(points[:, 2])
    keep = np.isfinite(l1) & (l1 > 0)
    dropped = int(n - np.count_nonzero(keep))
    all_kept = dropped == 0
    points = points if all_kept else points[keep]
    header_ns = stamp_ns(_get(_get(msg, "header"), "stamp"))
    scan_ns = header_ns if scan_stamp_ns is None else int(scan_stamp_ns)
    tname = _first(TIME_NAMES, names)
    times = None
    if tname is not None:
        raw = _column(arr, tname)
        times = point_times_seconds(raw if all_kept else raw[keep], header_ns, scan_ns)
    labels = None
    if "label" in names:
        lab = _column(arr, "label")
        labels = (lab if all_kept else lab[keep]).astype(np.uint32)
    ring = None
    if "ring" in names:
        r = _column(arr, "ring")
        ring = (r if all_kept else r[keep]).astype(np.int32)
    arr_fields = arr.dtype.fields
    assert arr_fields is not None  # cloud_array's dtype is structured (cloud_dtype)
    kinds = {k: arr_fields[k][0].base.str[1:] for k in names}
    return DecodedCloud(points, times, labels, ring, dropped, warnings, ring_order(kinds))


def pack_cloud(
    columns: Mapping[str, np.ndarray],
    *,
    datatypes: Mapping[str, int] | None = None,
    offsets: Mapping[str, int] | None = None,
    point_step: int | None = None,
    height: int = 1,
    row_padding: int = 0,
    big_endian: bool = False,
    is_dense: bool | None = None,
) -> PackedCloud:
    """Encode named per-point columns ((N,) or (N, count) arrays) as a PointCloud2 payload.

    Default datatypes follow the arrays' dtypes, default offsets pack the fields in the given order; a larger
    ``point_step``, explicit ``offsets``, ``row_padding`` bytes per row and ``height`` > 1 make the layouts
    real drivers send (used by the writers and by the decoder's tests).
    """
    datatypes, offsets = dict(datatypes or {}), dict(offsets or {})
    cols = {k: np.asarray(v) for k, v in columns.items()}
    n = next(iter(cols.values())).shape[0]
    if n % height:
        raise ValueError(f"{n} points do not fill {height} rows")
    fields, pos = [], 0
    for name, col in cols.items():
        if col.shape[0] != n:
            raise ValueError(f"column {name!r} has {col.shape[0]} values for {n} points")
        dt = datatypes.get(name, NUMPY_TO_DATATYPE.get(col.dtype.str[1:]))
        if dt is None:
            raise ValueError(f"column {name!r}: dtype {col.dtype} has no PointField datatype")
        count = 1 if col.ndim == 1 else col.shape[1]
        off = offsets.get(name, pos)
        fields.append(PointField(name, off, dt, count))
        pos = max(pos, off + np.dtype(DATATYPES[dt]).itemsize * count)
    step = point_step if point_step is not None else pos
    dtype = cloud_dtype(fields, step, big_endian)
    arr = np.zeros(n, dtype=dtype)
    dtype_fields = dtype.fields
    assert dtype_fields is not None  # cloud_dtype is structured
    for name, col in cols.items():
        arr[name] = col.astype(dtype_fields[name][0].base, copy=False).reshape(arr[name].shape)
    width = n // height
    rows = arr.view(np.uint8).reshape(height, width * step)
    if row_padding:
        rows = np.concatenate([rows, np.zeros((height, row_padding), dtype=np.uint8)], axis=1)
    if is_dense is None:
        xyz = [cols[c] for c in ("x", "y", "z") if c in cols]
        is_dense = bool(all(np.isfinite(c.astype(np.float64)).all() for c in xyz))
    return PackedCloud(height, width, fields, big_endian, step, width * step + row_padding, rows.tobytes(), is_dense)


def scan_columns(
    points: np.ndarray, point_times: np.ndarray | None = None, labels: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """The columns :class:`McapScanWriter` writes: float32 x, y, z, intensity, float32 t, uint32 label."""
    pts = np.asarray(points, dtype=np.float32)
    cols = {"x": pts[:, 0], "y": pts[:, 1], "z": pts[:, 2], "intensity": pts[:, 3]}
    if point_times is not None:
        cols["t"] = np.asarray(point_times, dtype=np.float32)
    if labels is not None:
        cols["label"] = np.asarray(labels, dtype=np.uint32)
    return cols
