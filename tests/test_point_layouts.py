"""Driver-style point fields (Velodyne, Ouster, Hesai): the simulator's MCAP writes them, preprocess reads them back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sgmos_tools import get_sensor
from sgmos_tools.io.logs.mcap import McapBackend, McapScanWriter
from sgmos_tools.io.ros.point_layouts import LOG_EPOCH_S, driver_ring, layout_of, ring_order, ring_to_laser
from sgmos_tools.io.source import Scan
from sgmos_tools.pipelines.preprocess import preprocess_input
from sgmos_tools.projection import project
from sgmos_tools.sensors import sensor_vendor
from sgmos_tools.sim import Simulator, build_scene
from sgmos_tools.sim.lidar import Noise
from sgmos_tools.sim.writer import mcap_layout, write_sequence

LAYOUT_SENSORS = {"velodyne": "vlp16-beams", "ouster": "os1-64-beams", "hesai": "pandar40p-beams"}


@pytest.fixture(scope="module")
def scene():
    return build_scene(4, duration=0.3)


def test_vlp16_rings_count_from_the_lowest_beam_as_the_ros_driver_numbers_them():
    """ros-drivers/velodyne numbers rings by elevation from the lowest; laser ids per the VLP-16 manual."""
    t = get_sensor("vlp16-beams").beams
    # manual: laser 0 at -15 deg (lowest, ring 0), laser 1 at +1 deg (9th from the bottom, ring 8), 15 at +15 deg
    assert ring_to_laser(np.array([0, 8, 15]), "ascending", t).tolist() == [0, 1, 15]
    assert ring_to_laser(np.array([0, 8, 15]), "laser", t).tolist() == [0, 8, 15]
    assert ring_to_laser(np.array([0, 15]), "row", t).tolist() == [15, 0]  # row 0: +15 deg, laser 15
    bad = ring_to_laser(np.array([-1, 16, np.nan, 2.5, np.inf]), "ascending", t)
    assert bad.tolist() == [-1] * 5  # not a ring of the table: the projection falls back to the nearest beam


def test_layouts_are_told_apart_by_their_fields():
    assert layout_of({"x": "f4", "ring": "u2", "time": "f4"}) == "velodyne"
    assert layout_of({"x": "f4", "t": "u4", "ring": "u2", "reflectivity": "u2"}) == "ouster"
    assert layout_of({"x": "f4", "timestamp": "f8", "ring": "u2"}) == "hesai"
    assert layout_of({"x": "f4", "t": "f4", "label": "u4"}) == "generic"
    assert ring_order({"x": "f4", "ring": "u2"}) == "laser"  # unknown layout: ring is the laser id, as before
    assert [sensor_vendor(get_sensor(n)) for n in ("vls128-beams", "os0-128-beams", "pandar40p-beams", "hdl64")] == [
        "velodyne",
        "ouster",
        "hesai",
        None,
    ]
    assert mcap_layout(get_sensor("hdl64-512")) == "generic" and mcap_layout(get_sensor("os1-128-beams")) == "ouster"


def _tilt_up(points: np.ndarray, rows: np.ndarray, elevation: tuple[float, ...]) -> np.ndarray:
    """The points turned up about the sensor by 0.7 of the gap from their beam to the beam above."""
    el = np.radians(np.asarray(elevation))
    gap = np.where(rows > 0, el[np.maximum(rows - 1, 0)] - el[rows], el[0] - el[1])
    p = points.astype(np.float64)
    r, rho = np.linalg.norm(p[:, :3], axis=1), np.hypot(p[:, 0], p[:, 1])
    e, yaw = np.arctan2(p[:, 2], rho) + 0.7 * gap, np.arctan2(p[:, 1], p[:, 0])
    out = np.stack([r * np.cos(e) * np.cos(yaw), r * np.cos(e) * np.sin(yaw), r * np.sin(e), p[:, 3]], axis=1)
    return out.astype(np.float32)


@pytest.mark.parametrize("layout", sorted(LAYOUT_SENSORS))
def test_driver_fields_round_trip_times_and_ring_rows(scene, tmp_path: Path, layout: str):
    """Write a rolling-shutter scan pair in the driver's layout -> preprocess: times from the first firing, and
    every point in the row of the beam that fired it. The points are tilted up by 0.7 of the gap to the beam
    above first, so the nearest beam is the wrong one for most of them and only the ring can give the row."""
    name = LAYOUT_SENSORS[layout]
    sensor = get_sensor(name)
    sim = Simulator(scene, name, noise=Noise.off())
    frames = [sim.render_frame(i) for i in range(2)]
    log = tmp_path / "drive.mcap"
    with McapScanWriter(log, layout=layout) as w:
        for i, f in enumerate(frames):
            ring = driver_ring(layout, f.ray % sensor.H, sensor.beams)
            lifted = _tilt_up(f.points, f.ray % sensor.H, sensor.beams.elevation)
            w.write(Scan(f"{i:06d}", lifted, LOG_EPOCH_S + f.stamp, point_times=f.point_times, ring=ring), f.pose)
    (res,) = preprocess_input(log, tmp_path / "store", sensor=name, poses_topic="/pose", workers=1)
    store = res.store
    assert store.manifest["deskew"]["scans"] == 2
    off_beam = 0.0
    for i, f in enumerate(frames):
        times = store.point_times(i)
        np.testing.assert_allclose(times, f.point_times - f.point_times.min(), atol=2e-6)
        row, _col = store.pixels(i)
        ok = row >= 0  # a deskewed point moved past the range limits has no pixel (2 of 58k on Ouster)
        assert ok.mean() > 0.999
        np.testing.assert_array_equal(row[ok], (f.ray % sensor.H)[ok])  # the fired beam's row, from the ring
        off_beam += float(np.mean(project(store.points(i), sensor).row[ok] != row[ok])) / 2
    assert off_beam > 0.85  # measured 0.90-0.94: without the ring nearly every point would change rows


def test_simulated_mcap_writes_the_sensors_driver_fields(tmp_path: Path):
    """`simulate --format mcap` with an Ouster table writes ouster-ros fields, stamped at the first firing."""
    res = write_sequence(tmp_path / "sim", frames=1, sensor="os1-64-beams", seed=2, fmt="mcap")
    backend = McapBackend(Path(res["mcap"]))
    (item,) = [m for m in backend.messages({"/points"})]
    msg = backend.decode(item[3], item[4])
    fields = {f.name: f.datatype for f in msg.fields}
    assert fields == {"x": 7, "y": 7, "z": 7, "intensity": 7, "t": 6, "reflectivity": 4, "ring": 4, "range": 6,
                      "label": 6}  # fmt: skip
    stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    assert stamp == pytest.approx(LOG_EPOCH_S - 0.05, abs=1e-6)  # scan 0's first column fires half a turn early


def test_rings_numbered_another_way_are_ignored_with_a_warning(scene, tmp_path: Path):
    """Velodyne fields whose ring counts rows top-down (not the ROS driver's bottom-up): mirrored rows would
    follow, so preprocess warns and takes the rows from the nearest beam instead."""
    sensor = get_sensor("vlp16-beams")
    sim = Simulator(scene, "vlp16-beams", noise=Noise.off())
    frames = [sim.render_frame(i) for i in range(2)]
    log = tmp_path / "drive.mcap"
    with McapScanWriter(log, layout="velodyne") as w:
        for i, f in enumerate(frames):
            wrong = driver_ring("ouster", f.ray % sensor.H, sensor.beams)
            w.write(Scan(f"{i:06d}", f.points, LOG_EPOCH_S + f.stamp, point_times=f.point_times, ring=wrong), f.pose)
    (res,) = preprocess_input(log, tmp_path / "store", sensor="vlp16-beams", poses_topic="/pose", workers=1)
    assert any("ring field of 2 scans" in w and "nearest beam" in w for w in res.warnings), res.warnings
    for i, f in enumerate(frames):
        row, _col = res.store.pixels(i)
        ok = row >= 0
        assert ok.mean() > 0.999 and np.array_equal(row[ok], (f.ray % sensor.H)[ok])
