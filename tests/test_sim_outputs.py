"""Simulated sequences on disk: same seed same bytes, exact pose round trip, MCAP round trip, dense preprocessing."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from sgmos_tools.io.kitti import calib_tr, camera_to_lidar, read_bin, read_calib, read_label, read_poses, read_times
from sgmos_tools.sim import Simulator, build_scene, make_sequence
from sgmos_tools.sim.writer import write_sequence

SENSOR = "hdl64-512"
FRAMES = 6


def _digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*"))
            if p.is_file()}  # fmt: skip


@pytest.fixture(scope="module")
def both(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sim")
    write_sequence(out, frames=FRAMES, sensor=SENSOR, seed=0, fmt="both")
    return out


@pytest.fixture(scope="module")
def sim() -> Simulator:
    return Simulator(build_scene(0, duration=FRAMES / 10), SENSOR)


def test_same_seed_gives_the_same_bytes_and_another_seed_does_not(both, tmp_path):
    again = tmp_path / "again"
    write_sequence(again, frames=FRAMES, sensor=SENSOR, seed=0, fmt="both")
    a, b = _digest(both), _digest(again)
    assert a == b and len(a) == 2 * FRAMES + 5  # scans, labels, poses, calib, times, sim.json, sim.mcap
    other = make_sequence(tmp_path / "other", frames=2, sensor=SENSOR, seed=1)
    assert (other / "velodyne" / "000001.bin").read_bytes() != (both / "sequences/00/velodyne/000001.bin").read_bytes()


def test_kitti_files_hold_the_simulated_scans(both, sim):
    seq = both / "sequences" / "00"
    for i in (0, FRAMES - 1):
        points, labels, _ = sim.render(i)
        np.testing.assert_array_equal(read_bin(seq / "velodyne" / f"{i:06d}.bin"), points)
        np.testing.assert_array_equal(read_label(seq / "labels" / f"{i:06d}.label", points.shape[0]), labels)
    np.testing.assert_allclose(read_times(seq / "times.txt"), np.arange(FRAMES) * 0.1, atol=1e-12)


def test_poses_round_trip_through_poses_txt_and_calib_txt(both, sim):
    seq = both / "sequences" / "00"
    tr = calib_tr(read_calib(seq / "calib.txt"))
    lidar = camera_to_lidar(read_poses(seq / "poses.txt"), tr)
    truth = np.stack([sim.pose(i) for i in range(FRAMES)])
    assert np.abs(lidar - truth).max() < 1e-9
    np.testing.assert_array_equal(truth[0], np.eye(4))
    assert np.linalg.norm(truth[-1][:3, 3]) > 1.0  # the ego moved
    # and the KITTI reader of the project agrees
    from sgmos_tools.io.kitti_source import KittiSequence

    assert np.abs(KittiSequence(seq).dataset_poses() - truth).max() < 1e-9


def _cloud_array(msg) -> np.ndarray:
    types = {7: "<f4", 6: "<u4"}  # PointField FLOAT32, UINT32
    dtype = np.dtype({"names": [f.name for f in msg.fields], "formats": [types[f.datatype] for f in msg.fields],
                      "offsets": [f.offset for f in msg.fields], "itemsize": msg.point_step})  # fmt: skip
    return np.frombuffer(bytes(msg.data), dtype=dtype, count=msg.width * msg.height)


def test_mcap_log_round_trips_through_the_mcap_library(both, sim):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    clouds, poses = [], []
    with (both / "sim.mcap").open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        topics = {c.topic: s.name for c, s in ((c, reader.get_summary().schemas[c.schema_id])
                                                for c in reader.get_summary().channels.values())}  # fmt: skip
        assert topics == {"/points": "sensor_msgs/msg/PointCloud2", "/pose": "geometry_msgs/msg/PoseStamped"}
        for _schema, channel, message, msg in reader.iter_decoded_messages():
            if channel.topic == "/points":
                clouds.append((message.log_time, msg))
            else:
                poses.append(msg)
    assert len(clouds) == len(poses) == FRAMES
    for i, (log_time, msg) in enumerate(clouds):
        points, labels, pose = sim.render(i)
        arr = _cloud_array(msg)
        assert msg.header.frame_id == "lidar" and log_time == round(i * 0.1 * 1e9)
        np.testing.assert_array_equal(np.stack([arr[k] for k in ("x", "y", "z", "intensity")], axis=1), points)
        np.testing.assert_array_equal(arr["label"], labels)
        p = poses[i].pose
        q = np.array([p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z])
        w, x, y, z = q
        R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                      [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                      [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])  # fmt: skip
        np.testing.assert_allclose(R, pose[:3, :3], atol=1e-9)
        np.testing.assert_allclose([p.position.x, p.position.y, p.position.z], pose[:3, 3], atol=1e-9)


def test_preprocess_of_a_simulated_sequence_gives_dense_range_images(both, tmp_path, sim):
    from sgmos_tools.pipelines.preprocess import preprocess_input
    from sgmos_tools.store import SequenceStore

    (result,) = preprocess_input(both / "sequences" / "00", tmp_path / "store", sensor=SENSOR, poses="dataset")
    store = SequenceStore(result.store.root)
    assert len(store) == FRAMES and store.has_labels
    fill = np.mean([(store.range_image(i)[0] > 0).mean() for i in range(FRAMES)])
    assert fill > 0.9, fill  # measured: about 0.96 (only sky and dropouts stay empty)
    truth = np.stack([sim.pose(i) for i in range(FRAMES)])
    assert np.abs(store.poses - truth).max() < 1e-9
    # every point won its own pixel: one ray per pixel, no collisions
    assert all((store.index_map(i) >= 0).sum() == store.num_points(i) for i in range(FRAMES))


def test_resume_and_parameter_change(tmp_path):
    out = tmp_path / "r"
    s1 = write_sequence(out, frames=2, sensor=SENSOR, seed=0)
    s2 = write_sequence(out, frames=2, sensor=SENSOR, seed=0)
    assert s1["skipped"] == 0 and s2["skipped"] == 2
    from sgmos_tools.errors import ConfigError

    with pytest.raises(ConfigError, match="other parameters"):
        write_sequence(out, frames=2, sensor=SENSOR, seed=5)
    assert write_sequence(out, frames=2, sensor=SENSOR, seed=5, force=True)["skipped"] == 0


def test_an_interrupted_run_resumes_with_the_same_bytes(tmp_path):
    def stop_after_two(i: int) -> None:
        if i == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_sequence(tmp_path / "a", frames=4, sensor=SENSOR, seed=0, on_frame=stop_after_two)
    assert not (tmp_path / "a/sequences/00/poses.txt").exists()
    assert write_sequence(tmp_path / "a", frames=4, sensor=SENSOR, seed=0)["skipped"] == 2
    write_sequence(tmp_path / "b", frames=4, sensor=SENSOR, seed=0)
    assert _digest(tmp_path / "a") == _digest(tmp_path / "b")


def test_cli_simulate_writes_a_sequence_and_rejects_bad_options(tmp_path):
    from sgmos_tools.cli.main import app

    runner = CliRunner()
    res = runner.invoke(app, ["simulate", str(tmp_path / "c"), "--frames", "2", "--sensor", SENSOR, "-q"])
    assert res.exit_code == 0, res.output
    assert len(list((tmp_path / "c/sequences/00/velodyne").glob("*.bin"))) == 2
    res = runner.invoke(app, ["simulate", str(tmp_path / "d"), "--frames", "2", "--format", "ply"])
    assert res.exit_code == 2 and "kitti, mcap or both" in res.output and "Traceback" not in res.output
    res = runner.invoke(app, ["simulate", str(tmp_path / "e"), "--frames", "2", "--sensor", "nosuch"])
    assert res.exit_code == 2 and "unknown sensor" in res.output


def test_mcap_with_sweep_motion_carries_per_point_times(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = tmp_path / "sweep"
    write_sequence(out, frames=2, sensor=SENSOR, seed=0, fmt="mcap", sweep_motion=True)
    assert not (out / "sequences").exists()
    sim = Simulator(build_scene(0, duration=0.2), SENSOR, sweep_motion=True)
    with (out / "sim.mcap").open("rb") as f:
        msgs = [m for _s, c, _m, m in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()
                if c.topic == "/points"]  # fmt: skip
    assert len(msgs) == 2  # one cloud per frame, so the loop below cannot pass on an empty log
    for i, msg in enumerate(msgs):
        arr = _cloud_array(msg)
        frame = sim.render_frame(i)
        assert [f.name for f in msg.fields] == ["x", "y", "z", "intensity", "t", "label"]
        np.testing.assert_array_equal(arr["t"], frame.point_times.astype(np.float32))
        np.testing.assert_array_equal(arr["label"], frame.labels)


def test_a_simulated_log_alone_declares_the_sensor_that_fired_it(tmp_path):
    # `simulate --format mcap` writes no KITTI folder; its sim.json beside the log names the beam table, so a
    # user's `run drive.mcap` (no --sensor) projects with it instead of the hdl64 default
    from sgmos_tools.pipelines.preprocess import preprocess_input
    from sgmos_tools.sensors import get_sensor
    from sgmos_tools.sensors.declared import data_sensor

    out = tmp_path / "log"
    write_sequence(out, frames=2, sensor="os1-64-beams", seed=1, fmt="mcap")
    declared = data_sensor(out / "sim.mcap")
    assert declared is not None and declared[1] == out / "sim.json"
    table = get_sensor("os1-64-beams")
    assert (declared[0].H, declared[0].W, declared[0].beams) == (table.H, table.W, table.beams)
    (res,) = preprocess_input(out / "sim.mcap", tmp_path / "store", poses_topic="/pose", workers=1)
    assert (res.store.sensor.H, res.store.sensor.W) == (table.H, table.W)
