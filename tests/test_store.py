"""preprocess -> store: contents equal the reference projection, resume after an interruption, refusals."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from projection_reference import reference_project

from sgmos_tools import get_sensor, open_store
from sgmos_tools.errors import InputError, StoreError
from sgmos_tools.io.kitti_source import KittiSequence
from sgmos_tools.pipelines.preprocess import preprocess_input, preprocess_source

SENSOR = get_sensor("hdl64-512")


@pytest.fixture(scope="module")
def store_dataset(kitti_seq, tmp_path_factory):
    out = tmp_path_factory.mktemp("store") / "s"
    preprocess_input(kitti_seq, out, sensor=SENSOR, poses="dataset", report_drift=True, drift_uncorrected=True)
    return open_store(out)


def test_store_matches_reference(store_dataset, kitti_seq):
    store = store_dataset
    assert len(store) == 6 and store.sensor == SENSOR
    for i in range(6):
        pts = store.points(i)
        image, index, row, col = reference_project(pts, SENSOR)
        np.testing.assert_array_equal(store.range_image(i), image)
        np.testing.assert_array_equal(store.index_map(i), index)
        r, c = store.pixels(i)
        np.testing.assert_array_equal(r, row)
        np.testing.assert_array_equal(c, col)
    assert store.num_points(0) == 124668


def test_store_poses_times_manifest(store_dataset, kitti_seq):
    store = store_dataset
    src = KittiSequence(kitti_seq)
    np.testing.assert_allclose(store.poses, src.dataset_poses())
    np.testing.assert_allclose(store.times, src.times())
    m = store.manifest
    assert m["poses_source"] == "dataset" and m["version"] == 1
    assert [s["points"] for s in m["scans"]] == [124668, 124605, 124478, 124167, 123969, 123924]
    # KITTI input is referenced, not copied
    assert m["points_ref"].endswith("velodyne") and not (store.root / "points").exists()
    # drift of KISS-ICP against the dataset poses is reported when asked for (--drift --drift-uncorrected)
    assert m["drift"]["kiss_icp"]["path_length_m"] == pytest.approx(4.3, abs=0.1)
    assert "kiss_icp_uncorrected" in m["drift"]
    assert set(m["stats"]) == {"means", "stds", "pixels"}
    # only frame 0 of the shared data has a label file: ground truth needs every scan
    assert not store.has_labels and store.labels(0) is None


def test_dataset_poses_run_no_odometry(kitti_seq, tmp_path, monkeypatch):
    from sgmos_tools.ingest import odometry

    made = []
    real = odometry.KissOdometry
    monkeypatch.setattr(odometry, "KissOdometry", lambda *a, **k: made.append(k) or real(*a, **k))
    preprocess_input(kitti_seq, tmp_path / "a", sensor=SENSOR, poses="dataset", frames="0:3")
    assert made == [] and "drift" not in open_store(tmp_path / "a").manifest
    preprocess_input(kitti_seq, tmp_path / "b", sensor=SENSOR, poses="kiss-icp", frames="0:3", report_drift=True)
    # one KISS-ICP run gives the poses and the drift report; the uncorrected run only when asked for
    assert len(made) == 1 and set(open_store(tmp_path / "b").manifest["drift"]) == {"kiss_icp"}


def test_labels_copied_when_complete(kitti_seq, tmp_path):
    seq = tmp_path / "seq"
    shutil.copytree(kitti_seq, seq)
    (seq / "velodyne" / "000001.bin").unlink()
    for f in list((seq / "velodyne").glob("*.bin"))[1:]:
        f.unlink()
    store = open_store(preprocess_input(seq, tmp_path / "s", sensor=SENSOR, poses="dataset")[0].store.root)
    assert store.has_labels and store.labels(0).shape == (124668,)


class _Interrupting:
    """A source that dies after ``n`` scans, like a killed process."""

    def __init__(self, src: KittiSequence, n: int) -> None:
        self._src, self._n = src, n

    def __getattr__(self, name):
        return getattr(self._src, name)

    def __len__(self):
        return len(self._src)

    def __iter__(self):
        for i, scan in enumerate(self._src):
            if i == self._n:
                raise KeyboardInterrupt
            yield scan


def test_resume_after_interruption(kitti_seq, tmp_path):
    out = tmp_path / "s"
    src = KittiSequence(kitti_seq)
    with pytest.raises(KeyboardInterrupt):
        preprocess_source(_Interrupting(src, 3), out, SENSOR, poses="dataset")
    assert json.loads((out / "manifest.json").read_text())["complete"] is False
    with pytest.raises(StoreError, match="incomplete"):
        open_store(out)
    assert len(list((out / "range").glob("*.npy"))) == 3
    assert not list(out.rglob("*.tmp"))
    result = preprocess_source(KittiSequence(kitti_seq), out, SENSOR, poses="dataset")
    assert result.skipped == 3 and result.scans == 6
    store = open_store(out)
    image, *_ = reference_project(store.points(5), SENSOR)
    np.testing.assert_array_equal(store.range_image(5), image)


def test_resume_skips_exactly_what_resume_skip_says(kitti_seq, tmp_path, monkeypatch):
    """A resumed run asks resume_skip about every scan and redoes the ones it refuses (the hook for re-checking
    damaged files on resume): a refused scan's damaged range image is written again, the others are read back."""
    import sgmos_tools.pipelines.preprocess as pre

    out = tmp_path / "s"
    preprocess_source(KittiSequence(kitti_seq), out, SENSOR, poses="dataset")
    names = open_store(out).names
    damaged = out / "range" / f"{names[2]}.npy"
    intact = damaged.read_bytes()
    damaged.write_bytes(b"damaged")
    asked: list[str] = []

    def all_but_the_damaged(writer, name, points):
        asked.append(name)
        return name != names[2]

    monkeypatch.setattr(pre, "resume_skip", all_but_the_damaged)
    result = preprocess_source(KittiSequence(kitti_seq), out, SENSOR, poses="dataset")
    assert sorted(asked) == names and result.skipped == 5 and result.scans == 6
    assert damaged.read_bytes() == intact


def test_other_parameters_refused_unless_force(kitti_seq, tmp_path):
    out = tmp_path / "s"
    preprocess_input(kitti_seq, out, sensor=SENSOR, poses="dataset", frames="0:2")
    with pytest.raises(StoreError, match="other parameters.*--force"):
        preprocess_input(kitti_seq, out, sensor=get_sensor("vlp16"), poses="dataset", frames="0:2")
    r = preprocess_input(kitti_seq, out, sensor=get_sensor("vlp16"), poses="dataset", frames="0:2", force=True)
    assert open_store(r[0].store.root).sensor.name == "vlp16"


def test_other_format_version_refused(kitti_seq, tmp_path):
    out = tmp_path / "s"
    preprocess_input(kitti_seq, out, sensor=SENSOR, poses="dataset", frames="0:1")
    m = json.loads((out / "manifest.json").read_text())
    m["version"] = 99
    (out / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(StoreError, match="version 99"):
        open_store(out)
    with pytest.raises(StoreError, match="--force"):
        preprocess_input(kitti_seq, out, sensor=SENSOR, poses="dataset", frames="0:1")


def test_pose_file_and_kiss_icp(kitti_seq, tmp_path):
    from sgmos_tools.io.kitti import write_poses

    poses = np.tile(np.eye(4), (6, 1, 1))
    poses[:, 0, 3] = np.arange(6)
    write_poses(tmp_path / "mine.txt", poses)
    s = preprocess_input(kitti_seq, tmp_path / "a", sensor=SENSOR, poses=str(tmp_path / "mine.txt"))[0].store
    np.testing.assert_array_equal(s.poses, poses)
    k = preprocess_input(kitti_seq, tmp_path / "b", sensor=SENSOR, poses="kiss-icp", frames="0:3")[0].store
    assert k.manifest["poses_source"] == "kiss-icp"
    # KISS-ICP moves forward along x, as the car does
    assert 1.0 < k.poses[2, 0, 3] < 2.0


@pytest.mark.parametrize(
    ("setup", "match"),
    [
        ("few_poses", r"poses\.txt.*2 poses for 6 scans"),
        ("bad_bin", r"000003\.bin.*multiple of 16"),
        ("label_count", r"000000\.label.*labels but the scan has"),
        ("bad_pose_line", r"poses\.txt.*line 1"),
        ("no_velodyne", "cannot tell the input"),
    ],
)
def test_bad_input_leaves_no_store(kitti_seq, tmp_path, setup, match):
    seq = tmp_path / "seq"
    shutil.copytree(kitti_seq, seq)
    if setup == "few_poses":
        lines = (seq / "poses.txt").read_text().splitlines()[:2]
        (seq / "poses.txt").write_text("\n".join(lines) + "\n")
    elif setup == "bad_bin":
        (seq / "velodyne" / "000003.bin").write_bytes(b"\0" * 100)
    elif setup == "label_count":
        for f in (seq / "velodyne").glob("*.bin"):
            if f.stem != "000000":
                f.unlink()
        (seq / "labels" / "000000.label").write_bytes(b"\0" * 400)
    elif setup == "bad_pose_line":
        (seq / "poses.txt").write_text("not a pose\n")
    elif setup == "no_velodyne":
        shutil.rmtree(seq / "velodyne")
    out = tmp_path / "out"
    with pytest.raises(InputError, match=match):
        preprocess_input(seq, out, sensor=SENSOR, poses="dataset")
    assert not out.exists()  # checked before anything is written


def test_dataset_root_and_sequences(kitti_root, tmp_path):
    r = preprocess_input(kitti_root, tmp_path / "o", sensor=SENSOR, poses="dataset", sequences=["0"], frames="0:2")
    assert r[0].store.root == tmp_path / "o" and len(r[0].store) == 2
    with pytest.raises(InputError, match="no sequence '08'"):
        preprocess_input(kitti_root, tmp_path / "p", sensor=SENSOR, sequences=["08"])


def test_worker_threads_write_the_same_store(kitti_seq, tmp_path):
    one = preprocess_input(kitti_seq, tmp_path / "one", sensor=SENSOR, poses="dataset", workers=1)[0].store
    three = preprocess_input(kitti_seq, tmp_path / "three", sensor=SENSOR, poses="dataset", workers=3)[0].store
    assert one.names == three.names
    for i in range(len(one)):
        np.testing.assert_array_equal(one.range_image(i), three.range_image(i))
        np.testing.assert_array_equal(one.index_map(i), three.index_map(i))
    assert one.manifest["stats"] == three.manifest["stats"]
    np.testing.assert_array_equal(one.poses, three.poses)
