"""KITTI / SemanticKITTI file round trips and their errors."""

from __future__ import annotations

import numpy as np
import pytest

from sgmos_tools.errors import InputError
from sgmos_tools.io import kitti


def test_bin_round_trip(tmp_path, kitti_seq):
    pts = kitti.read_bin(kitti_seq / "velodyne" / "000000.bin")
    assert pts.shape == (124668, 4) and pts.dtype == np.float32
    kitti.write_bin(tmp_path / "a.bin", pts)
    assert (tmp_path / "a.bin").read_bytes() == (kitti_seq / "velodyne" / "000000.bin").read_bytes()
    np.testing.assert_array_equal(kitti.read_bin(tmp_path / "a.bin"), pts)


def test_bin_errors(tmp_path):
    (tmp_path / "bad.bin").write_bytes(b"\0" * 17)
    with pytest.raises(InputError, match=r"bad\.bin.*multiple of 16"):
        kitti.read_bin(tmp_path / "bad.bin")
    with pytest.raises(InputError, match="not found"):
        kitti.read_bin(tmp_path / "none.bin")


def test_label_round_trip_and_split(tmp_path, kitti_seq):
    lab = kitti.read_label(kitti_seq / "labels" / "000000.label", expected=124668)
    sem, inst = kitti.split_label(lab)
    assert (sem == 255).sum() == 88  # the moving motorcyclist of frame 0
    np.testing.assert_array_equal(kitti.join_label(sem, inst), lab)
    kitti.write_label(tmp_path / "x.label", lab)
    assert (tmp_path / "x.label").read_bytes() == (kitti_seq / "labels" / "000000.label").read_bytes()


def test_label_count_mismatch(tmp_path):
    kitti.write_label(tmp_path / "x.label", np.zeros(10, dtype=np.uint32))
    with pytest.raises(InputError, match=r"x\.label.*10 labels.*12 points"):
        kitti.read_label(tmp_path / "x.label", expected=12)
    (tmp_path / "odd.label").write_bytes(b"\0" * 6)
    with pytest.raises(InputError, match=r"odd\.label: size 6 bytes is not a multiple of 4 \(uint32 per point\)$"):
        kitti.read_label(tmp_path / "odd.label")


def test_poses_calib_round_trip(tmp_path, kitti_seq):
    cam = kitti.read_poses(kitti_seq / "poses.txt")
    assert cam.shape == (6, 4, 4)
    tr = kitti.calib_tr(kitti.read_calib(kitti_seq / "calib.txt"))
    lidar = kitti.camera_to_lidar(cam, tr)
    # ground truth drives about 0.86 m per frame straight ahead (LiDAR x forward)
    steps = np.diff(lidar[:, :3, 3], axis=0)
    assert np.allclose(np.linalg.norm(steps, axis=1), 0.86, atol=0.02)
    assert (steps[:, 0] > 0.8).all()
    np.testing.assert_allclose(kitti.lidar_to_camera(lidar, tr), cam, atol=1e-9)
    kitti.write_poses(tmp_path / "p.txt", lidar)
    np.testing.assert_array_equal(kitti.read_poses(tmp_path / "p.txt"), lidar)
    kitti.write_calib(tmp_path / "calib.txt", {"Tr": tr})
    np.testing.assert_array_equal(kitti.calib_tr(kitti.read_calib(tmp_path / "calib.txt")), tr)


def test_poses_errors(tmp_path):
    p = tmp_path / "poses.txt"
    p.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1\n")
    with pytest.raises(InputError, match=r"poses\.txt.*line 2.*found 11"):
        kitti.read_poses(p)
    p.write_text("1 0 0 0 0 1 0 0 0 0 1 x\n")
    with pytest.raises(InputError, match="line 1: cannot parse"):
        kitti.read_poses(p)
    c = tmp_path / "calib.txt"
    c.write_text("P0: 1 2 3\n")
    with pytest.raises(InputError, match="Tr"):
        kitti.calib_tr(kitti.read_calib(c), c)


def test_times_round_trip(tmp_path, kitti_seq):
    t = kitti.read_times(kitti_seq / "times.txt")
    assert t.shape == (6,) and t[0] == 0.0
    kitti.write_times(tmp_path / "t.txt", t)
    np.testing.assert_allclose(kitti.read_times(tmp_path / "t.txt"), t, rtol=1e-9)


def test_moving_label_range_is_the_one_labels_use():
    """kitti's public LABEL_MOVING_MIN / MAX bound exactly the ids labels.is_moving_raw calls moving (251..259)."""
    from sgmos_tools.io.kitti import LABEL_MOVING_MAX, LABEL_MOVING_MIN
    from sgmos_tools.labels import is_moving_raw

    ids = np.arange(240, 270, dtype=np.uint32)
    np.testing.assert_array_equal(is_moving_raw(ids), (ids >= LABEL_MOVING_MIN) & (ids <= LABEL_MOVING_MAX))
    assert is_moving_raw(ids).sum() == 9
