"""segment_geometric on a real 6-scan KITTI store: predictions format, resume, refusal of other settings."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sgmos_tools.errors import ConfigError, StoreError
from sgmos_tools.pipelines.preprocess import preprocess_input
from sgmos_tools.pipelines.segment_geometric import segment_geometric
from sgmos_tools.store.predictions import read_meta, read_prediction


@pytest.fixture(scope="module")
def kitti_store(kitti_seq: Path, tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("geo") / "store"
    (res,) = preprocess_input(kitti_seq, out, sensor="hdl64-512", poses="dataset")
    return res.store


def test_predictions_cover_every_point_in_order_and_resume(kitti_store, tmp_path):
    out = tmp_path / "pred"
    first = segment_geometric(kitti_store, out, near=3, far=0)
    assert first.scans == 6 and first.skipped == 0 and len(kitti_store.names) == 6
    assert first.total_points == sum(kitti_store.num_points(i) for i in range(6))
    labels = {n: read_prediction(out, n, expected=kitti_store.num_points(i)) for i, n in enumerate(kitti_store.names)}
    for i, n in enumerate(kitti_store.names):
        assert set(np.unique(labels[n])) <= {9, 251}
        prob = np.load(out / f"{n}.prob.npy")
        assert prob.shape == (kitti_store.num_points(i),)
        assert ((prob >= 0) & (prob <= 1)).all()
    assert read_meta(out)["method"] == "geometric"

    (out / "000003.label").unlink()
    again = segment_geometric(kitti_store, out, near=3, far=0)
    assert again.skipped == 5
    assert again.moving_points == first.moving_points
    np.testing.assert_array_equal(read_prediction(out, "000003"), labels["000003"])


def test_labels_follow_the_points_when_a_scan_is_shuffled(kitti_seq, kitti_store, tmp_path):
    """The six real scans with every scan's points shuffled: each point keeps its label and probability."""
    import shutil

    from sgmos_tools.io.kitti import read_bin, write_bin

    seq = tmp_path / "shuffled" / "sequences" / "00"
    (seq / "velodyne").mkdir(parents=True)
    for f in ("calib.txt", "poses.txt", "times.txt"):
        shutil.copy(kitti_seq / f, seq / f)
    perms = []
    for i in range(6):
        pts = read_bin(kitti_seq / "velodyne" / f"{i:06d}.bin")
        perms.append(np.random.default_rng(i).permutation(len(pts)))
        write_bin(seq / "velodyne" / f"{i:06d}.bin", pts[perms[-1]])
    (res,) = preprocess_input(seq, tmp_path / "store", sensor="hdl64-512", poses="dataset")
    a = segment_geometric(kitti_store, tmp_path / "a", near=3, far=0)
    b = segment_geometric(res.store, tmp_path / "b", near=3, far=0)
    assert a.scans == b.scans == 6 and a.moving_points == b.moving_points > 0
    order_shows = 0
    for i, n in enumerate(kitti_store.names):
        want = read_prediction(tmp_path / "a", n)
        order_shows += not np.array_equal(want[perms[i]], want)  # scans with moving and static points
        np.testing.assert_array_equal(read_prediction(tmp_path / "b", n), want[perms[i]])
        prob = np.load(tmp_path / "a" / f"{n}.prob.npy")
        np.testing.assert_array_equal(np.load(tmp_path / "b" / f"{n}.prob.npy"), prob[perms[i]])
    assert order_shows >= 5  # measured: scans 0-4 hold moving points, scan 5 none


def test_other_settings_refused_unless_forced(kitti_store, tmp_path):
    out = tmp_path / "pred"
    segment_geometric(kitti_store, out, near=2, far=0)
    with pytest.raises(StoreError, match="other settings"):
        segment_geometric(kitti_store, out, near=3, far=0)
    forced = segment_geometric(kitti_store, out, near=3, far=0, force=True)
    assert forced.skipped == 0
    with pytest.raises(ConfigError, match="unknown geometric parameter"):
        segment_geometric(kitti_store, out, neighbours=3)


def test_default_output_is_the_store_predictions(kitti_store):
    res = segment_geometric(kitti_store, near=2, far=0, force=True)
    assert res.out_dir == kitti_store.predictions_dir
    assert (kitti_store.predictions_dir / "000000.label").is_file()


def test_labels_do_not_depend_on_processing_order(kitti_store):
    """Pairs are refined one way round only, so a resumed run labels a scan exactly as a full run does."""
    from sgmos_tools.detect import GeometricDetector, GeometricParams

    p = GeometricParams(near=3, far=0)
    full = GeometricDetector(kitti_store, p)
    in_order = [full.detect(t) for t in range(len(kitti_store))]
    alone = GeometricDetector(kitti_store, p).detect(3)
    np.testing.assert_array_equal(alone.mos, in_order[3].mos)
    np.testing.assert_array_equal(alone.prob, in_order[3].prob)
