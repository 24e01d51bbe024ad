"""`export`: every field and topic read back by independent readers (the mcap library with mcap-ros2-support's
decoder, rosbags' AnyReader), the PointCloud2 bytes unpacked here from the message's own field table with numpy
(not with sgmos_tools' decoder), and poses compared through a quaternion -> matrix formula written here (Rodrigues)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from map_fixtures import make_store
from typer.testing import CliRunner

from sgmos_tools.cli.main import app
from sgmos_tools.labels import MOS_MOVING, PRED_MOVING, to_mos
from sgmos_tools.mapping.cloud_io import read_cloud
from sgmos_tools.pipelines.build_map import build_map
from sgmos_tools.pipelines.export import export_store
from sgmos_tools.store.predictions import prepare_predictions_dir, write_prediction

NP_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}  # sensor_msgs/PointField


def unpack(msg) -> dict[str, np.ndarray]:
    """Columns of a PointCloud2 from its field table (little-endian, height 1, as export writes)."""
    assert not msg.is_bigendian and msg.height == 1
    dt = np.dtype(
        {
            "names": [f.name for f in msg.fields],
            "formats": ["<" + NP_TYPES[f.datatype] for f in msg.fields],
            "offsets": [f.offset for f in msg.fields],
            "itemsize": msg.point_step,
        }
    )
    arr = np.frombuffer(bytes(msg.data), dtype=dt, count=msg.width)
    return {name: arr[name] for name in dt.names}


def rodrigues(x: float, y: float, z: float, w: float) -> np.ndarray:
    """Rotation of a unit quaternion through its axis and angle (independent of the library's formula)."""
    v = np.array([x, y, z])
    s = np.linalg.norm(v)
    if s < 1e-15:
        return np.eye(3)
    angle, axis = 2 * np.arctan2(s, w), v / s
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def stamp_s(stamp) -> float:
    sec = getattr(stamp, "sec", None)
    return (stamp.sec + stamp.nanosec * 1e-9) if sec is not None else stamp.secs + stamp.nsecs * 1e-9


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """DIR/store with ground truth, predictions (moving = the ground truth's, flipped on 30 points a scan) with
    probabilities, and DIR/map.ply built from them, as `run` leaves it."""
    root = tmp_path_factory.mktemp("export")
    store = make_store(root / "store", n_scans=5)
    prepare_predictions_dir(store.predictions_dir, {"method": "test"})
    rng = np.random.default_rng(3)
    for i in range(len(store)):
        mos = to_mos(store.labels(i))
        flip = rng.choice(mos.size, 30, replace=False)
        mos[flip] = np.where(mos[flip] == MOS_MOVING, 1, MOS_MOVING)
        write_prediction(store.predictions_dir, store.names[i], mos, rng.uniform(0, 1, mos.size))
    build_map(store, root / "map.ply", labels="predictions", voxel=0.2)
    return root


def _expected(run_dir: Path, i: int) -> dict[str, np.ndarray]:
    from sgmos_tools.store import open_store

    store = open_store(run_dir / "store")
    name = store.names[i]
    pred = np.fromfile(store.predictions_dir / f"{name}.label", dtype="<u4")
    return {
        "points": store.points(i),
        "moving": (pred & 0xFFFF) == PRED_MOVING,
        "prob": np.load(store.predictions_dir / f"{name}.prob.npy").astype(np.float32),
        "label": np.fromfile(store.root / "labels" / f"{name}.label", dtype="<u4"),
        "pose": store.pose(i),
        "time": store.times[i],
    }


def _check_cloud(cols: dict[str, np.ndarray], exp: dict[str, np.ndarray], mask: np.ndarray | None = None) -> None:
    m = np.ones(exp["points"].shape[0], bool) if mask is None else mask
    assert list(cols) == ["x", "y", "z", "intensity", "moving", "moving_prob", "label"]
    for k, name in enumerate(["x", "y", "z", "intensity"]):
        np.testing.assert_array_equal(cols[name], exp["points"][m, k])
    np.testing.assert_array_equal(cols["moving"], exp["moving"][m].astype(np.uint8))
    np.testing.assert_array_equal(cols["moving_prob"], exp["prob"][m])
    np.testing.assert_array_equal(cols["label"], exp["label"][m])


def _check_tf(tf, exp: dict[str, np.ndarray]) -> None:
    (t,) = tf.transforms
    assert (t.header.frame_id, t.child_frame_id) == ("map", "lidar")
    r, tr = t.transform.rotation, t.transform.translation
    np.testing.assert_allclose(rodrigues(r.x, r.y, r.z, r.w), exp["pose"][:3, :3], atol=1e-12)
    np.testing.assert_allclose([tr.x, tr.y, tr.z], exp["pose"][:3, 3], atol=1e-12)
    assert stamp_s(t.header.stamp) == pytest.approx(exp["time"], abs=1e-9)


def _check_messages(run_dir: Path, msgs: list[tuple[str, object]]) -> None:
    """Every scan's /tf, /points, /points_moving; one /path and one /map; in that order per scan."""
    topics = [t for t, _ in msgs]
    assert topics[:2] == ["/path", "/map"]
    assert topics[2:] == ["/tf", "/points", "/points_moving"] * 5
    path, map_msg = msgs[0][1], msgs[1][1]
    assert len(path.poses) == 5
    for i, ps in enumerate(path.poses):
        exp = _expected(run_dir, i)
        np.testing.assert_allclose([ps.pose.position.x, ps.pose.position.y, ps.pose.position.z], exp["pose"][:3, 3])
        o = ps.pose.orientation
        np.testing.assert_allclose(rodrigues(o.x, o.y, o.z, o.w), exp["pose"][:3, :3], atol=1e-12)
    map_xyz, map_i = read_cloud(run_dir / "map.ply")
    mc = unpack(map_msg)
    assert map_msg.header.frame_id == "map"
    np.testing.assert_array_equal(np.column_stack([mc["x"], mc["y"], mc["z"]]), map_xyz.astype(np.float32))
    np.testing.assert_array_equal(mc["intensity"], map_i.astype(np.float32))
    for i in range(5):
        exp = _expected(run_dir, i)
        tf, pts, mov = (m for _, m in msgs[2 + 3 * i : 5 + 3 * i])
        _check_tf(tf, exp)
        assert pts.header.frame_id == "lidar" and stamp_s(pts.header.stamp) == pytest.approx(exp["time"], abs=1e-9)
        _check_cloud(unpack(pts), exp)
        _check_cloud(unpack(mov), exp, exp["moving"])
        assert 0 < mov.width < pts.width


def test_mcap_every_message_decodes_with_mcap_reader_and_fields_match(run_dir: Path, tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = tmp_path / "drive.mcap"
    r = export_store(run_dir / "store", out)
    assert r.map == run_dir / "map.ply" and r.fields == ["x", "y", "z", "intensity", "moving", "moving_prob", "label"]
    with out.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        msgs = [(ch.topic, m) for _, ch, _, m in reader.iter_decoded_messages(log_time_order=False)]
    types = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
    assert types == {
        "/points": "sensor_msgs/msg/PointCloud2",
        "/points_moving": "sensor_msgs/msg/PointCloud2",
        "/tf": "tf2_msgs/msg/TFMessage",
        "/path": "nav_msgs/msg/Path",
        "/map": "sensor_msgs/msg/PointCloud2",
    }
    latched = {
        ch.topic for ch in summary.channels.values() if "durability: 1" in ch.metadata.get("offered_qos_profiles", "")
    }
    assert latched == {"/map", "/path"}
    assert len(msgs) == summary.statistics.message_count == 2 + 3 * 5
    _check_messages(run_dir, msgs)


def test_layout_colours_the_3d_panel_by_moving(run_dir: Path, tmp_path: Path) -> None:
    r = export_store(run_dir / "store", tmp_path / "drive.mcap")
    assert r.layout == tmp_path / "drive.mcap.foxglove.json"
    layout = json.loads(r.layout.read_text())
    (panel_id,) = layout["configById"]
    assert panel_id.startswith("3D!") and layout["layout"] == panel_id
    topics = layout["configById"][panel_id]["topics"]
    points = topics["/points"]
    assert (points["colorMode"], points["colorField"], points["minValue"], points["maxValue"]) == (
        "gradient",
        "moving",
        0,
        1,
    )
    assert points["gradient"][0] != points["gradient"][1] and points["visible"]
    assert set(topics) == {"/points", "/points_moving", "/map", "/path"}
    assert layout["configById"][panel_id]["followTf"] == "lidar"


@pytest.mark.parametrize("fmt,name", [("ros2-bag", "drive_bag"), ("ros1-bag", "drive.bag")])
def test_bags_open_with_rosbags_and_fields_match(run_dir: Path, tmp_path: Path, fmt: str, name: str) -> None:
    from rosbags.highlevel import AnyReader

    out = tmp_path / name
    export_store(run_dir / "store", out, fmt=fmt)
    with AnyReader([out]) as reader:
        msgs = [(c.topic, reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages()]
        conns = {c.topic: c for c in reader.connections}
    assert conns["/tf"].msgtype == "tf2_msgs/msg/TFMessage"
    if fmt == "ros1-bag":
        assert conns["/tf"].digest == "94810edda583a504dfda3829e70d7eec"  # ROS 1's md5 of tf2_msgs/TFMessage
        assert {t for t, c in conns.items() if c.ext.latching} == {"/map", "/path"}
    else:
        assert {t for t, c in conns.items() if any(q.durability.value == 1 for q in c.ext.offered_qos_profiles)} == {
            "/map",
            "/path",
        }
    _check_messages(run_dir, msgs)


def test_ground_truth_only_store_exports_ground_truth_moving(tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    store = make_store(tmp_path / "store", n_scans=2)
    r = export_store(store, tmp_path / "gt.mcap")
    assert r.labels == "ground-truth" and "moving_prob" not in r.fields and r.map is None and r.warnings
    with (tmp_path / "gt.mcap").open("rb") as f:
        clouds = [
            m
            for _, ch, _, m in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()
            if ch.topic == "/points"
        ]
    cols = unpack(clouds[1])
    gt = store.labels(1)
    np.testing.assert_array_equal(cols["moving"], (((gt & 0xFFFF) >= 251) & ((gt & 0xFFFF) <= 259)).astype(np.uint8))


def test_cli_export_and_one_line_errors(run_dir: Path, tmp_path: Path) -> None:
    runner = CliRunner()
    res = runner.invoke(app, ["export", str(run_dir / "store"), "--out", str(tmp_path / "a.mcap"), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["messages"]["/points"] == 5
    bad = runner.invoke(
        app, ["export", str(run_dir / "store"), "--format", "ros1-bag", "--out", str(tmp_path / "a.mcap")]
    )
    assert bad.exit_code == 2 and "a.mcap" in bad.output and "Traceback" not in bad.output
    empty = make_store(tmp_path / "nolabels", n_scans=1)
    (empty.root / "manifest.json").write_text(
        (empty.root / "manifest.json").read_text().replace('"has_labels": true', '"has_labels": false')
    )
    res = runner.invoke(app, ["export", str(empty.root), "--out", str(tmp_path / "b.mcap")])
    assert res.exit_code == 2 and "neither predictions nor ground truth" in res.output
    assert not (tmp_path / "b.mcap").exists()


def test_predictions_with_classes_export_pred_class(tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    store = make_store(tmp_path / "store", n_scans=2)
    folder = tmp_path / "semantic-preds"
    folder.mkdir()
    for i, name in enumerate(store.names):
        store.labels(i).astype("<u4").tofile(folder / f"{name}.label")  # classes 40 / 50 / 10 / 252 as predictions
    r = export_store(store, tmp_path / "c.mcap", labels=folder, no_map=True)
    assert r.fields == ["x", "y", "z", "intensity", "moving", "label", "pred_class"] and not r.warnings
    with (tmp_path / "c.mcap").open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        clouds = [m for _, ch, _, m in reader.iter_decoded_messages() if ch.topic == "/points"]
    cols = unpack(clouds[0])
    sem = store.labels(0) & 0xFFFF
    np.testing.assert_array_equal(cols["pred_class"], sem.astype(np.uint16))
    np.testing.assert_array_equal(cols["moving"], (sem == 252).astype(np.uint8))
    assert set(np.unique(cols["pred_class"])) == {40, 50, 10, 252}


def test_simulated_store_exports_and_every_message_decodes(tmp_path: Path) -> None:
    """A simulator store (ray-cast scans, exact labels): every message of the MCAP decodes with mcap's reader."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from sgmos_tools.training.simdata import simulated_store

    store = simulated_store(tmp_path / "sim", seed=0, frames=3)
    r = export_store(store, tmp_path / "sim.mcap")
    assert r.labels == "ground-truth" and r.moving_points > 0
    with (tmp_path / "sim.mcap").open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        decoded = [(ch.topic, m) for _, ch, _, m in reader.iter_decoded_messages()]
    assert [t for t, _ in decoded].count("/points") == 3 and len(decoded) == 1 + 3 * 3  # /path + 3 x (tf, 2 clouds)
    for i, (_, msg) in enumerate(m for m in decoded if m[0] == "/points"):
        cols = unpack(msg)
        np.testing.assert_array_equal(cols["label"], store.labels(i))
        np.testing.assert_array_equal(np.column_stack([cols[c] for c in "xyz"]), store.points(i)[:, :3])
