"""Logs into sequence stores (preprocess), `info` on logs, and the sensor guess."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from logs_fixtures import T0, moving_poses, spinning_cloud, synthetic_scans
from typer.testing import CliRunner

from sgmos_tools.cli.main import app
from sgmos_tools.geometry import invert
from sgmos_tools.io.kitti import read_bin
from sgmos_tools.io.logs.mcap import McapScanWriter
from sgmos_tools.io.logs.rosbag import BagScanWriter
from sgmos_tools.io.source import Scan
from sgmos_tools.pipelines.preprocess import preprocess_input
from sgmos_tools.sensors.guess import guess_sensor, sensor_evidence

runner = CliRunner()


def _log(path: Path, n: int = 4, *, duplicate: bool = False) -> tuple[list[Scan], np.ndarray]:
    scans, poses = synthetic_scans(n), moving_poses(n)
    w = BagScanWriter(path, profile="ros2") if path.suffix != ".mcap" else McapScanWriter(path)
    with w:
        for s, p in zip(scans, poses, strict=True):
            w.write(s, p)
        if duplicate:
            w.write(scans[-1])
    return scans, poses


@pytest.mark.parametrize("profile,name", [("ros1", "drive.bag"), ("ros2", "drive_bag")])
def test_preprocess_bag_with_tf_written_by_bag_scan_writer(tmp_path: Path, profile: str, name: str) -> None:
    """BagScanWriter writes /tf to both bag kinds (ROS 1 lacked tf2_msgs); the store says its poses came from tf."""
    from sgmos_tools.io.ros.messages import TF_MESSAGE, tf_message

    scans, poses = synthetic_scans(4), moving_poses(4)
    with BagScanWriter(tmp_path / name, profile=profile) as w:
        for s, P in zip(scans, poses, strict=True):
            w.write_message("/tf", TF_MESSAGE, tf_message(P, s.stamp, "map", "lidar", profile), s.stamp)
            w.write(s)
    [res] = preprocess_input(tmp_path / name, tmp_path / "S", sensor="vlp16", poses_topic="/tf")
    assert res.poses_source == "tf (/tf)" and res.store.manifest["poses_source"] == "tf (/tf)"
    np.testing.assert_allclose(res.store.poses, invert(poses[0]) @ poses, atol=1e-6)


@pytest.mark.parametrize("name", ["drive.mcap", "drive_bag"])
def test_preprocess_log_into_a_store(tmp_path: Path, name: str) -> None:
    scans, poses = _log(tmp_path / name, duplicate=True)
    [res] = preprocess_input(tmp_path / name, tmp_path / "S", sensor="vlp16", poses_topic="/pose")
    store = res.store
    assert len(store) == 4 and store.has_labels and store.has_point_times
    assert res.poses_source == "pose (/pose)" and store.manifest["poses_source"] == "pose (/pose)"
    assert store.manifest["deskew"]["scans"] == 4  # per-point times + log poses: deskewed, raw points kept
    for i, s in enumerate(scans):
        np.testing.assert_array_equal(store.raw_points(i), s.points)
        np.testing.assert_array_equal(store.labels(i), s.labels)
        np.testing.assert_allclose(store.point_times(i), s.point_times, atol=1e-7)
        assert store.range_image(i).shape == (5, 16, 1024)
    np.testing.assert_allclose(store.poses, invert(poses[0]) @ poses, atol=1e-6)
    np.testing.assert_allclose(store.times, [s.stamp for s in scans], atol=1e-6)
    assert any("duplicate" in w for w in res.warnings)
    assert not any("beam" in w or "intensity" in w for w in res.warnings)  # a 16-beam 0..1 log fits vlp16
    # a second run resumes
    [again] = preprocess_input(tmp_path / name, tmp_path / "S", sensor="vlp16", poses_topic="/pose")
    assert again.skipped == 4


def test_preprocess_warns_when_the_sensor_does_not_fit(tmp_path: Path) -> None:
    _log(tmp_path / "drive.mcap")
    [res] = preprocess_input(tmp_path / "drive.mcap", tmp_path / "S", sensor="hdl64-512", poses_topic="/pose")
    assert any("16-beam LiDAR" in w and "64 rows" in w and "--sensor vlp16" in w for w in res.warnings)


def test_preprocess_log_with_kiss_icp(tmp_path: Path, kitti_seq: Path) -> None:
    """Real KITTI scans through an MCAP log, poses from KISS-ICP (the default without --poses-topic)."""
    path = tmp_path / "kitti.mcap"
    files = sorted((kitti_seq / "velodyne").glob("*.bin"))[:3]
    with McapScanWriter(path) as w:
        for i, f in enumerate(files):
            w.write(Scan(f.stem, read_bin(f), T0 + 0.1 * i))
    [res] = preprocess_input(path, tmp_path / "S", sensor="hdl64-512")
    assert res.poses_source == "kiss-icp" and len(res.store) == 3 and not res.store.has_labels
    step = np.linalg.norm(res.store.poses[2, :3, 3] - res.store.poses[1, :3, 3])
    # measured 0.7344 m in two runs (KISS-ICP is deterministic here); the ground truth is 0.860 m: on its first
    # three scans KISS-ICP's step comes out 15 % short (0.690-0.743 m over the six scans). The band is that spread.
    assert step == pytest.approx(0.734, abs=0.05)
    assert not any("beam" in w for w in res.warnings)


def test_cli_info_and_preprocess_on_a_log(tmp_path: Path) -> None:
    path = tmp_path / "drive.mcap"
    _log(path)
    r = runner.invoke(app, ["info", str(path), "--json"])
    assert r.exit_code == 0, r.output
    info = json.loads(r.output)
    assert {t["topic"]: t["messages"] for t in info["topics"]} == {"/points": 4, "/pose": 4}
    assert info["duration_s"] == pytest.approx(0.3, abs=1e-6)
    assert info["sensor_guess"]["beams"] == 16 and info["sensor_guess"]["preset"] == "vlp16"
    r = runner.invoke(app, ["info", str(path)])
    assert r.exit_code == 0 and "/points" in r.output and "sensor_msgs/msg/PointCloud2" in r.output
    r = runner.invoke(app, ["preprocess", str(path), "--topic", "/nope", "--out", str(tmp_path / "S"), "-q"])
    assert r.exit_code == 2 and "has no topic '/nope'" in r.output and "Traceback" not in r.output
    args = ["preprocess", str(path), "--out", str(tmp_path / "S"), "--sensor", "vlp16", "--poses-topic", "/pose"]
    r = runner.invoke(app, [*args, "-q", "--time", "log", "--frames", "1:3"])
    assert r.exit_code == 0, r.output
    from sgmos_tools.store import open_store

    store = open_store(tmp_path / "S")
    assert store.names == ["000001", "000002"] and store.manifest["params"]["source"]["time_source"] == "log"


@pytest.mark.parametrize(
    ("beams", "fov", "preset"),
    [
        (16, (-15, 15), "vlp16"),
        (32, (-25, 15), "vlp32"),
        (64, (-22.5, 22.5), "os1-64"),
        (128, (-22.5, 22.5), "os1-128"),
    ],
)
def test_guess_sensor_from_elevations(beams: int, fov: tuple[float, float], preset: str) -> None:
    pts, _ring, _ = spinning_cloud(beams, 720, fov)
    rng = np.random.default_rng(beams)
    pts = pts[rng.random(pts.shape[0]) < 0.8]  # missing returns
    assert guess_sensor(pts) == (beams, preset)
    assert sensor_evidence(pts).source == "elevation"


def test_guess_sensor_on_real_kitti(kitti_seq: Path) -> None:
    scans = [read_bin(f) for f in sorted((kitti_seq / "velodyne").glob("*.bin"))[:2]]
    assert guess_sensor(scans) == (64, "hdl64")


def test_ring_and_rows_win_over_elevations() -> None:
    pts, ring, _ = spinning_cloud(16, 90)
    ev = sensor_evidence(pts, ring=ring % 8)
    assert (ev.beams, ev.source) == (8, "ring")
    assert sensor_evidence(pts, rows=128).beams == 128


def test_raw_intensity_scale_is_reported(tmp_path: Path) -> None:
    """Ouster-like intensities (hundreds) against KITTI normalisation statistics give a warning, 0..1 does not."""
    path = tmp_path / "bright.mcap"
    scans = synthetic_scans(3, labels=False)
    for s in scans:
        s.points[:, 3] *= 800.0
    with McapScanWriter(path) as w:
        for s, p in zip(scans, moving_poses(3), strict=True):
            w.write(s, p)
    [res] = preprocess_input(path, tmp_path / "S", sensor="vlp16", poses_topic="/pose")
    assert any("intensity reaches" in w for w in res.warnings)
    np.testing.assert_array_equal(res.store.points(0)[:, 3], scans[0].points[:, 3])  # stored raw
