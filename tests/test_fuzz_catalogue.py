"""The fuzz catalogue (issue 11, item 3): PointCloud2 layouts, scans and point times built from the ingredients
of tests/fuzz_inputs.py. For every case: a clean scan or a one-line error, never a signal or a traceback.

Budget on 2 shared cores: the library layer runs many cases in-process (decode -> checks -> projection ->
KISS-ICP); the CLI layer runs a few whole ``preprocess -> segment -> build-map`` jobs in subprocesses (so a
native abort would show as a signal). ``SGMOS_FUZZ_LIB`` / ``SGMOS_FUZZ_CLI`` set the counts (defaults 150 / 3).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from fuzz_inputs import (
    cloud_layouts,
    count_case,
    count_outcome,
    packed_message,
    point_times,
    scan_kinds,
    scan_points,
    time_kinds,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from logs_fixtures import T0
from robust_fixtures import SENSOR, cli, is_one_line_error, kitti_folder

from sgmos_tools.errors import InputError
from sgmos_tools.ingest.odometry import KissOdometry
from sgmos_tools.ingest.scan import checked_scan
from sgmos_tools.ingest.scan_checks import RANGE_MARGIN
from sgmos_tools.io.logs.mcap import McapScanWriter
from sgmos_tools.io.ros.pointcloud2 import decode_cloud
from sgmos_tools.io.source import Scan
from sgmos_tools.projection import project
from sgmos_tools.sensors import get_sensor

LIB_CASES = int(os.environ.get("SGMOS_FUZZ_LIB", "150"))
CLI_CASES = int(os.environ.get("SGMOS_FUZZ_CLI", "3"))
SENSOR_OBJ = get_sensor(SENSOR)
_ODOM: list[KissOdometry] = []


def _odometry() -> KissOdometry:
    if not _ODOM:
        _ODOM.append(KissOdometry(SENSOR_OBJ))
    return _ODOM[0]


def _assert_clean(scan: Scan) -> None:
    """What preprocess hands on: finite points within range, times usable or none, labels aligned."""
    pts = scan.points
    assert np.isfinite(pts).all()
    assert (np.linalg.norm(pts[:, :3].astype(np.float64), axis=1) <= RANGE_MARGIN * SENSOR_OBJ.max_range).all()
    assert pts.shape[0] == 0 or pts.shape[0] >= 100
    if scan.point_times is not None:
        assert scan.point_times.shape == (pts.shape[0],) and np.isfinite(scan.point_times).all()
    if scan.labels is not None:
        assert scan.labels.shape == (pts.shape[0],)


@settings(max_examples=LIB_CASES, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(layout=cloud_layouts(), kind=scan_kinds, tkind=time_kinds, seed=st.integers(0, 2**16))
def test_any_pointcloud2_gives_a_clean_scan_or_a_one_line_error(layout, kind, tkind, seed):
    count_case("library: PointCloud2 -> checks -> projection -> KISS-ICP")
    pts = scan_points(kind, seed)
    msg, _packed = packed_message(layout, pts, point_times(tkind, pts.shape[0], seed))
    try:
        cloud = decode_cloud(msg)
    except InputError as e:
        assert "\n" not in str(e) and str(e)
        count_outcome("library: one-line error")
        return
    scan, _check, _problem = checked_scan(Scan("000000", cloud.points, T0, cloud.labels, cloud.point_times), SENSOR_OBJ)
    _assert_clean(scan)
    proj = project(scan.points, SENSOR_OBJ)
    valid = proj.row >= 0
    assert (proj.row[valid] < SENSOR_OBJ.H).all() and (proj.col[valid] < SENSOR_OBJ.W).all()
    pose = _odometry().register(scan.points, scan.point_times)
    assert np.isfinite(pose).all()
    count_outcome("library: clean scan" + (" (empty)" if scan.points.shape[0] == 0 else ""))


@settings(max_examples=LIB_CASES, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(kind=scan_kinds, tkind=time_kinds, seed=st.integers(0, 2**16))
def test_any_raw_scan_is_cleaned_before_projection_and_odometry(kind, tkind, seed):
    """KITTI .bin scans and sources that hand times as they are (no decoder in between)."""
    count_case("library: raw scan -> checks -> projection -> KISS-ICP")
    pts = scan_points(kind, seed)
    times = point_times(tkind, pts.shape[0], seed)
    labels = np.full(pts.shape[0], 40, np.uint32)
    scan, _check, _problem = checked_scan(Scan("000000", pts, T0, labels, times), SENSOR_OBJ)
    _assert_clean(scan)
    project(scan.points, SENSOR_OBJ)
    assert np.isfinite(_odometry().register(scan.points, scan.point_times)).all()
    # register() guards on its own too: the raw scan and times as a source hands them (no preprocess before it)
    assert np.isfinite(_odometry().register(pts, times)).all()
    count_outcome("library: clean raw scan" + (" (empty)" if scan.points.shape[0] == 0 else ""))


def _contract(r, *names: str) -> None:
    """Exit 0, or exit 2 with one line naming ``names``; never a signal or a traceback."""
    assert r.signal is None, f"killed by {r.signal}: {r.err[-1500:]}"
    assert "Traceback" not in r.err + r.out, r.err[-3000:]
    assert r.rc == 0 or is_one_line_error(r, *names), (r.rc, r.err[-1500:])


def _write_input(base: Path, fmt: str, layout: dict, kinds: list[str], tkind: str, seed: int) -> Path:
    if fmt == "kitti":
        root = kitti_folder(base / "seq", [scan_points(k, seed + i) for i, k in enumerate(kinds)])
        if layout["truncate"]:  # a .bin cut short: not a whole number of points
            f = root / "velodyne" / f"{len(kinds) - 1:06d}.bin"
            f.write_bytes(f.read_bytes() + b"\0" * layout["truncate"])
        return root
    path = base / "drive.mcap"
    with McapScanWriter(path) as w:
        for i, k in enumerate(kinds):
            pts = scan_points(k, seed + i)
            lay = layout if i == len(kinds) - 1 else {**layout, "truncate": 0}  # damage the last message only
            _msg, packed = packed_message(lay, pts, point_times(tkind, pts.shape[0], seed + i))
            w.write_cloud(packed, T0 + 0.1 * i)
    return path


@settings(
    max_examples=CLI_CASES,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(
    fmt=st.sampled_from(["mcap", "kitti"]),
    layout=cloud_layouts(),
    kinds=st.lists(scan_kinds, min_size=2, max_size=4),
    tkind=time_kinds,
    seed=st.integers(0, 2**16),
)
def test_fuzzed_inputs_through_preprocess_segment_build_map(tmp_path_factory, fmt, layout, kinds, tkind, seed):
    count_case("CLI: preprocess -> segment -> build-map, --force")
    base = tmp_path_factory.mktemp("fuzz")
    inp = _write_input(base, fmt, layout, kinds, tkind, seed)
    store = base / "store"
    pre = ("preprocess", inp, "--out", store, "--sensor", SENSOR, "--quiet")
    r = cli(*pre)
    _contract(r, inp.name)
    count_outcome(f"CLI preprocess exit {r.rc}" + (" with a warning" if "warning:" in r.err else ""))
    if r.rc == 0:
        for args in [("segment", store, "--quiet"), ("build-map", store, "--out", base / "map.ply")]:
            step = cli(*args)
            _contract(step, store.name)
            count_outcome(f"CLI {args[0]} exit {step.rc}")
    # --force replaces whatever the first run left: the same outcome, never a refused store
    again = cli(*pre, "--force")
    _contract(again, inp.name)
    assert again.rc == r.rc and (r.rc == 0 or again.err == r.err)


def test_an_interrupted_store_of_bad_scans_resumes_and_force_replaces_it(tmp_path):
    """A store cut off mid-run (as an abort would leave it) resumes: done scans are kept, the rest written."""
    import json

    from sgmos_tools.store import open_store

    kinds = ["room", "origin", "room", "far", "nan", "empty"]
    inp = kitti_folder(tmp_path / "seq", [scan_points(k, i) for i, k in enumerate(kinds)])
    st_dir = tmp_path / "st"
    pre = ("preprocess", inp, "--out", st_dir, "--sensor", SENSOR, "--quiet")
    assert cli(*pre).rc == 0
    complete = open_store(st_dir).manifest
    # what the writer leaves when killed after scan 2: manifest incomplete, scans 3.. missing
    manifest = {k: v for k, v in complete.items() if k not in {"scans", "stats", "poses_source"}}
    (st_dir / "manifest.json").write_text(json.dumps({**manifest, "complete": False}))
    for name in ("000003", "000004", "000005"):
        (st_dir / "range" / f"{name}.npy").unlink()
    kept = (st_dir / "range" / "000001.npy").stat().st_mtime_ns
    r = cli(*pre)
    _contract(r)
    assert r.rc == 0
    store = open_store(st_dir)
    assert len(store) == 6 and [store.num_points(i) for i in range(6)] == [s["points"] for s in complete["scans"]]
    assert (st_dir / "range" / "000001.npy").stat().st_mtime_ns == kept  # resumed, not rewritten
    np.testing.assert_array_equal(store.poses, np.asarray(np.load(st_dir / "poses.npy")))
    forced = cli(*pre, "--force")
    assert forced.rc == 0 and len(open_store(st_dir)) == 6
