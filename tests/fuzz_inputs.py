"""Hypothesis strategies for the fuzz catalogue (issue 11): scans, point times and PointCloud2 layouts built from
the ingredients real logs contain. Listed in docs/robust.md."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from hypothesis import strategies as st
from logs_fixtures import T0
from robust_fixtures import room_scan

from sgmos_tools.io.ros.pointcloud2 import (
    DATATYPES,
    FLOAT32,
    FLOAT64,
    INT16,
    INT32,
    UINT8,
    UINT16,
    UINT32,
    PackedCloud,
    pack_cloud,
)

COLUMNS = 60  # 16 x 60 = 960 points a scan: tiny, so many cases fit in the time budget

SCAN_KINDS = ("room", "empty", "few", "origin", "nan", "far", "same", "mixed")
TIME_KINDS = ("none", "sweep", "constant", "nan", "negative", "wrapped", "unix-s", "unix-ns", "long", "shuffled")


def scan_points(kind: str, seed: int) -> np.ndarray:
    """(N, 4) float32 points of one ingredient (see SCAN_KINDS)."""
    pts, _ = room_scan(seed % 5, COLUMNS)
    rng = np.random.default_rng(seed)
    if kind == "empty":
        return pts[:0]
    if kind == "few":
        return pts[: int(rng.integers(1, 8))]
    if kind == "origin":
        return np.zeros_like(pts)
    if kind == "same":
        return np.tile(pts[:1], (pts.shape[0], 1))
    pts = pts.copy()
    if kind in {"nan", "mixed"}:
        m = rng.random(pts.shape) < 0.1
        pts[m] = rng.choice(np.array([np.nan, np.inf, -np.inf], np.float32), size=int(m.sum()))
    if kind in {"far", "mixed"}:
        m = rng.random(pts.shape[0]) < 0.1
        pts[m, : int(rng.integers(1, 4))] = rng.choice(np.array([3e38, -3e38, 2e4, 500.0, 300.0], np.float32))
    if kind == "mixed":
        pts[rng.random(pts.shape[0]) < 0.1, :3] = 0.0
    return pts


def point_times(kind: str, n: int, seed: int) -> np.ndarray | None:
    """(N,) float64 per-point times of one ingredient (see TIME_KINDS), or None."""
    rng = np.random.default_rng(seed)
    sweep = np.linspace(0.0, 0.0999, n)
    return {
        "none": lambda: None,
        "sweep": lambda: sweep,
        "constant": lambda: np.zeros(n),
        "nan": lambda: np.where(rng.random(n) < 0.2, np.nan, sweep),
        "negative": lambda: sweep - 0.05,
        "wrapped": lambda: np.roll(sweep, n // 3),
        "unix-s": lambda: T0 + sweep,
        "unix-ns": lambda: (T0 + sweep) * 1e9,
        "long": lambda: sweep * 50.0,
        "shuffled": lambda: rng.permutation(sweep),
    }[kind]()


scan_kinds = st.sampled_from(SCAN_KINDS)
time_kinds = st.sampled_from(TIME_KINDS)
coord_types = st.sampled_from([FLOAT32, FLOAT32, FLOAT64, INT16, INT32])
time_types = st.sampled_from([FLOAT32, FLOAT64, UINT32, INT32])


@st.composite
def cloud_layouts(draw: st.DrawFn) -> dict[str, Any]:
    """A PointCloud2 field table as drivers send them: names, order, datatypes, counts, padding, rows, endianness."""
    names = ["x", "y", "z"]
    if draw(st.integers(0, 9)) == 0:
        names.remove(draw(st.sampled_from(names)))  # a cloud without one of x, y, z
    names.append(draw(st.sampled_from(["intensity", "reflectivity", "signal", None])))
    names.append(draw(st.sampled_from(["t", "time", "timestamp", "offset_time", None])))
    names += draw(st.lists(st.sampled_from(["ring", "label", "pad"]), max_size=2, unique=True))
    names = [n for n in names if n is not None]
    order = draw(st.permutations(names))
    coord = draw(coord_types)
    types = {n: coord for n in ("x", "y", "z")}
    types |= {"intensity": draw(st.sampled_from([FLOAT32, UINT8, UINT16, FLOAT64]))}
    types |= {"reflectivity": UINT16, "signal": UINT16, "ring": UINT16, "label": UINT32, "pad": UINT8}
    types |= dict.fromkeys(("t", "time", "timestamp", "offset_time"), draw(time_types))
    return {
        "order": list(order),
        "types": {n: types[n] for n in order},
        "count2": draw(st.sampled_from([None, *order])),  # one field with count 2 (the first value is read)
        "extra_step": draw(st.sampled_from([0, 0, 4, 7])),
        "height": draw(st.sampled_from([1, 1, 2, 3])),
        "row_padding": draw(st.sampled_from([0, 0, 5])),
        "big_endian": draw(st.booleans()),
        "truncate": draw(st.sampled_from([0] * 8 + [1, 33])),  # bytes cut off the data (a damaged message)
    }


def cloud_columns(layout: dict[str, Any], points: np.ndarray, times: np.ndarray | None) -> dict[str, np.ndarray]:
    """Columns for :func:`pack_cloud` in the layout's order and dtypes (times in the field's unit)."""
    n = points.shape[0]
    src = {"x": points[:, 0], "y": points[:, 1], "z": points[:, 2]}
    src |= dict.fromkeys(("intensity", "reflectivity", "signal"), points[:, 3] * 100.0)
    src |= {"ring": np.arange(n) % 16, "label": np.full(n, 40), "pad": np.zeros(n)}
    t = np.zeros(n) if times is None else times
    cols = {}
    for name in layout["order"]:
        dt = np.dtype(DATATYPES[layout["types"][name]])
        v = src.get(name, t)
        if name in {"t", "time", "timestamp", "offset_time"} and dt.kind in "iu":
            v = v * 1e9 if np.nanmax(np.abs(v), initial=0.0) < 1e6 else v  # integer fields hold nanoseconds
        with np.errstate(invalid="ignore", over="ignore"):
            if dt.kind in "iu":
                info = np.iinfo(dt)
                v = np.nan_to_num(np.clip(v, info.min, info.max), nan=0.0, posinf=info.max, neginf=info.min)
            col = np.asarray(v).astype(dt)
        cols[name] = np.stack([col, col], axis=1) if layout["count2"] == name else col
    return cols


CASES: dict[str, int] = {}  # cases tried per test, printed at the end of the test run (tests/conftest.py)
OUTCOMES: dict[str, int] = {}  # what the cases got (clean scan, one-line error, exit 0 / 2)


def count_case(test: str) -> None:
    CASES[test] = CASES.get(test, 0) + 1


def count_outcome(what: str) -> None:
    OUTCOMES[what] = OUTCOMES.get(what, 0) + 1


def packed_message(layout: dict[str, Any], points: np.ndarray, times: np.ndarray | None) -> tuple[dict, PackedCloud]:
    """A PointCloud2 in the layout, maybe damaged: as a mapping (what :func:`decode_cloud` reads from any
    library's message) and as the payload a log writer takes."""

    cols = cloud_columns(layout, points, times)
    n = points.shape[0]
    height = layout["height"] if n and n % layout["height"] == 0 else 1
    natural = sum(np.dtype(DATATYPES[layout["types"][k]]).itemsize * (2 if layout["count2"] == k else 1) for k in cols)
    packed = pack_cloud(
        cols,
        point_step=natural + layout["extra_step"],
        height=height,
        row_padding=layout["row_padding"],
        big_endian=layout["big_endian"],
    )
    data = packed.data[: max(len(packed.data) - layout["truncate"], 0)]
    packed = replace(packed, data=data)
    return {
        "header": {"stamp": {"sec": int(T0), "nanosec": 0}, "frame_id": "lidar"},
        "height": packed.height,
        "width": packed.width,
        "fields": [
            {"name": f.name, "offset": f.offset, "datatype": f.datatype, "count": f.count} for f in packed.fields
        ],
        "is_bigendian": packed.is_bigendian,
        "point_step": packed.point_step,
        "row_step": packed.row_step,
        "data": data,
        "is_dense": packed.is_dense,
    }, packed
