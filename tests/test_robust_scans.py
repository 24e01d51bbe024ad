"""Degenerate scans (issue 11, item 2): filtered at preprocess with one summary warning, stored empty when
nothing is left, odometry carried over them, and every later stage copes; all through the CLI in a subprocess."""

from __future__ import annotations

import json

import numpy as np
import pytest
from robust_fixtures import SENSOR, cli, degenerate_scans, kitti_folder, write_labels

from sgmos_tools.mapping.cloud_io import read_cloud
from sgmos_tools.store import open_store

N = 10
ROOM = 16.0  # per axis: the walls lie within |x| < 10 m (+2.7 m driven), |y| < 15 m, z in (-1.7, 3) m


@pytest.fixture(scope="module")
def bad_run(tmp_path_factory: pytest.TempPathFactory):
    base = tmp_path_factory.mktemp("degenerate")
    scans, what = degenerate_scans(N)
    seq = kitti_folder(base / "seq", scans)
    write_labels(seq, scans)
    r = cli("run", seq, "--out", base / "out", "--sensor", SENSOR, "--json", "--quiet")
    return base, scans, what, r


def test_degenerate_scans_run_to_the_end_with_one_summary_warning(bad_run):
    _base, _scans, _what, r = bad_run
    assert r.signal is None and r.rc == 0, r.err[-2000:]
    warnings = [w for w in json.loads(r.out)["warnings"] if "stored empty" in w or "dropped" in w]
    assert len(warnings) == 1, warnings
    (w,) = warnings
    # how many scans, how many points, which scans
    assert "in 3 of 10 scans (scans 000004, 000005, 000006)" in w
    assert "at the origin: 120,000" in w and "beyond range: 100" in w
    assert "4 scans stored empty" in w
    for name, why in [
        ("000002", "no points"),
        ("000003", "5 valid points"),
        ("000007", "all 120000 points at one place"),
    ]:
        assert f"{name}: {why}" in w


def test_the_store_holds_only_valid_points_and_empty_scans_as_empty(bad_run):
    base, scans, _what, _r = bad_run
    store = open_store(base / "out" / "store")
    assert len(store) == N and store.has_labels
    for i in range(N):
        pts = store.points(i)
        assert pts.shape[0] == store.num_points(i) == store.labels(i).shape[0]
        assert np.isfinite(pts).all()
        assert pts.shape[0] == 0 or np.abs(pts[:, :3]).max() < ROOM  # inside the room: nothing corrupt left
        assert not (pts[:, :3] == 0).all(axis=1).any()
    assert [store.num_points(i) for i in (2, 3, 4, 7)] == [0, 0, 0, 0]
    finite = np.isfinite(scans[5]).all(axis=1)
    assert store.num_points(5) == int(finite.sum())
    np.testing.assert_array_equal(store.points(5), scans[5][finite])  # the valid points, unchanged, in order
    np.testing.assert_array_equal(store.points(6), scans[6][100:])
    # the source's files are left as they were; the filtered scans live in the store
    assert (base / "seq" / "velodyne" / "000006.bin").stat().st_size == scans[6].nbytes


def test_odometry_carries_the_previous_motion_over_empty_scans(bad_run):
    base, _scans, _what, _r = bad_run
    poses = open_store(base / "out" / "store").poses
    assert np.isfinite(poses).all()
    motion = np.linalg.inv(poses[0]) @ poses[1]
    for k in (2, 3, 4):  # three empty scans in a row: constant velocity
        np.testing.assert_allclose(np.linalg.inv(poses[k - 1]) @ poses[k], motion, atol=1e-9)
    # KISS-ICP picks up again afterwards: the sensor drove 0.3 m a scan along x (its start: zero motion)
    step = np.linalg.norm(np.diff(poses[5:, :3, 3], axis=0), axis=1)
    assert np.all(np.abs(step - 0.3) < 0.1), step


def test_nothing_corrupt_reaches_the_map(bad_run):
    base, _scans, _what, r = bad_run
    xyz, _ = read_cloud(base / "out" / "map.ply")
    assert xyz.shape[0] == json.loads(r.out)["sequences"][0]["map_points"] > 100
    assert np.isfinite(xyz).all() and np.abs(xyz).max() < ROOM


def test_every_later_stage_copes_with_empty_scans(bad_run, tmp_path):
    """segment (network), evaluate, build-map --vote, evaluate-map, render, and the training samples."""
    import torch

    from sgmos_tools.models.checkpoint import save_checkpoint
    from sgmos_tools.models.sgmos import SGMOS
    from sgmos_tools.sensors import get_sensor
    from sgmos_tools.training.augment import Augmenter
    from sgmos_tools.training.dataset import MOSDataset

    base, _scans, _what, _r = bad_run
    store = base / "out" / "store"
    torch.manual_seed(0)
    ckpt = tmp_path / "tiny.pt"
    save_checkpoint(ckpt, SGMOS(get_sensor(SENSOR), 2, width=4).eval(), provenance={"test": "untrained"})
    net = tmp_path / "net"
    steps = [
        ("segment", store, "--model", ckpt, "--device", "cpu", "--out", net, "--quiet"),
        ("evaluate", net, "--gt", store, "--json"),
        ("build-map", store, "--out", tmp_path / "m.ply", "--labels", "ground-truth", "--drop-moving", "--vote", "0.5"),
        ("evaluate-map", tmp_path / "m.ply", "--gt", store, "--json"),
        ("render", store, "--frame", "2", "--out", tmp_path / "f.png"),
        ("render", store, "--bev", "--out", tmp_path / "bev.png"),
    ]
    for args in steps:
        r = cli(*args)
        assert r.rc == 0 and "Traceback" not in r.err, (args[0], r.err[-1500:])
    assert json.loads(cli("evaluate", net, "--gt", store, "--json").out)
    for name in ("000002", "000004"):
        assert (net / f"{name}.label").stat().st_size == 0  # an empty scan gets an empty prediction
    ds = MOSDataset([open_store(store)], augment=Augmenter(seed=0))
    for i in range(len(ds)):
        item = ds[i]
        assert torch.isfinite(item["ranges"]).all() and item["target"].shape == (16, 1024)
    assert int(ds.class_counts().sum()) > 0


def test_check_scan_reasons_one_by_one():
    """Each reason on its own, at the limits (library layer; the expected counts are built, not computed)."""
    from sgmos_tools.ingest.scan_checks import MIN_POINTS, RANGE_MARGIN, check_scan
    from sgmos_tools.sensors import get_sensor

    sensor = get_sensor(SENSOR)  # max_range 100 m
    base = np.column_stack([np.linspace(3, 30, 200), np.linspace(-5, 5, 200), np.zeros(200), np.ones(200)])
    pts = base.astype(np.float32)
    pts[0, :3] = [RANGE_MARGIN * sensor.max_range * 0.99, 0, 0]  # a far but real return: kept
    pts[1, :3] = [RANGE_MARGIN * sensor.max_range * 1.01, 0, 0]  # beyond range
    pts[2, :3] = [0, 0, 3e38]
    pts[3, :3] = 0.0
    pts[4, 3] = np.nan
    check = check_scan(pts, sensor)
    assert check.dropped == {"non-finite": 1, "at the origin": 1, "beyond range": 2} and check.emptied is None
    assert np.flatnonzero(~check.keep).tolist() == [1, 2, 3, 4]
    assert check_scan(pts[: MIN_POINTS + 4], sensor).emptied is None  # 100 valid points are enough
    assert check_scan(pts[: MIN_POINTS + 3], sensor).emptied == f"{MIN_POINTS - 1} valid points (fewer than 100)"
    assert check_scan(base[:0], sensor).emptied == "no points"
    same = np.tile(base[:1], (500, 1)) + np.float32(1e-5) * np.arange(500)[:, None] / 500  # within 10 um
    assert check_scan(same, sensor).emptied == "all 500 points at one place"
    assert check_scan(base, sensor).keep is None
